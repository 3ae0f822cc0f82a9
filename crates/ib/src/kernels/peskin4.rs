//! The classic 4-point kernel of Peskin (Acta Numerica 2002): C¹, support |r| < 2, Σφ = 1,
//! even and odd sums 1/2, zero first moment, Σφ² = 3/8.

use super::Kernel;

/// `φ(r) = (3 - 2|r| + √(1 + 4|r| - 4r²))/8` for |r| ≤ 1 and
/// `(5 - 2|r| - √(-7 + 12|r| - 4r²))/8` for 1 ≤ |r| ≤ 2.
pub struct Peskin4;

impl Kernel for Peskin4 {
    fn name(&self) -> &'static str {
        "peskin4"
    }
    fn width(&self) -> usize {
        4
    }
    #[inline]
    fn weights(&self, t: f64, out: &mut [f64]) {
        // Nodes at distances t + 1, t, t - 1, t - 2; every branch shares √(1 + 4t - 4t²).
        let q = (1.0 + 4.0 * t * (1.0 - t)).sqrt();
        out[0] = (3.0 - 2.0 * t - q) * 0.125;
        out[1] = (3.0 - 2.0 * t + q) * 0.125;
        out[2] = (1.0 + 2.0 * t + q) * 0.125;
        out[3] = (1.0 + 2.0 * t - q) * 0.125;
    }
}
