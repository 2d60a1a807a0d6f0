//! Environment maps: radiance over directions stored as an equirectangular or an equal-area
//! octahedral image, its integral `∫L dω`, and resampling between the layouts that conserves it.
//!
//! * **Equirect** (an interface): pixel (i, j) of a W×H map is `θ = π(j+½)/H` from +y and
//!   `φ = 2π(i+½)/W + rotation` ([`equirect_direction`]); its solid angle is exact per latitude
//!   band ([`equirect_pixel_solid_angle`]).
//! * **Octahedral**: an N×N map over the equal-area square ([`square_to_sphere`]); every texel
//!   covers exactly `4π/N²`. The rotation turns the map about +y like the equirect one.
//!
//! Lookups are bilinear in the layout's own texel grid: φ wraps, θ clamps at the poles, and the
//! octahedral square folds across its edges (the neighbour of edge texel (N−1, y) across the
//! right edge is (N−1, N−1−y); likewise on every side), so there is no seam.
//!
//! Resampling makes each output texel the solid-angle-weighted mean of the source over the
//! texel's footprint: M×M stratified points per texel in the output's parameter square, weighted
//! by the output layout's area element (sin θ for equirect, constant for octahedral), with M
//! chosen from the source-to-output texel ratio so that points fall at most half a source texel
//! apart. Hence `Σ L ΔΩ` is kept (to 0.5% on the shared maps, see the tests) and a small bright
//! source lands in the output texel that contains it.

use crate::directions::{
    equirect_pixel_solid_angle, equirect_to_sphere, sphere_to_equirect, sphere_to_square, square_to_sphere,
};
use gilo_core::{GiloError, Result};
use gilo_image::Image;
use rayon::prelude::*;
use std::f64::consts::PI;
use std::str::FromStr;

/// How an environment map's texels are laid out over the sphere.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// Latitude–longitude, W×H (usually W = 2H), row 0 at the zenith.
    Equirect,
    /// The equal-area octahedral square, N×N.
    Octahedral,
}

impl FromStr for Layout {
    type Err = GiloError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "equirect" => Ok(Layout::Equirect),
            "octahedral" => Ok(Layout::Octahedral),
            other => Err(GiloError::InvalidArgument(format!(
                "unknown environment layout '{other}' (expected equirect or octahedral)"
            ))),
        }
    }
}

impl std::fmt::Display for Layout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Layout::Equirect => "equirect",
            Layout::Octahedral => "octahedral",
        })
    }
}

/// An environment map: an image of C channels of radiance in a [`Layout`], turned by a rotation
/// about +y (degrees added to φ).
#[derive(Debug, Clone, PartialEq)]
pub struct EnvMap {
    layout: Layout,
    image: Image,
    rotation_deg: f64,
}

/// Turns a direction about +y by `deg` degrees, from +x towards +z (φ → φ + deg).
fn rotate_y(d: [f64; 3], deg: f64) -> [f64; 3] {
    if deg == 0.0 {
        return d;
    }
    let (s, c) = deg.to_radians().sin_cos();
    [d[0] * c - d[2] * s, d[1], d[0] * s + d[2] * c]
}

/// The luminance used to find the brightest texel: Rec. 709 weights for RGB, else the mean.
fn luminance(texel: &[f32]) -> f64 {
    match texel {
        [r, g, b, ..] => 0.2126 * *r as f64 + 0.7152 * *g as f64 + 0.0722 * *b as f64,
        _ => texel.iter().map(|&v| v as f64).sum::<f64>() / texel.len().max(1) as f64,
    }
}

impl EnvMap {
    /// A map over `image`, checking the layout's shape (octahedral maps are square) and that
    /// every sample is finite.
    pub fn new(image: Image, layout: Layout) -> Result<Self> {
        if layout == Layout::Octahedral && image.width != image.height {
            return Err(GiloError::Dimension(format!(
                "an octahedral map is square, got {}x{}",
                image.width, image.height
            )));
        }
        if image.width == 0 || image.height == 0 {
            return Err(GiloError::Dimension("an environment map needs at least one texel".into()));
        }
        if let Some(k) = image.data.iter().position(|v| !v.is_finite()) {
            let texel = k / image.channels;
            return Err(GiloError::NonFinite(format!(
                "radiance at texel ({}, {}) is {}",
                texel as u32 % image.width,
                texel as u32 / image.width,
                image.data[k]
            )));
        }
        Ok(Self { layout, image, rotation_deg: 0.0 })
    }

