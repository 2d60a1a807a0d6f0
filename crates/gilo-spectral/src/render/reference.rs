//! The reference with no wavelength noise: dense spectra on the 5 nm grid, each material its
//! fitted operator sampled as a matrix ([`crate::dense::DenseOperator`]).
//!
//! It carries the camera's importance `W_c = c̄(λ) Δλ` (c = x, y, z) through each transposed
//! matrix, `W_c[i] ← Σ_o A[o][i] W_c[o]`, and a connection adds `Σ_i W_c[i] g(λ_i)`: the
//! grid's Riemann sum of Eq. 17, exact for every operator up to the grid.
//!
//! The importance after a vertex depends on the sequence of materials alone, so each state
//! memoises it by that sequence (up to [`CACHE_ENTRIES`] sequences): the same numbers, computed
//! once per tile instead of once per path. The reference's cost is not compared, and none of
//! the compared estimators memoises.

use super::estimator::PathSpectrum;
use super::material::{Emission, Material, Observer};
use gilo_core::Result;
use gilo_core::synthetic::Rng;
use std::collections::HashMap;

/// The most material sequences a state memoises.
pub const CACHE_ENTRIES: usize = 4096;

/// The dense state of one path.
pub struct Dense<'a> {
    observer: &'a Observer,
    importance: [Vec<f64>; 3],
    next: Vec<f64>,
    sequence: Vec<u32>,
    cache: HashMap<Vec<u32>, [Vec<f64>; 3]>,
}

impl<'a> Dense<'a> {
    /// A state over `observer`.
    pub fn new(observer: &'a Observer) -> Self {
        let importance = observer.dense.clone();
        Self { observer, importance, next: Vec::new(), sequence: Vec::new(), cache: HashMap::new() }
    }
}

/// `v ← Aᵀ v` for a row-major `n × n` matrix, rows outer so that memory is read in order.
pub fn apply_transpose(matrix: &[f64], v: &mut [f64], next: &mut Vec<f64>) {
    let n = v.len();
    next.clear();
    next.resize(n, 0.0);
    for (row, &w) in matrix.chunks_exact(n).zip(v.iter()) {
        if w != 0.0 {
            next.iter_mut().zip(row).for_each(|(o, a)| *o += a * w);
        }
    }
    v.copy_from_slice(next);
}

impl<'a> PathSpectrum<'a> for Dense<'a> {
    fn begin(&mut self, _: &mut Rng) {
        for (w, init) in self.importance.iter_mut().zip(&self.observer.dense) {
            w.copy_from_slice(init);
        }
        self.sequence.clear();
    }

    fn push(&mut self, m: &'a Material, _: &mut Rng) -> Result<bool> {
        self.sequence.push(m.index);
        if let Some(known) = self.cache.get(&self.sequence) {
            for (w, k) in self.importance.iter_mut().zip(known) {
                w.copy_from_slice(k);
            }
            return Ok(true);
        }
        for w in &mut self.importance {
            apply_transpose(&m.dense.matrix, w, &mut self.next);
        }
        if self.cache.len() < CACHE_ENTRIES {
            self.cache.insert(self.sequence.clone(), self.importance.clone());
        }
        Ok(true)
    }

    fn connect(&mut self, e: &Emission, _: &mut Rng) -> Result<[f64; 3]> {
        Ok(self.importance.each_ref().map(|w| w.iter().zip(&e.dense).map(|(a, b)| a * b).sum()))
    }
}
