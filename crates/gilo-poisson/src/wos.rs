//! Walk on Spheres (Muller 1956) for the Dirichlet problem `Δu = 0` in Ω, `u = g` on ∂Ω.
//!
//! From `x₀`, a walk repeats `x_{k+1} = x_k + d(x_k)(cos α, sin α)` with `d` the distance to the
//! boundary and `α ~ U[0, 2π)`, until `d(x_k) < ε` (the ε-shell); it then exits at the closest
//! boundary point, with parameter `z`. The exit point is distributed by the harmonic measure of
//! `x₀` (up to the `O(ε)` shell bias), so `u(x₀) = E[g(z)]` and the exit density in `z` is the
//! Poisson kernel `P(x₀, z)`. A walk that reaches [`WosOptions::max_steps`] is stopped at its
//! nearest boundary point and counted in [`WosCounts::capped`].
//!
//! Both entry points, [`harmonic_measure`](crate::reference::harmonic_measure) and [`solve`],
//! run the same walk function over the interior pixel centres in parallel. Pixel `p` draws from
//! its own SplitMix64 stream seeded from `(seed, p)`, so results are bit-identical for any number
//! of threads, and for any split of the pixels into [`Shard`]s.

use crate::domain::Domain;
use gilo_core::io::Shard;
use gilo_core::synthetic::Rng;
use gilo_core::{GiloError, Result};
use gilo_image::Filter;
use gilo_image::Frame;
use gilo_image::Image;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use std::time::Instant;

/// Walk parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WosOptions {
    /// ε-shell width: a walk stops when its distance to the boundary is below ε.
    pub epsilon: f64,
    /// Step cap per walk.
    pub max_steps: u32,
    /// Where a pixel's walks start: `Point` at its centre (the value there), `Pixel` at a
    /// uniform point of the pixel box ∩ Ω, a fresh one per walk (the pixel average, which a fit
    /// with the pixel filter matches without aliasing between centres). Files without it are
    /// `Point`.
    #[serde(default)]
    pub footprint: Filter,
}

impl WosOptions {
    /// The defaults for a domain: `ε = 10⁻³ × bbox diagonal`, at most 10 000 steps, walks from
    /// the pixel centres.
    pub fn for_domain(domain: &Domain) -> Self {
        Self { epsilon: 1e-3 * domain.diagonal(), max_steps: 10_000, footprint: Filter::Point }
    }

    /// Options for accuracy references and the baseline compared with them: those of
    /// [`WosOptions::for_domain`] with `ε = 10⁻⁴ × bbox diagonal`. A walk that stops at distance
    /// `δ < ε` returns g at the closest point, not u there, which differs by about `δ ∂u/∂n`; where
    /// g is steep and an arm thins to a few ε, that is a bias of the reference itself. On the
    /// star's narrow spike (σ = 0.02, by its lower arm) at 128², 8192 walks each, the default ε's
    /// solution differs from ε/10's by 1.41% interior rel L2 net of both runs' noise, about the
    /// noise of 4096 walks, while ε/10 and ε/100 agree within the noise (0.00% net). A walk takes
    /// 9.6 steps there instead of 5.9 (1.29× the time).
    pub fn accurate(domain: &Domain) -> Self {
        Self { epsilon: 1e-4 * domain.diagonal(), ..Self::for_domain(domain) }
    }

    /// The same options with walks starting by `footprint`.
    pub fn with_footprint(self, footprint: Filter) -> Self {
        Self { footprint, ..self }
    }

    fn check(&self) -> Result<()> {
        if !(self.epsilon.is_finite() && self.epsilon > 0.0) || self.max_steps == 0 {
            return Err(GiloError::InvalidArgument(format!("WoS needs ε > 0 and max_steps ≥ 1, got {self:?}")));
        }
        Ok(())
    }
}

/// The counts of a WoS run; they add up over disjoint sets of pixels (the parts of a sharded
/// run).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct WosCounts {
    /// Walks run (interior pixels × walks per pixel).
    pub walks: u64,
    /// Total steps over all walks.
    pub steps: u64,
    /// Walks stopped by the step cap.
    pub capped: u64,
    /// Interior pixels.
    pub pixels: u64,
}

impl WosCounts {
    /// `steps / walks`.
    pub fn steps_per_walk(&self) -> f64 {
        self.steps as f64 / (self.walks as f64).max(1.0)
    }
}