    /// The same map turned about +y by `deg` degrees (added to φ).
    pub fn with_rotation(self, deg: f64) -> Self {
        Self { rotation_deg: deg, ..self }
    }

    /// The layout.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// The texels.
    pub fn image(&self) -> &Image {
        &self.image
    }

    /// The map's texels, giving up the map.
    pub fn into_image(self) -> Image {
        self.image
    }

    /// The rotation about +y, in degrees.
    pub fn rotation_deg(&self) -> f64 {
        self.rotation_deg
    }

    /// The world direction of the parameter point `(s, t) ∈ [0, 1]²` of the layout.
    pub fn direction_at(&self, s: f64, t: f64) -> [f64; 3] {
        match self.layout {
            Layout::Equirect => equirect_to_sphere(s, t, self.rotation_deg),
            Layout::Octahedral => rotate_y(square_to_sphere(s, t), self.rotation_deg),
        }
    }

    /// The parameter point `(s, t)` of a world direction (a unit vector).
    pub fn point_of(&self, d: [f64; 3]) -> [f64; 2] {
        match self.layout {
            Layout::Equirect => sphere_to_equirect(d, self.rotation_deg),
            Layout::Octahedral => sphere_to_square(rotate_y(d, -self.rotation_deg)),
        }
    }

    /// The direction of the centre of texel (i, j).
    pub fn texel_direction(&self, i: u32, j: u32) -> [f64; 3] {
        let (w, h) = (self.image.width as f64, self.image.height as f64);
        self.direction_at((i as f64 + 0.5) / w, (j as f64 + 0.5) / h)
    }

    /// The solid angle of a texel of row j: `4π/N²` (octahedral) or the latitude band's share.
    pub fn texel_solid_angle(&self, j: u32) -> f64 {
        match self.layout {
            Layout::Equirect => equirect_pixel_solid_angle(j, self.image.width, self.image.height),
            Layout::Octahedral => 4.0 * PI / (self.image.width as f64 * self.image.height as f64),
        }
    }

    /// The angular size of one texel, `√ΔΩ` of the largest texel, in radians.
    pub fn texel_angle(&self) -> f64 {
        let largest = (0..self.image.height).map(|j| self.texel_solid_angle(j)).fold(0.0, f64::max);
        largest.sqrt()
    }

    /// `∫ L dω = Σ_texels L ΔΩ`, per channel.
    pub fn integral(&self) -> Vec<f64> {
        let c = self.image.channels;
        let w = self.image.width as usize;
        let mut sum = vec![0.0; c];
        for (j, row) in self.image.data.chunks_exact(w * c).enumerate() {
            let d_omega = self.texel_solid_angle(j as u32);
            for texel in row.chunks_exact(c) {
                for (s, &v) in sum.iter_mut().zip(texel) {
                    *s += v as f64 * d_omega;
                }
            }
        }
        sum
    }

    /// The texel of largest luminance (the first, in row order, on ties).
    pub fn brightest_texel(&self) -> (u32, u32) {
        let c = self.image.channels;
        let best = self.image.data.chunks_exact(c).enumerate().fold((0, f64::NEG_INFINITY), |best, (k, texel)| {
            let l = luminance(texel);
            if l > best.1 { (k, l) } else { best }
        });
        let w = self.image.width as usize;
        ((best.0 % w) as u32, (best.0 / w) as u32)
    }

    /// The texel index of row `y` and column `x` after the layout's wrap: φ wraps and θ clamps
    /// (equirect); the square folds across its edges (octahedral).
    fn wrap(&self, x: i64, y: i64) -> (usize, usize) {
        let (w, h) = (self.image.width as i64, self.image.height as i64);
        match self.layout {
            Layout::Equirect => (x.rem_euclid(w) as usize, y.clamp(0, h - 1) as usize),
            Layout::Octahedral => {
                let (mut x, mut y) = (x, y);
                if x < 0 || x >= w {
                    x = if x < 0 { -1 - x } else { 2 * w - 1 - x };
                    y = h - 1 - y;
                }
                if y < 0 || y >= h {
                    y = if y < 0 { -1 - y } else { 2 * h - 1 - y };
                    x = w - 1 - x;
                }
                (x.clamp(0, w - 1) as usize, y.clamp(0, h - 1) as usize)
            }
        }
    }

