//! Evaluator of the fitted eigenframe moments: piecewise tensor Chebyshev on the mapped square.
//!
//! The ordered eigenvalues `μ1 ≥ μ2 ≥ μ3` (sum 1) map to `r = 1 - 3μ3`,
//! `s = (μ1 - μ2)/(μ1 + μ2 - 2μ3)` in `[0, 1]²`; the table holds, per patch of a tensor mesh, the
//! Chebyshev coefficients of `g_k = (S_k - S_k^iso)/r` for `S_k = S_1111, S_1122, S_2222` (see
//! `python/activefiber/closure/table.py`, which writes them). The remaining `S_iijj` follow from
//! `Σ_j S_iijj = μ_i`, so the trace identities hold to round-off and `Q = I/3` gives the isotropic
//! tensor exactly.

use crate::error::ClosureError;

/// Largest supported polynomial degree per variable.
pub const MAX_DEGREE: usize = 63;
const S_ISO: [f64; 3] = [1.0 / 5.0, 1.0 / 15.0, 1.0 / 5.0];

/// Piecewise Chebyshev table of the three fitted eigenframe moments.
#[derive(Debug, Clone)]
pub struct MomentTable {
    r_axis: Axis,
    s_axis: Axis,
    n: usize,
    /// Per patch `(ir, is)`: `n * n * 3` values ordered `[i][j][k]`.
    coeffs: Vec<f64>,
}

fn check_breaks(name: &'static str, b: &[f64]) -> Result<(), ClosureError> {
    let ok = b.len() >= 2
        && b[0] == 0.0
        && b[b.len() - 1] == 1.0
        && b.windows(2).all(|w| w[1] > w[0]);
    if ok {
        Ok(())
    } else {
        Err(ClosureError::Breaks { name, got: b.len() })
    }
}

/// Chebyshev values `T_0(x) .. T_{n-1}(x)`.
#[inline(always)]
fn chebyshev<const N: usize>(x: f64, n: usize, t: &mut [f64; N]) {
    t[0] = 1.0;
    if n > 1 {
        t[1] = x;
    }
    let x2 = 2.0 * x;
    for i in 2..n {
        t[i] = x2 * t[i - 1] - t[i - 2];
    }
}

/// Cells of the uniform lookup grid that maps a coordinate to its patch without a binary search
/// (whose unpredictable branches cost more than the rest of the lookup).
const LOOKUP: usize = 4096;

/// Breakpoints of one variable with a uniform lookup grid over [0, 1].
#[derive(Debug, Clone)]
struct Axis {
    breaks: Vec<f64>,
    /// `2 / (breaks[i + 1] - breaks[i])`, so the lookup needs no division.
    scale: Vec<f64>,
    /// `first[c]`: the patch containing `c / LOOKUP`.
    first: Vec<u32>,
}

impl Axis {
    fn new(breaks: &[f64]) -> Self {
        let last = breaks.len() - 2;
        let first = (0..LOOKUP)
            .map(|c| {
                let x = c as f64 / LOOKUP as f64;
                (breaks.partition_point(|&v| v <= x).clamp(1, last + 1) - 1) as u32
            })
            .collect();
        let scale = breaks.windows(2).map(|w| 2.0 / (w[1] - w[0])).collect();
        Axis { breaks: breaks.to_vec(), scale, first }
    }

    fn patches(&self) -> usize {
        self.breaks.len() - 1
    }

    /// Patch index and local coordinate in [-1, 1] of `x` in [0, 1].
    #[inline(always)]
    fn locate(&self, x: f64) -> (usize, f64) {
        let c = ((x * LOOKUP as f64) as usize).min(LOOKUP - 1);
        let mut i = self.first[c] as usize;
        let last = self.breaks.len() - 2;
        while i < last && x >= self.breaks[i + 1] {
            i += 1;
        }
        (i, ((x - self.breaks[i]) * self.scale[i] - 1.0).clamp(-1.0, 1.0))
    }
}

impl MomentTable {
    /// Build from the arrays of the coefficient file: breakpoints in r and s (from 0 to 1,
    /// increasing), the degree, and `coeffs` in C order `(patches_r, patches_s, 3, degree+1, degree+1)`.
    pub fn new(r_breaks: &[f64], s_breaks: &[f64], degree: usize, coeffs: &[f64]) -> Result<Self, ClosureError> {
        check_breaks("r_breaks", r_breaks)?;
        check_breaks("s_breaks", s_breaks)?;
        if degree > MAX_DEGREE {
            return Err(ClosureError::Degree(degree));
        }
        let n = degree + 1;
        let patches = (r_breaks.len() - 1) * (s_breaks.len() - 1);
        let expected = patches * 3 * n * n;
        if coeffs.len() != expected {
            return Err(ClosureError::Coeffs { got: coeffs.len(), expected });
        }
        let mut packed = vec![0.0; expected];
        for p in 0..patches {
            for k in 0..3 {
                for i in 0..n {
                    for j in 0..n {
                        packed[p * 3 * n * n + (i * n + j) * 3 + k] = coeffs[p * 3 * n * n + (k * n + i) * n + j];
                    }
                }
            }
        }
        Ok(MomentTable { r_axis: Axis::new(r_breaks), s_axis: Axis::new(s_breaks), n, coeffs: packed })
    }

