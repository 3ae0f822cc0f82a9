//! The 6-point C³ kernel of Bao, Kaye & Peskin (J. Comput. Phys. 2016), derived here from its
//! defining conditions rather than copied.
//!
//! For a fractional shift `t`, the weights `w_k = φ(t + 2 - k)`, `k = 0..6`, satisfy five linear
//! conditions — `Σ w = 1`, even sum `1/2`, `Σ d w = 0`, `Σ d² w = K`, `Σ d³ w = 0` with
//! `d_k = t + 2 - k` — and the quadratic one `Σ w² = C = 67/128 - 11K/32 + 3K²/32`. Solving the
//! linear conditions for `w_0..w_4` in terms of the outermost weight `w_5 = φ(t - 3)` gives
//! cubics in `t` plus fixed multiples of `w_5` (below); substituting them into `Σ w² = C` gives
//! `28 w_5² + b(t) w_5 + c(t) = 0` with
//!
//! ```text
//! b(t) = -(84 K t + 18 K + 28 t³ + 18 t² - 88 t - 27) / 12
//! c(t) = t² (180 K² + 120 K t² - 354 K + 20 t⁴ - 109 t² + 161) / 288
//! ```
//!
//! and the root that vanishes at `t = 0` (so that φ(±3) = 0) is taken, in the cancellation-free
//! form `w_5 = -2c / (b + √(b² - 112 c))`. `K = 59/60 - √29/20` is the smallest value for which
//! the weights stay nonnegative and φ has three continuous derivatives (checked in the tests).

use super::Kernel;

/// Second moment of the 6-point kernel, `59/60 - √29/20 ≈ 0.714075`.
pub const K: f64 = 59.0 / 60.0 - 0.269_258_240_356_725_2; // √29/20

/// The 6-point C³ kernel; see the module documentation.
pub struct Bkp6;

impl Kernel for Bkp6 {
    fn name(&self) -> &'static str {
        "bkp6"
    }
    fn width(&self) -> usize {
        6
    }
    #[inline]
    fn weights(&self, t: f64, out: &mut [f64]) {
        let t2 = t * t;
        let t3 = t2 * t;
        let b = -(84.0 * K * t + 18.0 * K + 28.0 * t3 + 18.0 * t2 - 88.0 * t - 27.0) / 12.0;
        let c = t2 * (180.0 * K * K + 120.0 * K * t2 - 354.0 * K + 20.0 * t2 * t2 - 109.0 * t2 + 161.0)
            / 288.0;
        let w5 = -2.0 * c / (b + (b * b - 112.0 * c).max(0.0).sqrt());
        let odd = t3 / 6.0 + t * (K / 2.0 - 2.0 / 3.0); // the part of w_1 odd in t
        let even = K / 8.0 + t2 / 8.0 - 1.0 / 16.0;
        let lin = t * (K / 4.0 - 1.0 / 12.0) + t3 / 12.0;
        out[0] = even - lin + w5;
        out[1] = odd - 3.0 * w5 + 0.25;
        out[2] = 0.625 - K / 4.0 - t2 / 4.0 + 2.0 * w5;
        out[3] = -odd + 2.0 * w5 + 0.25;
        out[4] = even + lin - 3.0 * w5;
        out[5] = w5;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::tests::shifts;

    #[test]
    fn k_is_the_published_constant() {
        assert!((K - (59.0 / 60.0 - 29f64.sqrt() / 20.0)).abs() < 1e-16);
        assert!((K - 0.714075).abs() < 1e-6);
    }

    #[test]
    fn defining_conditions_hold_at_random_shifts() {
        let c = 67.0 / 128.0 - 11.0 * K / 32.0 + 3.0 * K * K / 32.0;
        for t in shifts(500) {
            let mut w = [0.0; 6];
            Bkp6.weights(t, &mut w);
            let d: Vec<f64> = (0..6).map(|k| t + 2.0 - k as f64).collect();
            let m = |p: i32| (0..6).map(|k| d[k].powi(p) * w[k]).sum::<f64>();
            assert!((w[0] + w[2] + w[4] - 0.5).abs() < 1e-14);
            assert!(m(1).abs() < 1e-14 && (m(2) - K).abs() < 1e-13 && m(3).abs() < 1e-13);
            assert!((w.iter().map(|x| x * x).sum::<f64>() - c).abs() < 1e-14);
        }
    }
}
