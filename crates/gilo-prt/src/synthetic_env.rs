//! Synthetic equirect environment maps (128×64, RGB) unlike the shared ones, for checking
//! environment fits on maps they were not tuned on: a night sky whose light is in ~20 coloured
//! stars, a sunrise with its sun on the equirect seam, and an interior lit by a ceiling panel
//! and a window.

use gilo_core::Result;
use gilo_core::synthetic::Rng;
use gilo_image::Image;
use gilo_scene::directions::equirect_direction;

/// A W×H equirect map from a radiance function of the direction (pixel centres).
fn equirect(w: u32, h: u32, f: impl Fn([f64; 3], u32, u32) -> [f32; 3]) -> Result<Image> {
    let data = (0..h)
        .flat_map(|j| (0..w).map(move |i| (i, j)))
        .flat_map(|(i, j)| f(equirect_direction(i, j, w, h, 0.0), i, j));
    Image::from_data(w, h, 3, data.collect())
}

/// A dim blue-black sky with 20 single-pixel stars of different colours and brightnesses.
pub fn night_sky() -> Result<Image> {
    let (w, h) = (128, 64);
    let mut rng = Rng::new(3);
    let stars: Vec<(u32, u32, [f32; 3])> = (0..20)
        .map(|k| {
            let b = rng.uniform(20.0, 400.0) as f32;
            let colour = [[1.0, 0.6, 0.3], [0.5, 0.7, 1.0], [1.0, 1.0, 0.9], [0.9, 0.3, 0.2]][k % 4];
            (rng.below(w as usize) as u32, rng.below(h as usize / 2) as u32 + 2, colour.map(|c| c * b))
        })
        .collect();
    equirect(w, h, |d, i, j| {
        let sky = [0.004, 0.006, 0.015].map(|c| c * (1.0 + d[1].max(0.0) as f32));
        stars.iter().find(|s| (s.0, s.1) == (i, j)).map_or(sky, |s| s.2)
    })
}

/// A warm sun low on the horizon right on the equirect seam (φ = 0: the map's left and right
/// edges), with a glow, over an orange-to-blue sky and a dark ground.
pub fn sunrise() -> Result<Image> {
    let sun = [0.985f64.sqrt() * 1.0, 0.12, 0.0];
    let n = (sun[0] * sun[0] + sun[1] * sun[1]).sqrt();
    let sun = [sun[0] / n, sun[1] / n, 0.0];
    equirect(128, 64, |d, _, _| {
        let c = d[0] * sun[0] + d[1] * sun[1] + d[2] * sun[2];
        let glow = (30.0 * (c - 1.0)).exp() as f32;
        let disc = if c > (0.035f64).cos() { 3000.0 } else { 0.0 };
        let up = d[1].max(0.0) as f32;
        let sky = if d[1] > 0.0 { [0.9 - 0.6 * up, 0.5 - 0.1 * up, 0.3 + 0.6 * up] } else { [0.05, 0.04, 0.03] };
        [0, 1, 2].map(|k| sky[k] + glow * [20.0, 9.0, 3.0][k] + disc * [1.0, 0.8, 0.5][k])
    })
}

/// An interior: dim warm walls, a bright white ceiling panel, a blue window on one side.
pub fn interior() -> Result<Image> {
    equirect(128, 64, |d, _, _| {
        let wall = [0.3, 0.25, 0.2];
        if d[1] > 0.9 {
            [40.0, 38.0, 35.0]
        } else if d[0] > 0.8 && d[1].abs() < 0.4 {
            [3.0, 5.0, 9.0]
        } else if d[1] < -0.3 {
            [0.1, 0.08, 0.06]
        } else {
            wall
        }
    })
}