/// The counts and the wall-clock time of a WoS run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WosStats {
    /// What the run did.
    pub counts: WosCounts,
    /// Wall-clock seconds.
    pub seconds: f64,
}

impl WosStats {
    /// `walks / seconds`.
    pub fn walks_per_second(&self) -> f64 {
        self.counts.walks as f64 / self.seconds.max(1e-12)
    }
}

/// Where and how one walk ended.
#[derive(Debug, Clone, Copy)]
struct Exit {
    z: f64,
    steps: u32,
    capped: bool,
}

/// Slack of the sphere radius far from the boundary, relative to `d/D` (`D` the bbox
/// diagonal): a step uses a radius `r ≥ d − η(d)`, `η(d) = ε/4 + SLACK·d²/D` (any ball inside Ω
/// keeps WoS unbiased). The closest-point search then stops early where many segments are about
/// equally far, while near the boundary the sphere still comes within ε/4 of it.
const SLACK: f64 = 0.1;

/// One walk from `start`; see the [module docs](self).
///
/// Each step takes distance bounds `lower ≤ d ≤ upper` ([`Domain::distance_bounds`] with the
/// slack of [`SLACK`]). While
/// `lower ≥ ε` the walk steps with radius `lower`; otherwise the exact closest point decides
/// whether it has entered the ε-shell (and gives its `z`). After a step of radius `r` the next
/// distance is at most `upper + r`, which bounds (and prunes) the next search.
fn walk(domain: &Domain, start: [f64; 2], opts: &WosOptions, rng: &mut Rng) -> Exit {
    let mut x = start;
    let mut hint = f64::INFINITY;
    let mut steps = 0u32;
    let (shell, k) = (0.25 * opts.epsilon, SLACK / domain.diagonal());
    let slack = |b: f64| shell + k * b * b;
    loop {
        let (lower, upper) = domain.distance_bounds(x, hint, slack);
        let r = if lower >= opts.epsilon {
            lower
        } else {
            let b = domain.closest_point_within(x, upper * (1.0 + 1e-12));
            if b.distance < opts.epsilon {
                return Exit { z: b.z, steps, capped: false };
            }
            b.distance
        };
        if steps >= opts.max_steps {
            let b = domain.closest_point_within(x, upper * (1.0 + 1e-12));
            return Exit { z: b.z, steps, capped: true };
        }
        let (s, c) = rng.uniform(0.0, TAU).sin_cos();
        x = [x[0] + r * c, x[1] + r * s];
        hint = (upper + r) * (1.0 + 1e-12);
        steps += 1;
    }
}

/// Tries at a uniform point of a pixel box before a walk falls back to the pixel centre (only
/// where the box ∩ Ω is a sliver).
const FOOTPRINT_TRIES: usize = 64;

/// The starting points of one pixel's walks by [`WosOptions::footprint`].
struct Starts {
    centre: [f64; 2],
    /// Pixel size, for `Pixel` footprints.
    size: Option<[f64; 2]>,
    /// Whether the box may leave Ω (its centre is within half a diagonal of the boundary).
    clipped: bool,
}

impl Starts {
    fn new(domain: &Domain, grid: &Frame, pixel: usize, footprint: Filter) -> Self {
        let centre = grid.centre_of(pixel);
        let [hx, hy] = grid.pixel_size();
        match footprint {
            Filter::Point => Self { centre, size: None, clipped: false },
            Filter::Pixel => {
                let clipped = domain.closest_point(centre).distance <= 0.5 * hx.hypot(hy);
                Self { centre, size: Some([hx, hy]), clipped }
            }
        }
    }

    /// The next start: the centre, or a uniform point of the box ∩ Ω (rejection sampling).
    fn next(&self, domain: &Domain, rng: &mut Rng) -> [f64; 2] {
        let Some([hx, hy]) = self.size else { return self.centre };
        for _ in 0..FOOTPRINT_TRIES {
            let p = [self.centre[0] + hx * rng.uniform(-0.5, 0.5), self.centre[1] + hy * rng.uniform(-0.5, 0.5)];
            if !self.clipped || domain.contains(p) {
                return p;
            }
        }
        self.centre
    }
}

/// The random stream of pixel `index`: SplitMix64 seeded by mixing `seed` and `index`.
fn pixel_stream(seed: u64, index: usize) -> Rng {
    let a = Rng::new(seed).next_u64();
    let b = Rng::new(index as u64 ^ 0xD1B5_4A32_D192_ED03).next_u64();
    Rng::new(a ^ b.rotate_left(17))
}

