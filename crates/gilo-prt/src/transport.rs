//! Diffuse light transport per vertex over the R×R octahedral texels (issue 11's definition):
//! `B(v) = ∫∫ T_v(s, t) L(ω(s, t)) ds dt`, stored as the texel means `T_v[k]`, so that
//! `B(v) = Σ_k T_v[k] L̄_k / R²` with `L̄_k` the mean radiance over texel k.
//!
//! **Direct.** `T⁰_v[k] = 4ρ_v c_k(n) V̄_k`: the texel's clamped cosine `c_k(n)`
//! ([`OctGrid::clamped_cosine`], exact away from the horizon) times its cosine-weighted
//! visibility `V̄_k = Σ_s V(ω_s) cos_s / Σ_s cos_s` over S stratified directions inside the
//! texel (an `a × b` jittered grid, `a·b = S`, `a` the largest divisor of S not above √S),
//! traced with the occlusion query. A texel none of whose S directions lies above the horizon
//! is traced once along its sub-direction of largest cosine. Unoccluded, `T⁰ = 4ρ max(0, n·ω)`
//! texel-averaged, and `∫∫ T⁰ = ρ` up to the midpoint rule of the horizon texels.
//!
//! **Bounces** (Sloan 2002's interreflected transfer). Pass b adds
//! `Tᵇ_v = (ρ_v / M) Σ_{m=1..M} Σ_j β_j T^{b−1}_{w_j}` over M cosine-distributed directions
//! (pdf `cos/π`, so `(ρ/π) ∫ T^{b−1}(q(ω)) cos dω ≈ (ρ/M) Σ T^{b−1}(q_m)`), where a direction
//! that hits triangle `(w_0, w_1, w_2)` with barycentrics `β` reads the interpolated exit
//! transport of the previous pass and one that escapes adds nothing. `T = Σ_{b=0..B} Tᵇ`.
//!
//! **Determinism.** Each vertex and pass draws from its own seeded stream, vertices are
//! computed in parallel and collected in order, so the result is the same bits for any thread
//! count and any sharding. Only the first vertex of each seam group is computed
//! ([`PrtScene::canonical`]); the others copy it.

use crate::scene::PrtScene;
use crate::streams::vertex_stream;
use crate::texels::OctGrid;
use gilo_core::io::{ReferenceSet, Shard, SliceLayout};
use gilo_core::{GiloError, Result};
use gilo_scene::directions::square_to_sphere;
use gilo_scene::sampling::cosine_hemisphere;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The kind tag of transport files (a [`ReferenceSet`]).
pub const KIND: &str = "prt-transport";

/// What determines a transport (besides the scene, fixed by its hash).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransportOptions {
    /// Octahedral resolution R.
    pub res: usize,
    /// Bounce passes B.
    pub bounces: u32,
    /// Stratified directions per texel S.
    pub spp: u32,
    /// Cosine-distributed directions per vertex and bounce pass M.
    pub bounce_rays: u32,
    /// Seed of every stream.
    pub seed: u64,
}

impl TransportOptions {
    /// Checks `1 ≤ R ≤ 1024`, `S ≥ 1`, and `M ≥ 1` when there are bounces.
    pub fn check(&self) -> Result<()> {
        if !(1..=1024).contains(&self.res) || self.spp == 0 || (self.bounces > 0 && self.bounce_rays == 0) {
            return Err(GiloError::InvalidArgument(format!(
                "transport options {self:?}: need 1 ≤ R ≤ 1024, S ≥ 1 and M ≥ 1 with bounces"
            )));
        }
        Ok(())
    }
}

/// Everything a transport file records about how it was made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransportProvenance {
    /// The mesh file (or built-in scene name).
    pub mesh: String,
    /// [`PrtScene::hash_hex`] of the scene.
    pub scene_hash: String,
    /// Ground quads per side, if a ground was added.
    pub ground: Option<u32>,
    /// The `--albedo` override, if any.
    pub albedo: Option<[f32; 3]>,
    /// The transport options.
    pub options: TransportOptions,
}

/// The per-vertex transports of a whole scene, in memory: `T_v[k][c]` at
/// `values[(v·R² + k)·C + c]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Transport {
    /// Octahedral resolution R.
    pub res: usize,
    /// Channels C (1 grey, 3 RGB).
    pub channels: usize,
    /// Vertices V.
    pub vertices: usize,
    /// `V·R²·C` values, vertex-major.
    pub values: Vec<f32>,
}

