//! Evaluator of the fitted eigenframe moments: piecewise tensor Chebyshev on the mapped square.
//!
//! The ordered eigenvalues `μ1 ≥ μ2 ≥ μ3` (sum 1) map to `r = 1 - 3μ3`,
//! `s = (μ1 - μ2)/(μ1 + μ2 - 2μ3)` in `[0, 1]²`; the table holds, per patch of a tensor mesh, the
//! Chebyshev coefficients of `g_k = (S_k - S_k^iso)/r` for `S_k = S_1111, S_1122, S_2222` (see
//! `python/activefiber/closure/table.py`, which writes them). The remaining `S_iijj` follow from
//! `Σ_j S_iijj = μ_i`, so the trace identities hold to round-off and `Q = I/3` gives the isotropic
//! tensor exactly.
//!
//! Here: the table, its construction and the per-point steps (locate, assemble); the patch
//! lookup along one variable is in [`axis`], the Chebyshev sums on a patch in [`series`].

use crate::error::ClosureError;
use crate::simd::Real;

mod axis;
mod series;

use axis::Axis;
use series::{row_len, terms, Fixed, Runtime};

/// Largest supported polynomial degree per variable.
pub const MAX_DEGREE: usize = 63;
const S_ISO: [f64; 3] = [1.0 / 5.0, 1.0 / 15.0, 1.0 / 5.0];
/// Stored coefficients per `(i, j)`: the three moments and a zero.
const PAD: usize = 4;
/// The widest [`Real`] type's lane count this module is ready for.
const MAX_LANES: usize = 4;

/// Piecewise Chebyshev table of the three fitted eigenframe moments.
#[derive(Debug, Clone)]
pub struct MomentTable {
    r_axis: Axis,
    s_axis: Axis,
    n: usize,
    /// Largest `i + j` of a nonzero coefficient: the terms kept form the triangle `i + j <= d`
    /// (the file zeroes the terms whose sum is below its accuracy; see `closure/fit.py`).
    total_degree: usize,
    /// Values stored per patch, `PAD * terms(n, total_degree)`.
    block: usize,
    /// Per patch `(ir, is)`: the rows `i` of the triangle one after the other, each `[j][k]` with
    /// k = 0, 1, 2 and a zero pad, so the three moments of one term are one 4-wide operation.
    coeffs: Aligned,
}

/// Values on 64-byte boundaries: each term's four values are then one aligned 32-byte load that
/// never straddles a cache line (a plain `Vec<f64>` of this size is 16 bytes off).
#[derive(Debug, Clone)]
struct Aligned {
    lines: Vec<Line>,
    len: usize,
}

#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Line([f64; 8]);

impl Aligned {
    fn new(values: &[f64]) -> Self {
        let mut lines = vec![Line([0.0; 8]); values.len().div_ceil(8)];
        for (i, &v) in values.iter().enumerate() {
            lines[i / 8].0[i % 8] = v;
        }
        Aligned { lines, len: values.len() }
    }

    fn len(&self) -> usize {
        self.len
    }

