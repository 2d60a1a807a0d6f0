//! A vectorisable `exp` for f32, shared bit-for-bit with `shaders/common.wgsl`.
//!
//! `exp(x) = 2^n · 2^f` with `t = x·log2(e)`, `n = round(t)` and `f = t − n ∈ [−½, ½]`; `2^f` is a
//! degree-5 polynomial fitted for minimum relative error on [−½, ½] (7.5e-8 in exact arithmetic)
//! and `2^n` is assembled from its exponent bits. `t` is clamped to [−126, [`EXP_MAX_T`]], so the
//! result is always finite and positive (never NaN or inf, even for `x = ±inf`).
//!
//! Measured against f64 `exp` (test `exp_error_bound`), the relative error is at most
//! `3e-7 + 8e-8·|x|` ([`exp_rel_error_bound`]), so ≤ [`EXP_MAX_REL_ERROR`] over x ∈ [−87, 44]; the
//! |x| term is the f32 rounding of `t = x·log2 e` (half an ulp of t), the constant the polynomial.

/// Largest `t = x·log2(e)` used: results saturate at `2^64 ≈ 1.8e19`, so that weights up to
/// 1e18 times it stay finite in f32.
pub const EXP_MAX_T: f32 = 64.0;

/// Documented bound on `|exp_approx(x) / exp(x) − 1|` for x ∈ [−87, 44] (f32 arithmetic).
pub const EXP_MAX_REL_ERROR: f64 = 7.3e-6;

/// The bound on `|exp_approx(x) / exp(x) − 1|` at `x`: `3e-7 + 8e-8·|x|` (for x ≥ −87).
pub fn exp_rel_error_bound(x: f64) -> f64 {
    3e-7 + 8e-8 * x.abs()
}

const LOG2E: f32 = std::f32::consts::LOG2_E;
/// `1.5·2^23`: adding it rounds an |t| < 2^22 to the nearest integer (ties to even).
const ROUND_MAGIC: f32 = 12_582_912.0;
const P0: f32 = 1.000_000_1;
const P1: f32 = 0.693_146_97;
const P2: f32 = 0.240_221_2;
const P3: f32 = 0.055_507_135;
const P4: f32 = 0.009_675_549;
const P5: f32 = 0.001_327_640_5;

/// `max(a, b)` as a plain compare-and-select, so it maps to one vector instruction.
#[inline(always)]
pub fn fmax(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// `min(a, b)` as a plain compare-and-select, so it maps to one vector instruction.
#[inline(always)]
pub fn fmin(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// `exp(x) ≈ 2^round(t) · p(t − round(t))`, `t = clamp(x·log2 e, −126, 64)`; relative error
/// ≤ [`EXP_MAX_REL_ERROR`]. Branch-free and written with plain `+`/`×` (no FMA), so scalar and
/// SIMD code give the same bits.
#[inline(always)]
pub fn exp_approx(x: f32) -> f32 {
    let t = fmin(fmax(x * LOG2E, -126.0), EXP_MAX_T);
    let k = t + ROUND_MAGIC;
    let n = k - ROUND_MAGIC;
    let f = t - n;
    let p = P0 + f * (P1 + f * (P2 + f * (P3 + f * (P4 + f * P5))));
    // The low mantissa bits of `k` hold `n` (two's complement); shifting `n + 127` into the
    // exponent field gives 2^n, and the high bits of `k` fall off the top.
    let scale = f32::from_bits(k.to_bits().wrapping_add(127) << 23);
    p * scale
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_error_bound() {
        let mut worst: f64 = 0.0;
        let n = 2_000_000;
        for i in 0..=n {
            let x = -87.0 + 131.0 * (i as f64) / (n as f64);
            let xf = x as f32;
            let exact = (xf as f64).exp();
            let rel = (exp_approx(xf) as f64 / exact - 1.0).abs();
            assert!(rel <= exp_rel_error_bound(xf as f64), "x {xf}: {rel}");
            worst = worst.max(rel);
        }
        eprintln!("exp_approx max relative error over [-87, 44]: {worst:.3e}");
        assert!(worst <= EXP_MAX_REL_ERROR, "worst {worst}");
        // Near zero (the range that dominates splatting) the error is a few ulp.
        let mut near: f64 = 0.0;
        for i in 0..=100_000 {
            let xf = (-20.0 * i as f64 / 100_000.0) as f32;
            near = near.max((exp_approx(xf) as f64 / (xf as f64).exp() - 1.0).abs());
        }
        eprintln!("exp_approx max relative error over [-20, 0]: {near:.3e}");
        assert!(near < 1.4e-6, "near {near}");
    }

    #[test]
    fn exp_saturates_without_nan() {
        for x in [f32::NEG_INFINITY, -1e30, -200.0, 100.0, 1e30, f32::INFINITY] {
            let e = exp_approx(x);
            assert!(e.is_finite() && e > 0.0, "{x} -> {e}");
        }
        assert!((exp_approx(0.0) - 1.0).abs() < 2e-7);
    }
}