impl Transport {
    /// The R²·C values of vertex `v`.
    pub fn vertex(&self, v: usize) -> &[f32] {
        let n = self.res * self.res * self.channels;
        &self.values[v * n..(v + 1) * n]
    }

    /// The transport of a complete file of kind [`KIND`] (slices are the texels, units the
    /// vertices).
    pub fn from_set<P>(set: &ReferenceSet<P>) -> Result<Self> {
        let l = set.layout;
        let res = (l.slices as f64).sqrt().round() as usize;
        if set.kind != KIND || set.shard.is_some() || res * res != l.slices || l.height != 1 {
            return Err(GiloError::Format(format!(
                "not a complete {KIND} file (kind \"{}\", layout {l:?}, shard {:?}): merge the parts first",
                set.kind, set.shard
            )));
        }
        let (t, v, c) = (l.slices, l.width, l.channels);
        let mut values = vec![0.0; set.values.len()];
        for k in 0..t {
            for u in 0..v {
                values[(u * t + k) * c..][..c].copy_from_slice(&set.values[(k * v + u) * c..][..c]);
            }
        }
        Ok(Self { res, channels: c, vertices: v, values })
    }
}

/// A finished transport run: the set to write and the seconds it took.
pub struct TransportRun {
    /// The part (or whole, for [`Shard::WHOLE`] with `shard: None`) to write.
    pub set: ReferenceSet<TransportProvenance>,
    /// Rays traced for this part's vertices.
    pub rays: u64,
}

/// The stratification `a × b = S` with `a` the largest divisor of S not above √S.
fn strata(spp: u32) -> (u32, u32) {
    let a = (1..=spp).take_while(|a| a * a <= spp).filter(|a| spp.is_multiple_of(*a)).last().unwrap_or(1);
    (a, spp / a)
}

/// Vertex `v`'s direct transport (grey, without albedo): `4 c_k V̄_k` per texel, and the rays
/// traced.
fn direct_visibility(scene: &PrtScene, grid: &OctGrid, opts: &TransportOptions, v: usize) -> (Vec<f32>, u64) {
    let (origin, n) = scene.origin(v);
    let mut rng = vertex_stream(opts.seed, 0, v);
    let (a, b) = strata(opts.spp);
    let r = grid.res() as f64;
    let mut rays = 0u64;
    let out = (0..grid.texels())
        .map(|k| {
            let c = grid.clamped_cosine(k, n);
            if c <= 0.0 {
                return 0.0;
            }
            let (i, j) = ((k % grid.res()) as f64, (k / grid.res()) as f64);
            let (mut seen, mut total) = (0.0, 0.0);
            for y in 0..b {
                for x in 0..a {
                    let s = (i + (x as f64 + rng.uniform(0.0, 1.0)) / a as f64) / r;
                    let t = (j + (y as f64 + rng.uniform(0.0, 1.0)) / b as f64) / r;
                    let d = square_to_sphere(s, t);
                    let cos = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
                    if cos > 0.0 {
                        rays += 1;
                        total += cos;
                        if scene.escapes(origin, d) {
                            seen += cos;
                        }
                    }
                }
            }
            let visible = if total > 0.0 {
                seen / total
            } else {
                let best = grid.sub_directions(k).iter().copied().max_by(|p, q| {
                    let dot = |d: [f64; 3]| n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
                    dot(*p).total_cmp(&dot(*q))
                });
                rays += 1;
                best.map_or(0.0, |d| if scene.escapes(origin, d) { 1.0 } else { 0.0 })
            };
            (4.0 * c * visible) as f32
        })
        .collect();
    (out, rays)
}

/// Scales a grey vector by vertex `v`'s albedo into C channels.
fn with_albedo(grey: &[f32], albedo: [f32; 3], channels: usize) -> Vec<f32> {
    grey.iter().flat_map(|&x| albedo[..channels].iter().map(move |&a| a * x)).collect()
}

