//! Image error metrics, over every pixel or over the pixels a mask selects.
//!
//! A mask has one flag per pixel (`W·H`, row 0 first) and selects all channels of the pixels it
//! sets. Sums are in f64.
//!
//! * [`mse`]: the mean of `(x − y)²` over the selected samples.
//! * [`rel_l2`]: `‖x − y‖₂ / ‖y‖₂`, `y` the reference.
//! * [`norm_ratio`]: `‖a‖₂ / ‖b‖₂`, e.g. a Monte Carlo standard-error image against its estimate.
//! * [`psnr`]: `10 log₁₀(peak² / MSE)` in dB.

use crate::Image;
use gilo_core::{GiloError, Result};

/// The pixels a metric reads: all of them, or those whose flag is set.
pub type Mask<'a> = Option<&'a [bool]>;

/// Checks that `a` and `b` have one shape and that `mask` has one flag per pixel.
fn check(a: &Image, b: &Image, mask: Mask) -> Result<()> {
    if (a.width, a.height, a.channels) != (b.width, b.height, b.channels) {
        return Err(GiloError::Dimension(format!(
            "a {}x{}x{} image against a {}x{}x{} one",
            a.width, a.height, a.channels, b.width, b.height, b.channels
        )));
    }
    match mask {
        Some(m) if m.len() != a.data.len() / a.channels.max(1) => {
            Err(GiloError::Dimension(format!("a mask of {} flags for a {}x{} image", m.len(), a.width, a.height)))
        }
        _ => Ok(()),
    }
}

/// `(Σ f(a, b), selected samples)` over the samples of the selected pixels.
fn masked_sum(a: &Image, b: &Image, mask: Mask, f: impl Fn(f64, f64) -> f64) -> Result<(f64, usize)> {
    check(a, b, mask)?;
    let c = a.channels.max(1);
    let (mut sum, mut count) = (0.0, 0);
    for (p, (pa, pb)) in a.data.chunks_exact(c).zip(b.data.chunks_exact(c)).enumerate() {
        if mask.is_none_or(|m| m[p]) {
            sum += pa.iter().zip(pb).map(|(x, y)| f(f64::from(*x), f64::from(*y))).sum::<f64>();
            count += c;
        }
    }
    Ok((sum, count))
}

/// Mean squared difference over the selected samples (0 when none is selected).
pub fn mse(x: &Image, y: &Image, mask: Mask) -> Result<f64> {
    let (sum, n) = masked_sum(x, y, mask, |a, b| (a - b) * (a - b))?;
    Ok(if n == 0 { 0.0 } else { sum / n as f64 })
}

/// Relative L2 error `‖x − y‖₂ / ‖y‖₂` over the selected pixels, `y` the reference.
pub fn rel_l2(x: &Image, y: &Image, mask: Mask) -> Result<f64> {
    let (num, _) = masked_sum(x, y, mask, |a, b| (a - b) * (a - b))?;
    let (den, _) = masked_sum(y, y, mask, |b, _| b * b)?;
    Ok((num / den.max(f64::MIN_POSITIVE)).sqrt())
}

/// `‖a‖₂ / ‖b‖₂` over the selected pixels.
pub fn norm_ratio(a: &Image, b: &Image, mask: Mask) -> Result<f64> {
    let (num, _) = masked_sum(a, b, mask, |x, _| x * x)?;
    let (den, _) = masked_sum(b, b, mask, |y, _| y * y)?;
    Ok((num / den.max(f64::MIN_POSITIVE)).sqrt())
}

/// PSNR in dB, `10 log₁₀(peak² / MSE)`, with the MSE floored at 1e-300 (so equal images give a
/// large finite value).
pub fn psnr(x: &Image, y: &Image, peak: f64, mask: Mask) -> Result<f64> {
    Ok(10.0 * (peak * peak / mse(x, y, mask)?.max(1e-300)).log10())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(data: &[f32]) -> Image {
        Image::from_data(2, 1, 2, data.to_vec()).unwrap()
    }

    #[test]
    fn metrics_match_hand_computed_values() {
        let (x, y) = (image(&[1.0, 2.0, 3.0, 4.0]), image(&[1.0, 1.0, 3.0, 2.0]));
        assert!((mse(&x, &y, None).unwrap() - 5.0 / 4.0).abs() < 1e-12);
        assert!((rel_l2(&x, &y, None).unwrap() - (5.0f64 / 15.0).sqrt()).abs() < 1e-12);
        let first = [true, false];
        assert!((rel_l2(&x, &y, Some(&first)).unwrap() - 0.5f64.sqrt()).abs() < 1e-12);
        assert!((mse(&x, &y, Some(&[false, true])).unwrap() - 2.0).abs() < 1e-12);
        assert!((norm_ratio(&y, &x, None).unwrap() - (15.0f64 / 30.0).sqrt()).abs() < 1e-12);
        assert!((psnr(&x, &y, 2.0, None).unwrap() - 10.0 * (4.0f64 / 1.25).log10()).abs() < 1e-12);
        assert_eq!(mse(&x, &y, Some(&[false, false])).unwrap(), 0.0);
    }

    #[test]
    fn shapes_and_masks_are_checked() {
        let x = image(&[1.0; 4]);
        let other = Image::from_data(1, 2, 2, vec![1.0; 4]).unwrap();
        assert!(rel_l2(&x, &other, None).is_err());
        assert!(mse(&x, &x, Some(&[true])).is_err());
    }
}
