//! Fourier symbols of the MAC finite differences, per axis.

use crate::{Complex, Grid};

/// One-dimensional symbols for wavenumber index `k` in `0..n` (θ = 2πk/n):
/// backward difference (centre → face) `(1 - e^{-iθ})/h` and `-` 7-point Laplacian part
/// `4 sin²(θ/2)/h²`. The forward difference (face → centre) is `-conj(grad)`, so
/// divergence∘gradient is exactly the 7-point Laplacian. `average` (centre → face,
/// `(1 + e^{-iθ})/2`) and `centred` (`i sin θ / h`) make up the off-diagonal part of
/// [`crate::operators::tensor_divergence`].
#[derive(Clone, Debug)]
pub struct Symbols {
    pub grad: Vec<Complex>,
    pub lap: Vec<f64>,
    pub average: Vec<Complex>,
    pub centred: Vec<Complex>,
}

impl Symbols {
    pub fn new(grid: &Grid) -> Self {
        let n = grid.n();
        let h = grid.h();
        let mut grad = Vec::with_capacity(n);
        let mut lap = Vec::with_capacity(n);
        let (mut average, mut centred) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for k in 0..n {
            let theta = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            grad.push(Complex::new(1.0 - theta.cos(), theta.sin()) / h);
            let s = (0.5 * theta).sin();
            lap.push(4.0 * s * s / (h * h));
            average.push(Complex::new(0.5 * (1.0 + theta.cos()), -0.5 * theta.sin()));
            centred.push(Complex::new(0.0, theta.sin() / h));
        }
        Symbols { grad, lap, average, centred }
    }

    /// Eigenvalue of `-Δ_h` for the mode with indices `(i, j, k)`.
    #[inline]
    pub fn neg_laplacian(&self, i: usize, j: usize, k: usize) -> f64 {
        self.lap[i] + self.lap[j] + self.lap[k]
    }
}