/// One bounce pass (module docs) for the listed vertices: `prev` holds the previous pass's
/// transport of every vertex whose value is its own (empty for copies), R²·C values each.
/// Returns each listed vertex's new transport and its rays.
pub fn bounce_pass(
    scene: &PrtScene,
    prev: &[Vec<f32>],
    vertices: &[usize],
    bounce_rays: u32,
    seed: u64,
    pass: u32,
    progress: &(dyn Fn(u64) + Sync),
) -> Vec<(Vec<f32>, u64)> {
    let c = scene.channels();
    vertices
        .par_iter()
        .map(|&v| {
            let len = prev[scene.canonical(v)].len();
            let mut acc = vec![0.0f32; len];
            let (origin, n) = scene.origin(v);
            let mut rng = vertex_stream(seed, pass as u64, v);
            for _ in 0..bounce_rays {
                let d = cosine_hemisphere(n, rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0));
                if let Some((tri, beta)) = scene.hit(origin, d) {
                    for (w, b) in tri.iter().zip(beta) {
                        for (a, &x) in acc.iter_mut().zip(&prev[scene.canonical(*w as usize)]) {
                            *a += b * x;
                        }
                    }
                }
            }
            let albedo = scene.albedo()[v];
            for (i, a) in acc.iter_mut().enumerate() {
                *a *= albedo[i % c] / bounce_rays as f32;
            }
            progress(1);
            (acc, bounce_rays as u64)
        })
        .collect()
}

/// Computes part `shard` of the transport of `scene`. Without bounces only the part's
/// vertices are traced; with bounces every pass but the last runs over the whole scene (each
/// part needs all of it). `progress` is called with the number of vertex passes done.
pub fn compute_transport(
    scene: &PrtScene,
    opts: &TransportOptions,
    shard: Shard,
    mesh_name: &str,
    ground: Option<u32>,
    albedo: Option<[f32; 3]>,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<TransportRun> {
    opts.check()?;
    let vertices = scene.vertices();
    let units: Vec<usize> = shard.units(vertices).collect();
    let own = scene.own_vertices();
    let grid = OctGrid::new(opts.res);
    let c = scene.channels();
    let first = direct_vertices(scene, &units, &own, opts.bounces);
    let direct: Vec<(Vec<f32>, u64)> = first
        .par_iter()
        .map(|&v| {
            let (grey, rays) = direct_visibility(scene, &grid, opts, v);
            progress(1);
            (with_albedo(&grey, scene.albedo()[v], c), rays)
        })
        .collect();
    let mut rays_of = vec![0u64; vertices];
    let mut total: Vec<Vec<f32>> = vec![Vec::new(); vertices];
    for (&v, (values, rays)) in first.iter().zip(direct) {
        rays_of[v] += rays;
        total[v] = values;
    }
    let mut prev = if opts.bounces > 0 { total.clone() } else { Vec::new() };
    for pass in 1..=opts.bounces {
        let next = bounce_pass(scene, &prev, &own, opts.bounce_rays, opts.seed, pass, progress);
        for (&v, (values, rays)) in own.iter().zip(&next) {
            rays_of[v] += rays;
            total[v].iter_mut().zip(values).for_each(|(t, x)| *t += x);
        }
        for (&v, (values, _)) in own.iter().zip(next) {
            prev[v] = values;
        }
    }
    let texels = grid.texels();
    let mut values = vec![0.0f32; texels * units.len() * c];
    for (t, &u) in units.iter().enumerate() {
        let src = &total[scene.canonical(u)];
        for k in 0..texels {
            values[(k * units.len() + t) * c..][..c].copy_from_slice(&src[k * c..][..c]);
        }
    }
    let rays: u64 = units.iter().map(|&u| rays_of[u]).sum();
    let counts = BTreeMap::from([("rays".to_string(), rays), ("vertices".to_string(), units.len() as u64)]);
    let set = ReferenceSet {
        kind: KIND.into(),
        layout: SliceLayout { slices: texels, height: 1, width: vertices, channels: c },
        shard: (shard != Shard::WHOLE).then_some(shard),
        values,
        mask: None,
        counts,
        provenance: TransportProvenance {
            mesh: mesh_name.into(),
            scene_hash: scene.hash_hex(),
            ground,
            albedo,
            options: *opts,
        },
    };
    Ok(TransportRun { set, rays })
}

/// The vertices whose direct transport a part needs: every computed vertex when there are
/// bounces, else the vertices its units copy.
pub fn direct_vertices(scene: &PrtScene, units: &[usize], own: &[usize], bounces: u32) -> Vec<usize> {
    if bounces > 0 {
        return own.to_vec();
    }
    let mut need = vec![false; scene.vertices()];
    units.iter().for_each(|&u| need[scene.canonical(u)] = true);
    (0..need.len()).filter(|&v| need[v]).collect()
}
