//! Dense symmetric positive definite factorizations (faer's Cholesky) with an optional Tikhonov
//! shift and a 1-norm condition estimate (Hager–Higham, as LAPACK's `dpocon`).

use crate::SphereError;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
use faer::linalg::triangular_solve::{solve_lower_triangular_in_place, solve_upper_triangular_in_place};
use faer::{Mat, MatMut, Par};

/// `A = L Lᵀ` of a symmetrized, optionally shifted matrix.
pub struct SpdFactor {
    l: Mat<f64>,
    /// The shift added to the diagonal, `tikhonov × mean(diag A)`.
    pub shift: f64,
    /// Estimate of the 1-norm condition number of the (shifted) matrix.
    pub condition: f64,
}

impl SpdFactor {
    /// Factor `a` in place: symmetrize `(A + Aᵀ)/2`, add `tikhonov × mean(diag)` to the diagonal.
    pub fn new(a: Mat<f64>, tikhonov: f64) -> Result<Self, SphereError> {
        check_tikhonov(tikhonov)?;
        let n = a.nrows();
        let mean_diag = (0..n).map(|i| a[(i, i)]).sum::<f64>() / n as f64;
        Self::with_shift(a, tikhonov * mean_diag)
    }

    /// Factor `a` in place: symmetrize `(A + Aᵀ)/2`, add the absolute `shift` to the diagonal
    /// (the blocks of one matrix share the shift of the whole).
    pub(crate) fn with_shift(mut a: Mat<f64>, shift: f64) -> Result<Self, SphereError> {
        let n = a.nrows();
        assert_eq!(n, a.ncols(), "mobility matrix must be square");
        for j in 0..n {
            for i in j + 1..n {
                let s = 0.5 * (a[(i, j)] + a[(j, i)]);
                a[(i, j)] = s;
                a[(j, i)] = s;
            }
        }
        for i in 0..n {
            a[(i, i)] += shift;
        }
        let norm1 = (0..n).map(|j| a.col(j).iter().map(|v| v.abs()).sum::<f64>()).fold(0.0, f64::max);
        let par = Par::rayon(0);
        let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(n, par, Default::default()));
        cholesky_in_place(a.as_mut(), Default::default(), par, MemStack::new(&mut mem), Default::default())
            .map_err(|_| SphereError::NotPositiveDefinite { pivot: first_bad_pivot(&a) })?;
        for j in 1..n {
            for i in 0..j {
                a[(i, j)] = 0.0;
            }
        }
        let mut f = SpdFactor { l: a, shift, condition: f64::NAN };
        f.condition = norm1 * inverse_norm1_estimate(n, |x| f.solve_in_place(x));
        Ok(f)
    }

    /// Rebuild from a stored lower factor (from the cache).
    pub fn from_lower(l: Mat<f64>, shift: f64, condition: f64) -> Self {
        SpdFactor { l, shift, condition }
    }

    pub fn dim(&self) -> usize {
        self.l.nrows()
    }

    /// The lower Cholesky factor.
    pub fn lower(&self) -> faer::MatRef<'_, f64> {
        self.l.as_ref()
    }

    /// Overwrite the columns of `rhs` with `A⁻¹ rhs`.
    pub fn solve_in_place(&self, rhs: MatMut<'_, f64>) {
        self.solve_in_place_with(rhs, Par::rayon(0));
    }

    /// As [`SpdFactor::solve_in_place`] with the given parallelism (the blocks of a
    /// [`crate::BlockFactor`] are solved one per thread, each sequentially).
    pub(crate) fn solve_in_place_with(&self, mut rhs: MatMut<'_, f64>, par: Par) {
        solve_lower_triangular_in_place(self.l.as_ref(), rhs.as_mut(), par);
        solve_upper_triangular_in_place(self.l.transpose(), rhs, par);
    }

    /// Bytes of the stored factor (a full `dim × dim` matrix).
    pub fn bytes(&self) -> u64 {
        8 * (self.dim() as u64).pow(2)
    }
}