    fn as_ptr(&self) -> *const f64 {
        self.lines.as_ptr() as *const f64
    }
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
        let source = |p: usize, k: usize, i: usize, j: usize| coeffs[p * 3 * n * n + (k * n + i) * n + j];
        let mut total_degree = 0;
        for p in 0..patches {
            for k in 0..3 {
                for i in 0..n {
                    for j in 0..n {
                        if source(p, k, i, j) != 0.0 {
                            total_degree = total_degree.max(i + j);
                        }
                    }
                }
            }
        }
        let block = PAD * terms(n, total_degree);
        let mut packed = vec![0.0; patches * block];
        for p in 0..patches {
            let mut t = p * block;
            for i in 0..n {
                for j in 0..row_len(n, total_degree, i) {
                    for k in 0..3 {
                        packed[t + k] = source(p, k, i, j);
                    }
                    t += PAD;
                }
            }
        }
        Ok(MomentTable { r_axis: Axis::new(r_breaks), s_axis: Axis::new(s_breaks), n, total_degree, block, coeffs: Aligned::new(&packed) })
    }

    /// The patch and local coordinates of every lane of `mu` (feasible, ordered eigenvalues).
    #[inline(always)]
    fn locate<T: Real>(&self, mu: &[T; 3]) -> Located<T> {
        let [m1, m2, m3] = *mu;
        let r = T::splat(1.0) - m3 * 3.0;
        let den = m1 + m2 - m3 * 2.0;
        let spread = den.gt(T::splat(0.0));
        let s = T::select(spread, ((m1 - m2) / T::select(spread, den, T::splat(1.0))).clamp(0.0, 1.0), T::splat(0.5));
        assert!(T::LANES <= MAX_LANES);
        let (ir, x) = self.r_axis.locate(r);
        let (is, y) = self.s_axis.locate(s);
        let mut bases = [0usize; MAX_LANES];
        for l in 0..T::LANES {
            bases[l] = (ir[l] * self.s_axis.patches() + is[l]) * self.block;
        }
        Located { r, x, y, bases }
    }

    /// The moments from the fitted `g` (the trace identities close the rest).
    #[inline(always)]
    fn assemble<T: Real>(mu: &[T; 3], r: T, g: [T; 3]) -> [[T; 3]; 3] {
        let [m1, m2, m3] = *mu;
        let s11 = r * g[0] + S_ISO[0];
        let s12 = r * g[1] + S_ISO[1];
        let s22 = r * g[2] + S_ISO[2];
        let s13 = m1 - s11 - s12;
        let s23 = m2 - s12 - s22;
        let s33 = m3 - s13 - s23;
        [[s11, s12, s13], [s12, s22, s23], [s13, s23, s33]]
    }

    /// `moments` of the first `n` vectors of a block, stage by stage over the block (locate,
    /// then the sums, then the assembly), so that the processor overlaps the dependency chains of
    /// consecutive points. Same operations per lane as [`MomentTable::moments`], same bits.
    #[inline(always)]
    pub fn moments_block<T: Real, const B: usize>(&self, mu: &[[T; 3]; B], n: usize, out: &mut [[[T; 3]; 3]; B]) {
        let mut at = [Located::placeholder(); B];
        for v in 0..n {
            at[v] = self.locate(&mu[v]);
        }
        let (nd, d) = (self.n, self.total_degree);
        let mut g = [[T::splat(0.0); 3]; B];
        macro_rules! run {
            ($shape:expr, $n:expr) => {
                for v in 0..n {
                    g[v] = self.sums::<T, _, { $n }>($shape, &at[v]);
                }
            };
        }
        match (nd, d) {
            (10, 8) => run!(Fixed::<10, 8>, 10),
            (10, 7) => run!(Fixed::<10, 7>, 10),
            (10, 18) => run!(Fixed::<10, 18>, 10),
            _ if nd <= 16 => run!(Runtime { n: nd, d }, 16),
            _ => run!(Runtime { n: nd, d }, MAX_DEGREE + 1),
        }
        for v in 0..n {
            out[v] = Self::assemble(&mu[v], at[v].r, g[v]);
        }
    }

    /// Polynomial degree per variable.
    pub fn degree(&self) -> usize {
        self.n - 1
    }

    /// Largest `i + j` of the terms evaluated.
    pub fn total_degree(&self) -> usize {
        self.total_degree
    }

    /// Eigenframe moments `S_iijj` (symmetric 3x3) for feasible ordered eigenvalues `mu`, for
    /// one point (`T = f64`) or one per lane. The patch sums run lane by lane (each point has its
    /// own patch), vectorized over the three moments; the rest over the lanes.
    #[inline(always)]
    pub fn moments<T: Real>(&self, mu: [T; 3]) -> [[T; 3]; 3] {
        let mut out = [[[T::splat(0.0); 3]; 3]; 1];
        self.moments_block(&[mu], 1, &mut out);
        out[0]
    }
}

/// Where the lanes of one vector fall in the table.
#[derive(Clone, Copy)]
struct Located<T> {
    r: T,
    /// Local coordinates in [-1, 1] on the patch.
    x: T,
    y: T,
    /// Per lane, the index of the patch's first coefficient.
    bases: [usize; MAX_LANES],
}

impl<T: Real> Located<T> {
    fn placeholder() -> Self {
        let z = T::splat(0.0);
        Located { r: z, x: z, y: z, bases: [0; MAX_LANES] }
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
    fn zero_terms_beyond_the_triangle_are_skipped_exactly() {
        // The same series stored dense (degree 3, all 16 terms) and with a zeroed corner: the
        // evaluator keeps the triangle i + j <= 3 and gives the same moments.
        let n = 4;
        let dense: Vec<f64> = (0..3 * n * n).map(|t| 0.01 * (t as f64).sin()).collect();
        let tri: Vec<f64> = dense.iter().enumerate().map(|(t, &v)| if (t / n) % n + t % n <= 3 { v } else { 0.0 }).collect();
        let full = MomentTable::new(&[0.0, 1.0], &[0.0, 1.0], n - 1, &dense).unwrap();
        let cut = MomentTable::new(&[0.0, 1.0], &[0.0, 1.0], n - 1, &tri).unwrap();
        assert_eq!((full.total_degree(), cut.total_degree()), (6, 3));
        let mu = [0.5, 0.3, 0.2];
        let (r, s) = (1.0 - 3.0 * 0.2, 0.2 / 0.4);
        let (x, y) = (2.0 * r - 1.0, 2.0 * s - 1.0);
        let t = |k: usize, v: f64| (k as f64 * v.acos()).cos();
        let g: f64 = (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).filter(|&(i, j)| i + j <= 3).map(|(i, j)| tri[i * n + j] * t(i, x) * t(j, y)).sum();
        assert!((cut.moments(mu)[0][0] - (0.2 + r * g)).abs() < 1e-15);
        let g_full: f64 = (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).map(|(i, j)| dense[i * n + j] * t(i, x) * t(j, y)).sum();
        assert!((full.moments(mu)[0][0] - (0.2 + r * g_full)).abs() < 1e-15);
    }

    #[test]
    fn bad_coefficient_count_is_rejected() {
        let e = MomentTable::new(&[0.0, 1.0], &[0.0, 1.0], 2, &[0.0; 5]).unwrap_err();
        assert_eq!(e, ClosureError::Coeffs { got: 5, expected: 27 });
    }
}