    /// Bilinear radiance at the parameter point `(s, t)`, added with weight `weight` into `out`.
    fn accumulate_at(&self, s: f64, t: f64, weight: f64, out: &mut [f64]) {
        let c = self.image.channels;
        let (w, h) = (self.image.width as f64, self.image.height as f64);
        let (x, y) = (s * w - 0.5, t * h - 0.5);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        for (dy, wy) in [(0, 1.0 - fy), (1, fy)] {
            for (dx, wx) in [(0, 1.0 - fx), (1, fx)] {
                let (i, j) = self.wrap(x0 as i64 + dx, y0 as i64 + dy);
                let base = (j * self.image.width as usize + i) * c;
                let k = weight * wx * wy;
                for (o, &v) in out.iter_mut().zip(&self.image.data[base..base + c]) {
                    *o += k * v as f64;
                }
            }
        }
    }

    /// Bilinear radiance in the world direction `d` (a unit vector), per channel.
    pub fn radiance(&self, d: [f64; 3]) -> Vec<f64> {
        let [s, t] = self.point_of(d);
        let mut out = vec![0.0; self.image.channels];
        self.accumulate_at(s, t, 1.0, &mut out);
        out
    }

    /// This map resampled into `layout` at `width`×`height` texels (octahedral: square), keeping
    /// the rotation: each output texel is the solid-angle-weighted mean of this map over the
    /// texel's footprint (see the module docs).
    pub fn resample(&self, layout: Layout, width: u32, height: u32) -> Result<EnvMap> {
        self.resample_turned(layout, width, height, self.rotation_deg)
    }

    /// This map resampled as [`EnvMap::resample`] into an unturned `layout` map: texel
    /// directions are world directions, so the rotation is baked into the texels (what a
    /// consumer that reads texels by their world direction, such as a transport, needs).
    pub fn resample_in_world(&self, layout: Layout, width: u32, height: u32) -> Result<EnvMap> {
        self.resample_turned(layout, width, height, 0.0)
    }

    /// The resampling into a `layout` map turned by `rotation_deg`.
    fn resample_turned(&self, layout: Layout, width: u32, height: u32, rotation_deg: f64) -> Result<EnvMap> {
        if width == 0 || height == 0 || width > gilo_image::MAX_SIDE || height > gilo_image::MAX_SIDE {
            return Err(GiloError::InvalidArgument(format!(
                "output size {width}x{height} must be between 1 and {} per side",
                gilo_image::MAX_SIDE
            )));
        }
        let c = self.image.channels;
        let target = EnvMap::new(Image::zeros(width, height, c), layout)?.with_rotation(rotation_deg);
        let ratio = (self.image.width as f64 * self.image.height as f64) / (width as f64 * height as f64);
        let m = (2.0 * ratio.sqrt()).ceil().clamp(2.0, 32.0) as usize;
        let (w, h) = (width as f64, height as f64);
        let mut data = vec![0f32; width as usize * height as usize * c];
        data.par_chunks_mut(width as usize * c).enumerate().for_each(|(j, row)| {
            let mut acc = vec![0.0; c];
            for (i, texel) in row.chunks_exact_mut(c).enumerate() {
                acc.iter_mut().for_each(|a| *a = 0.0);
                let mut total_weight = 0.0;
                for b in 0..m {
                    let t = (j as f64 + (b as f64 + 0.5) / m as f64) / h;
                    let area = match layout {
                        Layout::Equirect => (PI * t).sin(),
                        Layout::Octahedral => 1.0,
                    };
                    for a in 0..m {
                        let s = (i as f64 + (a as f64 + 0.5) / m as f64) / w;
                        let [ss, st] = self.point_of(target.direction_at(s, t));
                        self.accumulate_at(ss, st, area, &mut acc);
                        total_weight += area;
                    }
                }
                for (o, a) in texel.iter_mut().zip(&acc) {
                    *o = (a / total_weight) as f32;
                }
            }
        });
        EnvMap::new(Image::from_data(width, height, c, data)?, layout).map(|e| e.with_rotation(rotation_deg))
    }
}

