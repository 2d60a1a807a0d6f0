//! The R×R texels of the equal-area octahedral square ([`gilo_scene::directions`]): texel
//! `k = j·R + i` covers `[i/R, (i+1)/R] × [j/R, (j+1)/R]`, i.e. the solid angle `4π/R²`.
//!
//! For each texel the grid keeps its centre direction, the angular radius `r` of a cap around
//! the centre that holds the whole texel, its mean direction by [`MEAN_SUB`]² midpoints, and [`SUB`]² midpoint directions over it. These give
//! the texel's clamped cosine `c_k(n) = R² ∫∫_texel max(0, n·ω) ds dt`: exactly `n·m_k` with the
//! texel's mean direction `m_k` when the cap lies above the horizon of `n` (`n·centre > sin r`),
//! 0 when it lies below, and the midpoint rule over the sub-directions when it straddles it.

use gilo_scene::directions::square_to_sphere;

/// Midpoints per side of a texel for the straddling texels (and the SH projection).
pub const SUB: usize = 8;

/// Midpoints per side of a texel for its mean direction.
pub const MEAN_SUB: usize = 32;

/// Directions of an R×R octahedral grid.
#[derive(Debug, Clone)]
pub struct OctGrid {
    res: usize,
    centre: Vec<[f64; 3]>,
    mean: Vec<[f64; 3]>,
    sin_radius: Vec<f64>,
    sub: Vec<[f64; 3]>,
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl OctGrid {
    /// The grid of `res × res` texels (`res ≥ 1`).
    pub fn new(res: usize) -> Self {
        let r = res as f64;
        let texels = res * res;
        let (mut centre, mut mean, mut sin_radius) =
            (Vec::with_capacity(texels), Vec::with_capacity(texels), Vec::with_capacity(texels));
        let mut sub = Vec::with_capacity(texels * SUB * SUB);
        for j in 0..res {
            for i in 0..res {
                let c = square_to_sphere((i as f64 + 0.5) / r, (j as f64 + 0.5) / r);
                for b in 0..SUB {
                    for a in 0..SUB {
                        let s = (i as f64 + (a as f64 + 0.5) / SUB as f64) / r;
                        let t = (j as f64 + (b as f64 + 0.5) / SUB as f64) / r;
                        sub.push(square_to_sphere(s, t));
                    }
                }
                let mut m = [0.0; 3];
                for b in 0..MEAN_SUB {
                    for a in 0..MEAN_SUB {
                        let s = (i as f64 + (a as f64 + 0.5) / MEAN_SUB as f64) / r;
                        let t = (j as f64 + (b as f64 + 0.5) / MEAN_SUB as f64) / r;
                        let d = square_to_sphere(s, t);
                        (0..3).for_each(|k| m[k] += d[k] / (MEAN_SUB * MEAN_SUB) as f64);
                    }
                }
                // The largest angle from the centre to the texel's boundary (sampled densely),
                // widened by a quarter for the curved edges between the samples.
                let steps = 4 * SUB;
                let mut widest: f64 = 0.0;
                for e in 0..=steps {
                    let f = e as f64 / steps as f64;
                    for (s, t) in [(f, 0.0), (f, 1.0), (0.0, f), (1.0, f)] {
                        let d = square_to_sphere((i as f64 + s) / r, (j as f64 + t) / r);
                        widest = widest.max(dot(c, d).clamp(-1.0, 1.0).acos());
                    }
                }
                centre.push(c);
                mean.push(m);
                sin_radius.push((1.25 * widest).min(std::f64::consts::FRAC_PI_2).sin());
            }
        }
        Self { res, centre, mean, sin_radius, sub }
    }

    /// R.
    pub fn res(&self) -> usize {
        self.res
    }

    /// R².
    pub fn texels(&self) -> usize {
        self.res * self.res
    }

    /// The centre direction of texel `k`.
    pub fn centre(&self, k: usize) -> [f64; 3] {
        self.centre[k]
    }

    /// The midpoint sub-directions of texel `k`.
    pub fn sub_directions(&self, k: usize) -> &[[f64; 3]] {
        &self.sub[k * SUB * SUB..(k + 1) * SUB * SUB]
    }

    /// The texel's clamped cosine `c_k(n) = R² ∫∫_texel max(0, n·ω) ds dt` (module docs).
    pub fn clamped_cosine(&self, k: usize, n: [f64; 3]) -> f64 {
        let at_centre = dot(n, self.centre[k]);
        if at_centre > self.sin_radius[k] {
            dot(n, self.mean[k])
        } else if at_centre < -self.sin_radius[k] {
            0.0
        } else {
            self.sub_directions(k).iter().map(|&d| dot(n, d).max(0.0)).sum::<f64>() / (SUB * SUB) as f64
        }
    }
}