/// Refuse a Tikhonov shift that is negative or not finite.
pub(crate) fn check_tikhonov(tikhonov: f64) -> Result<(), SphereError> {
    if !(tikhonov.is_finite() && tikhonov >= 0.0) {
        return Err(SphereError::Invalid { name: "tikhonov", value: tikhonov.to_string(), allowed: "a finite number >= 0".into() });
    }
    Ok(())
}

/// Hager's estimate of `‖A⁻¹‖₁` of a symmetric `n × n` matrix (so `A⁻ᵀ = A⁻¹`) from a few
/// applications of `solve` (which overwrites an `n × 1` column with `A⁻¹` of it).
pub(crate) fn inverse_norm1_estimate(n: usize, mut solve: impl FnMut(MatMut<'_, f64>)) -> f64 {
    let mut x = Mat::<f64>::from_fn(n, 1, |_, _| 1.0 / n as f64);
    let mut est = 0.0;
    for iter in 0..5 {
        let mut y = x.clone();
        solve(y.as_mut());
        let y_norm: f64 = y.col(0).iter().map(|v| v.abs()).sum();
        if iter > 0 && y_norm <= est {
            break;
        }
        est = y_norm;
        let mut z = Mat::<f64>::from_fn(n, 1, |i, _| if y[(i, 0)] >= 0.0 { 1.0 } else { -1.0 });
        solve(z.as_mut());
        let (jmax, zmax) = (0..n).map(|i| (i, z[(i, 0)].abs())).fold((0, -1.0), |a, b| if b.1 > a.1 { b } else { a });
        let ztx: f64 = (0..n).map(|i| z[(i, 0)] * x[(i, 0)]).sum();
        if iter > 0 && zmax <= ztx {
            break;
        }
        x = Mat::<f64>::from_fn(n, 1, |i, _| if i == jmax { 1.0 } else { 0.0 });
    }
    est
}

/// Index of the first non-positive diagonal a failed factorization left behind (diagnostic).
fn first_bad_pivot(a: &Mat<f64>) -> usize {
    (0..a.nrows()).find(|&i| !(a[(i, i)] > 0.0)).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd(n: usize, cond: f64) -> Mat<f64> {
        // Q diag(λ) Qᵀ with a Householder Q and λ from 1 to cond
        let v: Vec<f64> = (0..n).map(|i| ((i * 37 % 11) as f64 - 5.0) / 7.0).collect();
        let vv: f64 = v.iter().map(|x| x * x).sum();
        let q = Mat::<f64>::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 } - 2.0 * v[i] * v[j] / vv);
        let lam: Vec<f64> = (0..n).map(|i| cond.powf(i as f64 / (n - 1) as f64)).collect();
        Mat::<f64>::from_fn(n, n, |i, j| (0..n).map(|k| q[(i, k)] * lam[k] * q[(j, k)]).sum())
    }

    #[test]
    fn solves_and_estimates_the_condition_number() {
        let n = 40;
        let a = spd(n, 1e4);
        let f = SpdFactor::new(a.clone(), 0.0).unwrap();
        let x_true = Mat::<f64>::from_fn(n, 2, |i, j| (i + 3 * j) as f64 * 0.1 - 1.0);
        let mut b = &a * &x_true;
        f.solve_in_place(b.as_mut());
        let err = (0..n).flat_map(|i| (0..2).map(move |j| (i, j))).map(|(i, j)| (b[(i, j)] - x_true[(i, j)]).abs()).fold(0.0, f64::max);
        assert!(err < 1e-10, "solve error {err}");
        // the 2-norm condition is 1e4; the 1-norm one is within a factor n of it
        assert!(f.condition > 1e4 / 2.0 && f.condition < 1e4 * n as f64, "condition {}", f.condition);
    }

    #[test]
    fn indefinite_matrix_is_refused_and_a_shift_cures_a_singular_one() {
        let n = 5;
        let mut a = Mat::<f64>::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 });
        a[(2, 2)] = -1.0;
        assert!(matches!(SpdFactor::new(a, 0.0), Err(SphereError::NotPositiveDefinite { .. })));
        let ones = Mat::<f64>::from_fn(n, n, |_, _| 1.0); // rank one, singular
        let f = SpdFactor::new(ones, 1e-6).unwrap();
        assert!((f.shift - 1e-6).abs() < 1e-18);
        assert!(f.condition > 1e5);
    }
}
