//! The orthonormal 2D Haar transform of an R×R array (R a power of two) and its non-linear
//! approximation (Ng, Ramamoorthi and Hanrahan 2003, on the octahedral square).
//!
//! The non-standard decomposition: at each level the top-left `s × s` block is split into
//! 2×2 cells `(a b; c d)`, each giving the average `(a+b+c+d)/2` (into the top-left `s/2` block)
//! and the details `(a−b+c−d)/2`, `(a+b−c−d)/2`, `(a−b−c+d)/2` (into the other three quadrants);
//! then `s ← s/2`. Each step is an orthogonal 4×4 map, so the transform is orthonormal and
//! `Σ_k T[k] L[k] = Σ_k (HT)[k] (HL)[k]`: keeping the K largest `|(HT)[k]|` of a vertex and
//! transforming the environment fully gives `B ≈ Σ_{kept} (HT)[k] (HL)[k] / R²`.

use gilo_core::{GiloError, Result};

/// Checks that `res` is a power of two.
pub fn check_res(res: usize) -> Result<()> {
    if !res.is_power_of_two() {
        return Err(GiloError::InvalidArgument(format!(
            "the Haar transform needs the octahedral resolution R to be a power of two, R = {res}"
        )));
    }
    Ok(())
}

/// Transforms `data` (R×R, row-major) in place.
pub fn haar_2d(data: &mut [f64], res: usize) {
    let mut s = res;
    let mut tmp = vec![0.0; res * res];
    while s > 1 {
        let h = s / 2;
        for j in 0..h {
            for i in 0..h {
                let at = |x: usize, y: usize| data[y * res + x];
                let (a, b, c, d) =
                    (at(2 * i, 2 * j), at(2 * i + 1, 2 * j), at(2 * i, 2 * j + 1), at(2 * i + 1, 2 * j + 1));
                tmp[j * res + i] = (a + b + c + d) / 2.0;
                tmp[j * res + i + h] = (a - b + c - d) / 2.0;
                tmp[(j + h) * res + i] = (a + b - c - d) / 2.0;
                tmp[(j + h) * res + i + h] = (a - b - c + d) / 2.0;
            }
        }
        for j in 0..s {
            data[j * res..j * res + s].copy_from_slice(&tmp[j * res..j * res + s]);
        }
        s = h;
    }
}

/// The K largest-magnitude coefficients of `coefficients` as `(index, value)`, by decreasing
/// magnitude (ties: the lower index first).
pub fn top_k(coefficients: &[f64], k: usize) -> Vec<(u32, f64)> {
    let mut order: Vec<u32> = (0..coefficients.len() as u32).collect();
    let key = |i: &u32| coefficients[*i as usize].abs();
    let k = k.min(order.len());
    if k < order.len() {
        order.select_nth_unstable_by(k, |a, b| key(b).total_cmp(&key(a)).then(a.cmp(b)));
        order.truncate(k);
    }
    order.sort_by(|a, b| key(b).total_cmp(&key(a)).then(a.cmp(b)));
    order.into_iter().map(|i| (i, coefficients[i as usize])).collect()
}