/// A WoS run over the pixels of one [`Shard`] of a grid: where, how many walks, which seed.
pub(crate) struct PixelRun<'a> {
    /// The domain.
    pub domain: &'a Domain,
    /// The grid over its bbox.
    pub grid: &'a Frame,
    /// The pixels to run, [`Shard::units`] of the grid's flat indices.
    pub shard: Shard,
    /// Walks per pixel.
    pub walks: u32,
    /// Seed of the per-pixel streams.
    pub seed: u64,
    /// Walk parameters.
    pub opts: &'a WosOptions,
}

/// Runs `walks` walks from each interior pixel of the run's shard (from its centre, or from its
/// box by [`WosOptions::footprint`]), folding the exits of pixel `p` into an accumulator made by
/// `init` with `record`; `None` for exterior pixels. The result lists the shard's pixels in
/// order.
pub(crate) fn run_pixels<A: Send>(
    run: &PixelRun<'_>,
    init: impl Fn() -> A + Sync,
    record: impl Fn(&mut A, f64) + Sync,
) -> Result<(Vec<Option<A>>, WosStats)> {
    let PixelRun { domain, grid, shard, walks, seed, opts } = *run;
    opts.check()?;
    if walks == 0 {
        return Err(GiloError::InvalidArgument("walks per pixel must be at least 1".into()));
    }
    let started = Instant::now();
    let inside = domain.interior(grid);
    let pixels: Vec<usize> = shard.units(grid.pixels()).collect();
    let per_pixel: Vec<(Option<A>, u64, u64)> = pixels
        .into_par_iter()
        .map(|p| {
            if !inside[p] {
                return (None, 0, 0);
            }
            let starts = Starts::new(domain, grid, p, opts.footprint);
            let mut rng = pixel_stream(seed, p);
            let mut acc = init();
            let (mut steps, mut capped) = (0u64, 0u64);
            for _ in 0..walks {
                let start = starts.next(domain, &mut rng);
                let e = walk(domain, start, opts, &mut rng);
                record(&mut acc, e.z);
                steps += u64::from(e.steps);
                capped += u64::from(e.capped);
            }
            (Some(acc), steps, capped)
        })
        .collect();
    let mut counts = WosCounts::default();
    let mut out = Vec::with_capacity(per_pixel.len());
    for (acc, steps, capped) in per_pixel {
        counts.pixels += u64::from(acc.is_some());
        counts.steps += steps;
        counts.capped += capped;
        out.push(acc);
    }
    counts.walks = counts.pixels * u64::from(walks);
    let stats = WosStats { counts, seconds: started.elapsed().as_secs_f64() };
    if counts.capped > 0 {
        tracing::warn!(
            capped = counts.capped,
            walks = counts.walks,
            "WoS walks hit the step cap of {}",
            opts.max_steps
        );
    }
    tracing::debug!(
        walks = counts.walks,
        steps_per_walk = counts.steps_per_walk(),
        walks_per_s = stats.walks_per_second(),
        seconds = stats.seconds,
        shard = %shard,
        "WoS run done"
    );
    Ok((out, stats))
}

/// A Monte Carlo solution: the mean, its standard error and the run's statistics.
#[derive(Debug, Clone)]
pub struct WosSolution {
    /// `u(x) ≈ (1/N) Σ_n g(z_n)`, W×H×1, 0 outside the domain.
    pub image: Image,
    /// Standard error `s/√N` with `s²` the unbiased sample variance, 0 outside.
    pub std_error: Image,
    /// Counts and timing.
    pub stats: WosStats,
}

/// [`solve_with`] with [`WosOptions::for_domain`].
pub fn solve(
    domain: &Domain,
    boundary: &(dyn Fn(f64) -> f64 + Sync),
    width: u32,
    height: u32,
    walks_per_pixel: u32,
    seed: u64,
) -> Result<WosSolution> {
    solve_with(domain, boundary, width, height, walks_per_pixel, seed, &WosOptions::for_domain(domain))
}

/// The WoS estimate `u(x) = (1/N) Σ_n g(z_n)` at every interior pixel centre (the Monte Carlo
/// baseline), with Welford's running mean and variance. Non-finite `g` values are an error.
/// It is [`solve_many_with`] with one boundary function.
pub fn solve_with(
    domain: &Domain,
    boundary: &(dyn Fn(f64) -> f64 + Sync),
    width: u32,
    height: u32,
    walks_per_pixel: u32,
    seed: u64,
    opts: &WosOptions,
) -> Result<WosSolution> {
    let mut solutions = solve_many_with(domain, &[boundary], width, height, walks_per_pixel, seed, opts)?;
    Ok(solutions.remove(0))
}

