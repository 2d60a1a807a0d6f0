//! Exact solutions on any domain: harmonic functions `f` of the plane, whose restriction to the
//! boundary, as boundary values, makes `u = f` the solution of the Dirichlet problem on every
//! domain (holes and slits included). So a kernel can be checked with no Monte Carlo noise in
//! the reference; only the boundary values' own fit ([`fit_samples_adaptive`]) and the
//! kernel are tested.

use crate::boundary::fit_samples_adaptive;
use crate::domain::{Domain, span_of};
use crate::solve::Solver;
use gilo_core::{Mixture, Result};
use gilo_image::Image;

/// Boundary samples per function in the checks (fitted as `gilo poisson solve` fits a CSV).
pub const CHECK_SAMPLES: usize = 1024;

/// Distance from the boundary (domain units) beyond which a check's "inset" errors are taken.
pub const CHECK_INSET: f64 = 0.05;

/// A harmonic function of the plane (`Δf = 0` everywhere).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Harmonic {
    /// `1`: the kernel's z marginal, `∫P dz = 1` at every interior point.
    One,
    /// `x² − y²`, Re (x + iy)².
    Saddle,
    /// `x³ − 3xy²`, Re (x + iy)³.
    Cubic,
    /// `eˣ cos y`, Re e^(x + iy).
    ExpCos,
    /// The angle the domain's slits subtend, over 2π: `Σ_slits Σ_segments ∠(a − x, b − x) / 2π`,
    /// a double layer of unit density on each open curve. It is harmonic off the slits and jumps
    /// by 1 across each, so its faces carry different values, the case a kernel's lobes must
    /// not blur ([`crate::faces`]). It is 0 on a domain without slits ([`Harmonic::on`]).
    SlitAngle,
}

impl Harmonic {
    /// The test functions of every domain ([`Harmonic::on`] adds the slit angle).
    pub const ALL: [Harmonic; 4] = [Harmonic::One, Harmonic::Saddle, Harmonic::Cubic, Harmonic::ExpCos];

    /// The test functions of `domain`: [`Harmonic::ALL`], and [`Harmonic::SlitAngle`] when it
    /// has a slit.
    pub fn on(domain: &Domain) -> Vec<Harmonic> {
        let slits = domain.curves().iter().any(|c| !c.closed);
        Self::ALL.into_iter().chain(slits.then_some(Harmonic::SlitAngle)).collect()
    }

    /// A short name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Harmonic::One => "1",
            Harmonic::Saddle => "x²−y²",
            Harmonic::Cubic => "Re (x+iy)³",
            Harmonic::ExpCos => "eˣ cos y",
            Harmonic::SlitAngle => "slit angle/2π",
        }
    }

    /// `f(x, y)` (on `domain`, whose slits [`Harmonic::SlitAngle`] reads).
    pub fn eval(self, domain: &Domain, [x, y]: [f64; 2]) -> f64 {
        match self {
            Harmonic::One => 1.0,
            Harmonic::Saddle => x * x - y * y,
            Harmonic::Cubic => x * x * x - 3.0 * x * y * y,
            Harmonic::ExpCos => x.exp() * y.cos(),
            Harmonic::SlitAngle => slit_angle(domain, [x, y]),
        }
    }

    /// `n` samples `(z, f(point_at(z)))` at `z = (k + ½)/n`, the CSV a user would write. On a
    /// slit each face takes `f`'s limit from its own side (the left of increasing z).
    pub fn boundary_samples(self, domain: &Domain, n: usize) -> Vec<(f64, f64)> {
        let nudge = FACE_NUDGE * domain.diagonal();
        let spans = domain.z_spans();
        (0..n)
            .map(|k| {
                let z = (k as f64 + 0.5) / n as f64;
                let p = domain.point_at(z);
                let c = span_of(&spans, z);
                if domain.curves()[c].closed {
                    return (z, self.eval(domain, p));
                }
                // The walk's direction at z, within z's own face (never across the span's ends
                // or the far tip at its middle); its interior side is on the left.
                let span = spans[c];
                let mid = 0.5 * (span.lo + span.hi);
                let (lo, hi) = if z < mid { (span.lo, mid) } else { (mid, span.hi) };
                let dz = (0.25 / (n as f64 * 64.0)).min(0.25 * (hi - lo));
                let (a, b) = (domain.point_at((z - dz).max(lo)), domain.point_at((z + dz).min(hi - dz * 1e-3)));
                let (tx, ty) = (b[0] - a[0], b[1] - a[1]);
                let norm = tx.hypot(ty).max(f64::MIN_POSITIVE);
                (z, self.eval(domain, [p[0] - nudge * ty / norm, p[1] + nudge * tx / norm]))
            })
            .collect()
    }

    /// The boundary values as a 1D mixture, fitted from `samples` samples as `gilo poisson solve
    /// --boundary G.csv` reads a CSV ([`fit_samples_adaptive`]).
    pub fn boundary_values(self, domain: &Domain, samples: usize) -> Result<Mixture> {
        fit_samples_adaptive(&self.boundary_samples(domain, samples), &domain.z_spans())
    }

    /// `f` at the pixel centres of a `W×H` grid over the domain's bbox, 0 outside the domain.
    pub fn exact_image(self, domain: &Domain, width: u32, height: u32) -> Result<Image> {
        let grid = domain.grid(width, height)?;
        let inside = domain.interior(&grid);
        let mut data = vec![0.0f32; grid.pixels()];
        for (p, v) in data.iter_mut().enumerate() {
            if inside[p] {
                let (i, j) = ((p % width as usize) as u32, (p / width as usize) as u32);
                *v = self.eval(domain, grid.pixel_centre(i, j)) as f32;
            }
        }
        Image::from_data(width, height, 1, data)
    }
}