/// The angle in radians between two unit vectors (stable near 0 and π).
pub fn angle_between(a: [f64; 3], b: [f64; 3]) -> f64 {
    let cross = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let sin = (cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2]).sqrt();
    let cos = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    sin.atan2(cos)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(layout: Layout, w: u32, h: u32, f: impl Fn([f64; 3]) -> f32) -> EnvMap {
        let blank = EnvMap::new(Image::zeros(w, h, 1), layout).unwrap();
        let data = (0..h).flat_map(|j| (0..w).map(move |i| (i, j))).map(|(i, j)| f(blank.texel_direction(i, j)));
        EnvMap::new(Image::from_data(w, h, 1, data.collect()).unwrap(), layout).unwrap()
    }

    #[test]
    fn constant_radiance_integrates_to_four_pi_in_both_layouts() {
        for (layout, w, h) in [(Layout::Equirect, 64, 32), (Layout::Octahedral, 17, 17)] {
            let m = map(layout, w, h, |_| 1.0);
            assert!((m.integral()[0] - 4.0 * PI).abs() < 1e-9, "{layout}");
        }
    }

    #[test]
    fn texel_directions_map_back_to_their_texels() {
        for layout in [Layout::Equirect, Layout::Octahedral] {
            let m = map(layout, 32, if layout == Layout::Equirect { 16 } else { 32 }, |_| 0.0).with_rotation(37.0);
            for (i, j) in [(0, 0), (5, 3), (31, 15), (16, 8)] {
                let [s, t] = m.point_of(m.texel_direction(i, j));
                let (x, y) = (s * m.image.width as f64 - 0.5, t * m.image.height as f64 - 0.5);
                assert!((x - i as f64).abs() < 1e-9 && (y - j as f64).abs() < 1e-9, "{layout} ({i},{j}): {x},{y}");
            }
        }
    }

    #[test]
    fn octahedral_fold_joins_neighbouring_directions_across_every_edge() {
        // The texel that an out-of-square neighbour folds to must lie next to the edge texel on
        // the sphere (within two texels, but not the texel itself), on all four sides and at the
        // corners. A clamp pairs a texel with itself; a fold without the mirror pairs texels up
        // to half the sphere apart.
        let n = 32;
        let m = map(Layout::Octahedral, n, n, |_| 0.0);
        let limit = 2.0 * m.texel_angle();
        let last = n as i64 - 1;
        for k in 0..n as i64 {
            for ((x, y), (ox, oy)) in
                [((0, k), (-1, k)), ((last, k), (n as i64, k)), ((k, 0), (k, -1)), ((k, last), (k, n as i64))]
                    .into_iter()
                    .chain([((0, 0), (-1, -1)), ((last, last), (n as i64, n as i64)), ((0, last), (-1, n as i64))])
            {
                let (i, j) = m.wrap(ox, oy);
                let angle = angle_between(m.texel_direction(x as u32, y as u32), m.texel_direction(i as u32, j as u32));
                assert!(angle <= limit, "({x},{y}) → ({ox},{oy}) folds to ({i},{j}), {angle} rad away");
                assert!(angle > 0.05 * m.texel_angle(), "({x},{y}) → ({ox},{oy}) folds onto itself (a clamp)");
            }
        }
    }

    #[test]
    fn linear_radiance_survives_resampling() {
        let f = |d: [f64; 3]| (2.0 + d[0] + 0.5 * d[1] - 0.25 * d[2]) as f32;
        let src = map(Layout::Equirect, 256, 128, f);
        let oct = src.resample(Layout::Octahedral, 64, 64).unwrap();
        for (i, j) in [(3, 3), (32, 10), (60, 50), (20, 40)] {
            let d = oct.texel_direction(i, j);
            let got = oct.image().get(i, j, 0) as f64;
            assert!((got - f(d) as f64).abs() < 0.02, "({i},{j}) {got} vs {}", f(d));
        }
        let ratio = oct.integral()[0] / src.integral()[0];
        assert!((ratio - 1.0).abs() < 1e-3, "{ratio}");
    }

    #[test]
    fn resampling_in_world_bakes_the_rotation_into_the_texels() {
        let f = |d: [f64; 3]| (3.0 + d[0] + 2.0 * d[2]) as f32;
        let src = map(Layout::Equirect, 256, 128, f).with_rotation(90.0);
        let world = src.resample_in_world(Layout::Octahedral, 32, 32).unwrap();
        assert_eq!(world.rotation_deg(), 0.0);
        for (i, j) in [(3, 3), (16, 10), (28, 25)] {
            // The texel of world direction d holds the source's radiance in d.
            let d = world.texel_direction(i, j);
            let want = src.radiance(d)[0];
            let got = world.image().get(i, j, 0) as f64;
            assert!((got - want).abs() < 0.05, "({i},{j}) {got} vs {want}");
        }
    }

    #[test]
    fn bad_maps_are_rejected() {
        assert!(EnvMap::new(Image::zeros(4, 2, 3), Layout::Octahedral).is_err());
        let mut nan = Image::zeros(4, 2, 3);
        nan.data[5] = f32::NAN;
        assert!(EnvMap::new(nan, Layout::Equirect).is_err());
        let m = EnvMap::new(Image::zeros(4, 2, 3), Layout::Equirect).unwrap();
        assert!(m.resample(Layout::Octahedral, 0, 0).is_err());
    }
}
