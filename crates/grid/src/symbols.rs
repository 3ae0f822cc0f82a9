//! Fourier symbols of the MAC finite differences, per axis.

use crate::{Complex, Grid};

/// One-dimensional symbols for wavenumber index `k` in `0..n` (θ = 2πk/n):
/// backward difference (centre → face) `(1 - e^{-iθ})/h` and `-` 7-point Laplacian part
/// `4 sin²(θ/2)/h²`. The forward difference (face → centre) is `-conj(grad)`, so
/// divergence∘gradient is exactly the 7-point Laplacian.
#[derive(Clone, Debug)]
pub struct Symbols {
    pub grad: Vec<Complex>,
    pub lap: Vec<f64>,
}

impl Symbols {
    pub fn new(grid: &Grid) -> Self {
        let n = grid.n();
        let h = grid.h();
        let mut grad = Vec::with_capacity(n);
        let mut lap = Vec::with_capacity(n);
        for k in 0..n {
            let theta = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            grad.push(Complex::new(1.0 - theta.cos(), theta.sin()) / h);
            let s = (0.5 * theta).sin();
            lap.push(4.0 * s * s / (h * h));
        }
        Symbols { grad, lap }
    }

    /// Eigenvalue of `-Δ_h` for the mode with indices `(i, j, k)`.
    #[inline]
    pub fn neg_laplacian(&self, i: usize, j: usize, k: usize) -> f64 {
        self.lap[i] + self.lap[j] + self.lap[k]
    }
}
