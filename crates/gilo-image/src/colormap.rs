//! Colour maps and tone mapping for PNG previews.
//!
//! * Scalar, non-negative data: **viridis** (10 stops of matplotlib's map, linearly
//!   interpolated in sRGB) over `[min, max]`.
//! * Scalar, signed data: a **diverging** blue–white–red map over `[−m, m]`, `m = max|v|`, so
//!   zero is white.
//! * Colour data: exposure `k = 1/P99(max(R, G, B))` (the 99th percentile over pixels), then
//!   `sRGB(clamp(k·v, 0, 1))` per channel, with the sRGB OETF (`12.92v` below 0.0031308, else
//!   `1.055 v^{1/2.4} − 0.055`).

/// Viridis stops (sRGB, 0..255), evenly spaced on [0, 1].
const VIRIDIS: [[u8; 3]; 10] = [
    [68, 1, 84],
    [72, 40, 120],
    [62, 73, 137],
    [49, 104, 142],
    [38, 130, 142],
    [31, 158, 137],
    [53, 183, 121],
    [110, 206, 88],
    [181, 222, 43],
    [253, 231, 37],
];

/// Blue–white–red stops (sRGB) at −1, 0, 1.
const DIVERGING: [[u8; 3]; 3] = [[59, 76, 192], [247, 247, 247], [180, 4, 38]];

fn lerp_stops(stops: &[[u8; 3]], t: f32) -> [u8; 3] {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let x = t * (stops.len() - 1) as f32;
    let i = (x.floor() as usize).min(stops.len() - 2);
    let f = x - i as f32;
    let mut out = [0u8; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let v = stops[i][c] as f32 * (1.0 - f) + stops[i + 1][c] as f32 * f;
        *o = v.round() as u8;
    }
    out
}

/// Viridis at `t ∈ [0, 1]` (clamped; NaN maps to the first stop).
pub fn viridis(t: f32) -> [u8; 3] {
    lerp_stops(&VIRIDIS, t)
}

/// Diverging map at `s ∈ [−1, 1]`: blue at −1, white at 0, red at 1.
pub fn diverging(s: f32) -> [u8; 3] {
    lerp_stops(&DIVERGING, 0.5 * (s + 1.0))
}

/// The sRGB OETF of a linear value in [0, 1], as 8 bits.
pub fn srgb8(v: f32) -> u8 {
    let v = if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 };
    let s = if v <= 0.003_130_8 { 12.92 * v } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 };
    (s * 255.0).round() as u8
}

/// Inverse sRGB OETF: an encoded value in [0, 1] to linear.
pub fn srgb_to_linear(s: f32) -> f32 {
    if s <= 0.040_45 { s / 12.92 } else { ((s + 0.055) / 1.055).powf(2.4) }
}

/// Scalar samples to RGB8 by the rules above, over the samples' own range.
pub fn colour_map_scalar(values: &[f32]) -> Vec<u8> {
    let finite = values.iter().copied().filter(|v| v.is_finite());
    let (lo, hi) = finite.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    colour_map_range(values, lo, hi)
}

/// Scalar samples to RGB8 over a given range `[lo, hi]`, so that several images share one
/// scale: diverging over `[−m, m]`, `m = max(|lo|, |hi|)`, when `lo < 0`, else viridis over
/// `[lo, hi]` (values outside are clamped).
pub fn colour_map_range(values: &[f32], lo: f32, hi: f32) -> Vec<u8> {
    let mut out = Vec::with_capacity(values.len() * 3);
    if lo < 0.0 {
        let m = lo.abs().max(hi.abs()).max(f32::MIN_POSITIVE);
        for v in values {
            out.extend_from_slice(&diverging(v / m));
        }
    } else {
        let span = if hi > lo { hi - lo } else { 1.0 };
        let lo = if lo.is_finite() { lo } else { 0.0 };
        for v in values {
            out.extend_from_slice(&viridis((v - lo) / span));
        }
    }
    out
}

/// Exposure `1/P99(max channel)` of interleaved colour samples with C channels (first 3 used).
pub fn exposure(data: &[f32], channels: usize) -> f32 {
    let used = channels.min(3);
    let mut peaks: Vec<f32> = data
        .chunks_exact(channels)
        .map(|p| p[..used].iter().copied().filter(|v| v.is_finite()).fold(0.0, f32::max))
        .collect();
    if peaks.is_empty() {
        return 1.0;
    }
    let k = ((peaks.len() - 1) as f64 * 0.99) as usize;
    let (_, p99, _) = peaks.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
    if *p99 > 0.0 { 1.0 / *p99 } else { 1.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_are_monotone_at_the_ends() {
        assert_eq!(viridis(0.0), VIRIDIS[0]);
        assert_eq!(viridis(1.0), VIRIDIS[9]);
        assert_eq!(viridis(f32::NAN), VIRIDIS[0]);
        assert_eq!(diverging(0.0), DIVERGING[1]);
        assert_eq!(srgb8(1.0), 255);
        assert_eq!(srgb8(0.0), 0);
        assert!((srgb_to_linear(srgb8(0.5) as f32 / 255.0) - 0.5).abs() < 0.01);
    }
}