/// [`solve_with`] for several boundary functions from the same walks: solution `k` is the one
/// `solve_with` gives `boundaries[k]` with the same seed, to the bit, for the cost of one run
/// (the walks, not `g`, take the time). Every solution carries the run's statistics. The
/// solutions' noise is correlated across `k`; each one's own mean and standard error are those
/// of an independent run. It is [`solve_many_on`] over every pixel.
pub fn solve_many_with<F: Fn(f64) -> f64 + Sync>(
    domain: &Domain,
    boundaries: &[F],
    width: u32,
    height: u32,
    walks_per_pixel: u32,
    seed: u64,
    opts: &WosOptions,
) -> Result<Vec<WosSolution>> {
    solve_many_on(domain, boundaries, width, height, Shard::WHOLE, walks_per_pixel, seed, opts)
}

/// [`solve_many_with`] on the pixels of one [`Shard`] of the grid (flat index `p ≡ K mod N`,
/// a sheared lattice of every N-th pixel where N does not divide the width): those pixels get
/// the values of the whole run, to the bit (each pixel draws its own stream), and the others 0,
/// with a standard error of 0.
#[allow(clippy::too_many_arguments)]
pub fn solve_many_on<F: Fn(f64) -> f64 + Sync>(
    domain: &Domain,
    boundaries: &[F],
    width: u32,
    height: u32,
    shard: Shard,
    walks_per_pixel: u32,
    seed: u64,
    opts: &WosOptions,
) -> Result<Vec<WosSolution>> {
    let grid = domain.grid(width, height)?;
    let run = PixelRun { domain, grid: &grid, shard, walks: walks_per_pixel, seed, opts };
    let (acc, stats) = run_pixels(
        &run,
        || vec![Welford::default(); boundaries.len()],
        |a: &mut Vec<Welford>, z| {
            for (w, g) in a.iter_mut().zip(boundaries) {
                w.push(g(z));
            }
        },
    )?;
    if acc.iter().flatten().flatten().any(|w| !w.finite) {
        return Err(GiloError::NonFinite("the boundary function returned a non-finite value".into()));
    }
    let n = f64::from(walks_per_pixel);
    let pixels: Vec<usize> = shard.units(grid.pixels()).collect();
    (0..boundaries.len())
        .map(|k| {
            let of = |f: &dyn Fn(&Welford) -> f64| -> Vec<f32> {
                let mut image = vec![0.0; grid.pixels()];
                for (&p, a) in pixels.iter().zip(&acc) {
                    image[p] = a.as_ref().map_or(0.0, |a| f(&a[k]) as f32);
                }
                image
            };
            let mean = of(&|w| w.mean);
            let err = of(&|w| if w.count > 1 { (w.m2 / (n - 1.0) / n).sqrt() } else { 0.0 });
            Ok(WosSolution {
                image: Image::from_data(width, height, 1, mean)?,
                std_error: Image::from_data(width, height, 1, err)?,
                stats,
            })
        })
        .collect()
}

/// Welford's running mean and sum of squared deviations of one pixel's values.
#[derive(Debug, Clone, Copy)]
struct Welford {
    count: u32,
    mean: f64,
    m2: f64,
    finite: bool,
}

impl Default for Welford {
    fn default() -> Self {
        Self { count: 0, mean: 0.0, m2: 0.0, finite: true }
    }
}

impl Welford {
    fn push(&mut self, v: f64) {
        self.finite &= v.is_finite();
        self.count += 1;
        let delta = v - self.mean;
        self.mean += delta / f64::from(self.count);
        self.m2 += delta * (v - self.mean);
    }
}

/// A one-line throughput summary of `walks` walks from each of the W×H interior pixels of
/// `domain` (for reports and benches): walks/s, steps/walk and seconds.
pub fn bench_summary(domain: &Domain, width: u32, height: u32, walks: u32, seed: u64) -> Result<WosStats> {
    let grid = domain.grid(width, height)?;
    let opts = WosOptions::for_domain(domain);
    let run = PixelRun { domain, grid: &grid, shard: Shard::WHOLE, walks, seed, opts: &opts };
    let (_, stats) = run_pixels(&run, || (), |_, _| {})?;
    Ok(stats)
}
