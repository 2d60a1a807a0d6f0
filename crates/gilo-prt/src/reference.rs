//! The ground truth: per-vertex Monte Carlo exit radiance under the full-resolution map,
//! independent of any octahedral resolution.
//!
//! **Direct.** `B⁰(v) = (ρ/π) ∫ L(ω) V(v, ω) max(0, n·ω) dω`, estimated with N pairs of one
//! environment sample ([`EnvSampler`], luminance importance) and one cosine sample, combined by
//! the power heuristic (β = 2, Veach 1997, one sample per technique): the sample `ω_t` of
//! technique t contributes `f(ω_t) p_t(ω_t) / (p_e(ω_t)² + p_c(ω_t)²)` with
//! `f = L V max(0, n·ω)` and `p_c = max(0, n·ω)/π`, so a sun is found by the environment
//! technique (a cosine sample that hits it counts for almost nothing) and the rest of the sky
//! by the cosine one.
//!
//! **Bounces**, as in the definition of [`crate::transport`]: pass b estimates
//! `Bᵇ(v) = (ρ/π) ∫ B^{b−1}(q(ω)) cos dω` with N cosine samples, `B^{b−1}(q)` interpolated over
//! the hit triangle's vertices; `B = Σ_b Bᵇ`.
//!
//! **Standard error.** Per vertex and channel, the sample standard deviation over the N pairs
//! divided by √N, and for each bounce pass that of its N cosine samples, added in quadrature
//! (the noise a pass inherits from the previous one is not included).

use crate::envsample::EnvSampler;
use crate::scene::PrtScene;
use crate::streams::{REFERENCE_SALT, vertex_stream};
use gilo_core::{GiloError, Result};
use gilo_scene::sampling::cosine_hemisphere;
use rayon::prelude::*;
use std::f64::consts::PI;

/// Per-vertex exit radiance with its standard error.
#[derive(Debug, Clone, PartialEq)]
pub struct VertexRadiance {
    /// Linear RGB exit radiance per vertex.
    pub radiance: Vec<[f64; 3]>,
    /// Standard error of each value.
    pub std_error: Vec<[f64; 3]>,
    /// Rays traced.
    pub rays: u64,
}

impl VertexRadiance {
    /// The reference's own noise as a relative MSE over the vertices: `Σ se² / Σ B²`.
    pub fn noise_rel_mse(&self) -> f64 {
        let se: f64 = self.std_error.iter().flatten().map(|x| x * x).sum();
        let b: f64 = self.radiance.iter().flatten().map(|x| x * x).sum();
        se / b.max(f64::MIN_POSITIVE)
    }
}

/// Mean and standard error of the mean of per-sample RGB values.
fn mean_and_error(sum: [f64; 3], sum_sq: [f64; 3], n: u32) -> ([f64; 3], [f64; 3]) {
    let n = n as f64;
    let mean = sum.map(|s| s / n);
    let var = std::array::from_fn(|c| ((sum_sq[c] / n - mean[c] * mean[c]) * n / (n - 1.0).max(1.0)).max(0.0));
    (mean, var.map(|v: f64| (v / n).sqrt()))
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The direct estimate at vertex `v` (module docs): radiance, standard error, rays.
fn direct(scene: &PrtScene, env: &EnvSampler, spp: u32, seed: u64, v: usize) -> ([f64; 3], [f64; 3], u64) {
    let (origin, n) = scene.origin(v);
    let mut rng = vertex_stream(seed ^ REFERENCE_SALT, 0, v);
    let (mut sum, mut sum_sq, mut rays) = ([0.0; 3], [0.0; 3], 0u64);
    let contribution = |d: [f64; 3], own_env: bool, rays: &mut u64| -> [f64; 3] {
        let cos = dot(n, d);
        if cos <= 0.0 {
            return [0.0; 3];
        }
        *rays += 1;
        if !scene.escapes(origin, d) {
            return [0.0; 3];
        }
        // The power heuristic (β = 2) with one sample per technique: f·p_t / (p_e² + p_c²).
        let (pe, pc) = (env.pdf(d), cos / PI);
        let weight = if own_env { pe } else { pc } / (pe * pe + pc * pc);
        env.radiance(d).map(|l| l * cos * weight)
    };
    for _ in 0..spp {
        let mut x = [0.0; 3];
        if env.can_sample() {
            let d = env.sample(&mut rng);
            let f = contribution(d, true, &mut rays);
            (0..3).for_each(|c| x[c] += f[c]);
        }
        let d = cosine_hemisphere(n, rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0));
        let f = contribution(d, false, &mut rays);
        (0..3).for_each(|c| x[c] += f[c]);
        for c in 0..3 {
            sum[c] += x[c];
            sum_sq[c] += x[c] * x[c];
        }
    }
    let (mean, error) = mean_and_error(sum, sum_sq, spp);
    let albedo = scene.albedo()[v].map(|a| a as f64 / PI);
    (std::array::from_fn(|c| albedo[c] * mean[c]), std::array::from_fn(|c| albedo[c] * error[c]), rays)
}

