//! One-dimensional regularized delta kernels φ(r) (r in grid spacings) and their registry.
//!
//! A kernel of even width `P = 2s` is supported on `|r| < s`. For a point at fractional
//! position `t ∈ [0, 1)` past its base node, [`Kernel::weights`] returns the `P` weights
//! `φ(t + s - 1 - k)` of the nodes `base - (s - 1) + k`, `k = 0..P`. Adding a kernel is one
//! new file implementing [`Kernel`] and one line in [`KERNELS`].

mod bkp6;
mod peskin4;

pub use bkp6::Bkp6;
pub use peskin4::Peskin4;

use crate::IbError;

/// Largest kernel width the spreading loops are compiled for.
pub const MAX_WIDTH: usize = 8;

/// Name of the default kernel.
pub const DEFAULT_KERNEL: &str = "bkp6";

/// Every kernel, looked up by [`Kernel::name`].
pub const KERNELS: &[&dyn Kernel] = &[&Bkp6, &Peskin4];

/// A 1-D regularized delta kernel.
pub trait Kernel: Send + Sync + 'static {
    /// Registry name (`"bkp6"`, `"peskin4"`).
    fn name(&self) -> &'static str;
    /// Number of nodes per axis a point touches: even, at most [`MAX_WIDTH`].
    fn width(&self) -> usize;
    /// Weights `out[k] = φ(t + width/2 - 1 - k)` for `t ∈ [0, 1)`; `out.len() == width()`.
    fn weights(&self, t: f64, out: &mut [f64]);
    /// φ(r) for any real `r` (zero outside the support), through [`Kernel::weights`].
    fn phi(&self, r: f64) -> f64 {
        let s = (self.width() / 2) as f64;
        if r.is_nan() || r.abs() >= s {
            return 0.0;
        }
        let fl = r.floor();
        let mut w = [0.0; MAX_WIDTH];
        self.weights(r - fl, &mut w[..self.width()]);
        w[(s - 1.0 - fl) as usize]
    }
}

/// The kernel registered under `name`.
pub fn kernel(name: &str) -> Result<&'static dyn Kernel, IbError> {
    KERNELS.iter().copied().find(|k| k.name() == name).ok_or_else(|| IbError::UnknownKernel {
        name: name.to_string(),
        allowed: KERNELS.iter().map(|k| format!("{:?}", k.name())).collect::<Vec<_>>().join(", "),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic pseudo-random shifts in [0, 1).
    pub(crate) fn shifts(count: usize) -> Vec<f64> {
        let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
        (0..count)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (s >> 11) as f64 / (1u64 << 53) as f64
            })
            .collect()
    }

    #[test]
    fn registry_widths_are_even_and_compiled() {
        for k in KERNELS {
            assert!(k.width() % 2 == 0 && k.width() <= MAX_WIDTH, "{}", k.name());
            assert_eq!(kernel(k.name()).unwrap().name(), k.name());
        }
        assert!(matches!(kernel("gauss"), Err(IbError::UnknownKernel { .. })));
    }

    #[test]
    fn weights_agree_with_phi_and_sum_to_one() {
        for k in KERNELS {
            let p = k.width();
            let s = (p / 2) as f64;
            for t in shifts(200) {
                let mut w = [0.0; MAX_WIDTH];
                k.weights(t, &mut w[..p]);
                let sum: f64 = w[..p].iter().sum();
                assert!((sum - 1.0).abs() < 1e-14, "{} sum {sum}", k.name());
                for (j, wj) in w[..p].iter().enumerate() {
                    assert!((wj - k.phi(t + s - 1.0 - j as f64)).abs() < 1e-15);
                    assert!(*wj >= -1e-16, "{} negative weight {wj} at t = {t}", k.name());
                }
            }
        }
    }
}