    /// `Σ_ij c_kij T_i(x) T_j(y)` on the patch starting at `base`, for k = 0, 1, 2.
    #[inline(always)]
    fn patch_sum<const N: usize>(&self, base: usize, x: f64, y: f64) -> [f64; 3] {
        let n = self.n;
        let mut tx = [0.0; N];
        let mut ty = [0.0; N];
        chebyshev(x, n, &mut tx);
        chebyshev(y, n, &mut ty);
        let c = &self.coeffs[base..base + 3 * n * n];
        let mut g = [0.0; 3];
        for i in 0..n {
            let row = &c[i * n * 3..(i + 1) * n * 3];
            let mut acc = [0.0; 3];
            for j in 0..n {
                acc[0] += row[3 * j] * ty[j];
                acc[1] += row[3 * j + 1] * ty[j];
                acc[2] += row[3 * j + 2] * ty[j];
            }
            g[0] += tx[i] * acc[0];
            g[1] += tx[i] * acc[1];
            g[2] += tx[i] * acc[2];
        }
        g
    }

    /// Polynomial degree per variable.
    pub fn degree(&self) -> usize {
        self.n - 1
    }

    /// Eigenframe moments `S_iijj` (symmetric 3x3) for feasible ordered eigenvalues `mu`.
    #[inline]
    pub fn moments(&self, mu: [f64; 3]) -> [[f64; 3]; 3] {
        let [m1, m2, m3] = mu;
        let r = 1.0 - 3.0 * m3;
        let den = m1 + m2 - 2.0 * m3;
        let s = if den > 0.0 { ((m1 - m2) / den).clamp(0.0, 1.0) } else { 0.5 };
        let (ir, x) = self.r_axis.locate(r);
        let (is, y) = self.s_axis.locate(s);
        let base = (ir * self.s_axis.patches() + is) * 3 * self.n * self.n;
        // Small stack buffers for the usual degrees (zeroing 64-entry ones costs more than the sum).
        let g = if self.n <= 16 { self.patch_sum::<16>(base, x, y) } else { self.patch_sum::<{ MAX_DEGREE + 1 }>(base, x, y) };
        let s11 = S_ISO[0] + r * g[0];
        let s12 = S_ISO[1] + r * g[1];
        let s22 = S_ISO[2] + r * g[2];
        let s13 = m1 - s11 - s12;
        let s23 = m2 - s12 - s22;
        let s33 = m3 - s13 - s23;
        [[s11, s12, s13], [s12, s22, s23], [s13, s23, s33]]
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A table whose g vanishes: S_1111 = S_2222 = 1/5, S_1122 = 1/15 everywhere.
    pub(crate) fn flat_table() -> MomentTable {
        MomentTable::new(&[0.0, 0.5, 1.0], &[0.0, 1.0], 2, &[0.0; 2 * 3 * 9]).unwrap()
    }

    #[test]
    fn rows_sum_to_eigenvalues_and_isotropic_value_exact() {
        let t = flat_table();
        let s = t.moments([1.0 / 3.0; 3]);
        assert_eq!(s[0][0], 0.2);
        assert_eq!(s[0][1], 1.0 / 15.0);
        assert!((s[2][2] - 0.2).abs() < 1e-16);
        let mu = [0.6, 0.3, 0.1];
        let s = t.moments(mu);
        for i in 0..3 {
            assert!((s[i].iter().sum::<f64>() - mu[i]).abs() < 1e-16);
        }
    }

    #[test]
    fn chebyshev_patch_reproduces_polynomial() {
        // g_0 = T_1(x) on the single patch r in [0, 1]: x = 2r - 1, so S_1111 = 1/5 + r (2r - 1).
        let mut c = vec![0.0; 3 * 4];
        c[2] = 1.0; // k = 0, i = 1, j = 0
        let t = MomentTable::new(&[0.0, 1.0], &[0.0, 1.0], 1, &c).unwrap();
        let mu = [0.5, 0.3, 0.2];
        let r = 1.0 - 3.0 * 0.2;
        assert!((t.moments(mu)[0][0] - (0.2 + r * (2.0 * r - 1.0))).abs() < 1e-15);
    }

    #[test]
    fn lookup_finds_the_patch_of_every_coordinate() {
        let breaks = [0.0, 0.3, 0.75, 0.9, 0.99, 0.9999, 0.99999, 1.0];
        let axis = Axis::new(&breaks);
        for k in 0..=20000 {
            let x = 1.0 - (k as f64 / 20000.0).powi(4);
            let (i, local) = axis.locate(x);
            assert!(breaks[i] <= x && (x < breaks[i + 1] || i == breaks.len() - 2), "{x} -> {i}");
            assert!((-1.0..=1.0).contains(&local));
        }
    }

    #[test]
    fn high_degree_path_matches_low_degree_path() {
        // The same polynomial g_1 = T_1(y) stored at degree 1 and at degree 20.
        let (lo, hi) = (1usize, 20usize);
        let mut c_lo = vec![0.0; 3 * (lo + 1) * (lo + 1)];
        let mut c_hi = vec![0.0; 3 * (hi + 1) * (hi + 1)];
        c_lo[(lo + 1) * (lo + 1) + 1] = 1.0; // k = 1, i = 0, j = 1
        c_hi[(hi + 1) * (hi + 1) + 1] = 1.0;
        let t_lo = MomentTable::new(&[0.0, 1.0], &[0.0, 1.0], lo, &c_lo).unwrap();
        let t_hi = MomentTable::new(&[0.0, 1.0], &[0.0, 1.0], hi, &c_hi).unwrap();
        let mu = [0.55, 0.3, 0.15];
        assert_eq!(t_lo.moments(mu), t_hi.moments(mu));
    }

    #[test]
    fn bad_coefficient_count_is_rejected() {
        let e = MomentTable::new(&[0.0, 1.0], &[0.0, 1.0], 2, &[0.0; 5]).unwrap_err();
        assert_eq!(e, ClosureError::Coeffs { got: 5, expected: 27 });
    }
}