/// One bounce pass at vertex `v` from the previous pass's per-vertex radiance.
fn bounce(scene: &PrtScene, prev: &[[f64; 3]], spp: u32, seed: u64, pass: u32, v: usize) -> ([f64; 3], [f64; 3]) {
    let (origin, n) = scene.origin(v);
    let mut rng = vertex_stream(seed ^ REFERENCE_SALT, pass as u64, v);
    let (mut sum, mut sum_sq) = ([0.0; 3], [0.0; 3]);
    for _ in 0..spp {
        let d = cosine_hemisphere(n, rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0));
        let mut x = [0.0; 3];
        if let Some((tri, beta)) = scene.hit(origin, d) {
            for (w, b) in tri.iter().zip(beta) {
                (0..3).for_each(|c| x[c] += b as f64 * prev[*w as usize][c]);
            }
        }
        for c in 0..3 {
            sum[c] += x[c];
            sum_sq[c] += x[c] * x[c];
        }
    }
    let (mean, error) = mean_and_error(sum, sum_sq, spp);
    let albedo = scene.albedo()[v].map(|a| a as f64);
    (std::array::from_fn(|c| albedo[c] * mean[c]), std::array::from_fn(|c| albedo[c] * error[c]))
}

/// The reference exit radiance of every vertex of `scene` under `env` with `bounces` passes
/// and `spp` samples per vertex and pass. `progress` is called with vertex passes done.
pub fn reference_radiance(
    scene: &PrtScene,
    env: &EnvSampler,
    spp: u32,
    bounces: u32,
    seed: u64,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<VertexRadiance> {
    if spp < 2 {
        return Err(GiloError::InvalidArgument(format!("--spp {spp}: the standard error needs at least 2")));
    }
    let own: Vec<usize> = scene.own_vertices();
    let copy = |values: &mut Vec<[f64; 3]>| (0..values.len()).for_each(|v| values[v] = values[scene.canonical(v)]);
    let first: Vec<_> = own
        .par_iter()
        .map(|&v| {
            let r = direct(scene, env, spp, seed, v);
            progress(1);
            r
        })
        .collect();
    let vertices = scene.vertices();
    let (mut radiance, mut variance) = (vec![[0.0; 3]; vertices], vec![[0.0; 3]; vertices]);
    let mut prev = vec![[0.0; 3]; vertices];
    let mut rays = 0;
    for (&v, (b, e, r)) in own.iter().zip(first) {
        (radiance[v], prev[v], variance[v]) = (b, b, e.map(|x| x * x));
        rays += r;
    }
    copy(&mut prev);
    for pass in 1..=bounces {
        let next: Vec<_> = own
            .par_iter()
            .map(|&v| {
                let r = bounce(scene, &prev, spp, seed, pass, v);
                progress(1);
                r
            })
            .collect();
        for (&v, (b, e)) in own.iter().zip(next) {
            prev[v] = b;
            (0..3).for_each(|c| {
                radiance[v][c] += b[c];
                variance[v][c] += e[c] * e[c];
            });
        }
        copy(&mut prev);
        rays += own.len() as u64 * spp as u64;
    }
    copy(&mut radiance);
    copy(&mut variance);
    Ok(VertexRadiance { radiance, std_error: variance.iter().map(|v| v.map(f64::sqrt)).collect(), rays })
}