/// How far off a slit its faces' boundary values are read, as a share of the domain's diagonal.
const FACE_NUDGE: f64 = 1e-9;

/// [`Harmonic::SlitAngle`] at `p`: the signed angles the segments of every open curve subtend
/// from `p`, summed, over 2π.
fn slit_angle(domain: &Domain, p: [f64; 2]) -> f64 {
    let subtended = |a: [f64; 2], b: [f64; 2]| {
        let (ax, ay, bx, by) = (a[0] - p[0], a[1] - p[1], b[0] - p[0], b[1] - p[1]);
        (ax * by - ay * bx).atan2(ax * bx + ay * by)
    };
    let total: f64 = domain
        .curves()
        .iter()
        .filter(|c| !c.closed)
        .flat_map(|c| c.points.windows(2).map(|s| subtended(s[0], s[1])))
        .sum();
    total / std::f64::consts::TAU
}

/// How far a solution is from an exact one over a mask.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelErrors {
    /// `‖u − f‖₂ / ‖f‖₂` over the mask.
    pub rel_l2: f64,
    /// `max |u − f| / max |f|` over the mask: the worst pixel, which a rel L2 can hide.
    pub worst: f64,
}

/// The relative L2 and worst-pixel errors of `solution` against `exact`, over `mask`.
pub fn pixel_errors(solution: &Image, exact: &Image, mask: &[bool]) -> Result<PixelErrors> {
    let rel_l2 = gilo_image::metrics::rel_l2(solution, exact, Some(mask))?;
    let (mut worst, mut peak) = (0.0f64, 0.0f64);
    for ((u, f), &m) in solution.data.iter().zip(&exact.data).zip(mask) {
        if m {
            worst = worst.max(f64::from((u - f).abs()));
            peak = peak.max(f64::from(f.abs()));
        }
    }
    Ok(PixelErrors { rel_l2, worst: if peak > 0.0 { worst / peak } else { worst } })
}

/// A kernel's solve of one harmonic function against the exact values.
#[derive(Debug, Clone)]
pub struct HarmonicCheck {
    /// Over every interior pixel centre.
    pub all: PixelErrors,
    /// Over the interior pixel centres farther than the inset from the boundary.
    pub inset: PixelErrors,
    /// Mean signed error `u − f` over the rim (the interior pixels within the inset): a kernel
    /// whose mass near the boundary is off reads as a bias there.
    pub rim_bias: f64,
    /// `|u − f|` per pixel (0 outside the domain).
    pub error: Image,
}

/// Solves `f`'s boundary values (from `samples` samples, fitted as a CSV is) with `solver` and
/// compares with `f` at the pixel centres of its grid.
pub fn check(solver: &Solver<'_>, f: Harmonic, samples: usize, inset: f64) -> Result<HarmonicCheck> {
    let (domain, (width, height)) = (solver.domain(), solver.size());
    let g = f.boundary_values(domain, samples)?;
    let u = solver.solve(&g)?.image;
    let exact = f.exact_image(domain, width, height)?;
    let grid = domain.grid(width, height)?;
    let mask = domain.interior(&grid);
    let inner: Vec<bool> =
        mask.iter().enumerate().map(|(p, &m)| m && domain.closest(grid.centre_of(p)).0 > inset).collect();
    let rim: Vec<usize> = (0..mask.len()).filter(|&p| mask[p] && !inner[p]).collect();
    let rim_bias = rim.iter().map(|&p| f64::from(u.data[p] - exact.data[p])).sum::<f64>() / rim.len().max(1) as f64;
    let error = u.data.iter().zip(&exact.data).map(|(a, b)| (a - b).abs()).collect();
    Ok(HarmonicCheck {
        all: pixel_errors(&u, &exact, &mask)?,
        inset: pixel_errors(&u, &exact, &inner)?,
        rim_bias,
        error: Image::from_data(width, height, 1, error)?,
    })
}
