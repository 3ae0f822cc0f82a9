//! The per-point math of the closure: the eigenframe of Q with its eigenvalues projected onto
//! the feasible set, the fitted moments there, the contraction in the eigenframe rotated back,
//! and the single-point entry points built from them. Generic over [`Real`], so the field kernel
//! in the parent module runs the very same operations per lane; apart from that driver so the
//! formulas read on their own.

use super::{BinghamClosure, PAIRS};
use crate::eigen::{sym_eigen, Eigen};
use crate::simd::{array, dot, sym_mul, Real};

/// `Σ_k μ_k v_k v_kᵀ` in the 6-component order.
#[inline(always)]
pub(super) fn reassemble<T: Real>(e: &Eigen<T>) -> [T; 6] {
    array(|c| {
        let (i, j) = PAIRS[c];
        let (m, v) = (&e.values, &e.vectors);
        m[0] * v[0][i] * v[0][j] + m[1] * v[1][i] * v[1][j] + m[2] * v[2][i] * v[2][j]
    })
}

/// Euclidean projection of descending `mu` onto the simplex `{μ ≥ 0, Σμ = 1}` (order kept).
#[inline(always)]
fn project_simplex<T: Real>(mu: [T; 3]) -> [T; 3] {
    const INV: [f64; 3] = [1.0, 0.5, 1.0 / 3.0];
    let zero = T::splat(0.0);
    let mut cum = zero;
    let mut theta = zero;
    for j in 0..3 {
        cum = cum + mu[j];
        let t = (cum - 1.0) * INV[j];
        theta = T::select((mu[j] - t).gt(zero), t, theta);
    }
    mu.map(|m| (m - theta).max(zero))
}

impl BinghamClosure {
    /// Eigen-decomposition, projected eigenvalues and where the projection was needed.
    #[inline(always)]
    fn frame<T: Real>(&self, q: &[T; 6]) -> (Eigen<T>, T::Mask) {
        let mut e = sym_eigen(q);
        let bad = self.project(&mut e);
        (e, bad)
    }

    /// Project the eigenvalues of `e` onto the feasible set; where they were infeasible beyond
    /// the tolerance.
    #[inline(always)]
    pub(super) fn project<T: Real>(&self, e: &mut Eigen<T>) -> T::Mask {
        let v = e.values;
        // Written so that a non-finite Q also counts (its result is non-finite).
        let tol = T::splat(self.tolerance);
        let feasible = T::and(v[2].ge(-tol), (v[0] + v[1] + v[2] - 1.0).abs().le(tol));
        e.values = project_simplex(v);
        T::not(feasible)
    }

    /// `S_B(Q):A` for one point (Q, A and the result in the 6-component order); also whether Q
    /// was infeasible beyond the tolerance.
    pub fn contract_point(&self, q: &[f64; 6], a: &[f64; 6]) -> ([f64; 6], bool) {
        let (e, bad, s) = self.point_frame(q);
        (contract_frame(&e, &s, a), bad)
    }

    /// Eigenframe, infeasible flag and moments of one point: the part with fused multiply-adds,
    /// run as FMA instructions where the processor has them (elsewhere `f64::mul_add` is a
    /// correctly rounded library call, so the bits are the same, only slower).
    fn point_frame(&self, q: &[f64; 6]) -> (Eigen, bool, [[f64; 3]; 3]) {
        #[inline(always)]
        fn generic(c: &BinghamClosure, q: &[f64; 6]) -> (Eigen, bool, [[f64; 3]; 3]) {
            let (e, bad) = c.frame(q);
            let s = c.table.moments(e.values);
            (e, bad, s)
        }
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "fma")]
            fn fma(c: &BinghamClosure, q: &[f64; 6]) -> (Eigen, bool, [[f64; 3]; 3]) {
                generic(c, q)
            }
            if std::arch::is_x86_feature_detected!("fma") {
                // SAFETY: the processor has FMA.
                return unsafe { fma(self, q) };
            }
        }
        generic(self, q)
    }

    /// The full fourth moment `S_ijkl` (81 values, C order) for one point, and the infeasible flag.
    pub fn fourth_moment_point(&self, q: &[f64; 6]) -> ([f64; 81], bool) {
        let (e, bad, s) = self.point_frame(q);
        let mut out = [0.0; 81];
        // S_ijkl = (S : E_kl)_ij with E_kl the symmetric unit tensor of the pair (k, l).
        for (c, &(k, l)) in PAIRS.iter().enumerate() {
            let mut a = [0.0; 6];
            a[c] = if k == l { 1.0 } else { 0.5 };
            let b = contract_frame(&e, &s, &a);
            for (d, &(i, j)) in PAIRS.iter().enumerate() {
                for (ii, jj) in [(i, j), (j, i)] {
                    out[((ii * 3 + jj) * 3 + k) * 3 + l] = b[d];
                    out[((ii * 3 + jj) * 3 + l) * 3 + k] = b[d];
                }
            }
        }
        (out, bad)
    }
}

/// Contract in the eigenframe of `e` with moments `s` and rotate back.
#[inline(always)]
pub(super) fn contract_frame<T: Real>(e: &Eigen<T>, s: &[[T; 3]; 3], a: &[T; 6]) -> [T; 6] {
    let v = &e.vectors;
    // A' = Rᵀ A R, with R's columns the eigenvectors: A'_kl = v_k · A v_l.
    let av = [sym_mul(a, v[0]), sym_mul(a, v[1]), sym_mul(a, v[2])];
    let a00 = dot(v[0], av[0]);
    let a11 = dot(v[1], av[1]);
    let a22 = dot(v[2], av[2]);
    let a01 = dot(v[0], av[1]);
    let a02 = dot(v[0], av[2]);
    let a12 = dot(v[1], av[2]);
    let b00 = s[0][0] * a00 + s[0][1] * a11 + s[0][2] * a22;
    let b11 = s[1][0] * a00 + s[1][1] * a11 + s[1][2] * a22;
    let b22 = s[2][0] * a00 + s[2][1] * a11 + s[2][2] * a22;
    let b01 = s[0][1] * 2.0 * a01;
    let b02 = s[0][2] * 2.0 * a02;
    let b12 = s[1][2] * 2.0 * a12;
    // B = R B' Rᵀ: first C = B' Rᵀ (row k of C is Σ_l B'_kl v_l), then B_ij = Σ_k v_k[i] C_kj.
    #[inline(always)]
    fn row<T: Real>(d: T, x: T, y: T, vx: [T; 3], vy: [T; 3], vd: [T; 3]) -> [T; 3] {
        [d * vd[0] + x * vx[0] + y * vy[0], d * vd[1] + x * vx[1] + y * vy[1], d * vd[2] + x * vx[2] + y * vy[2]]
    }
    let c0 = row(b00, b01, b02, v[1], v[2], v[0]);
    let c1 = row(b11, b01, b12, v[0], v[2], v[1]);
    let c2 = row(b22, b02, b12, v[0], v[1], v[2]);
    array(|c| {
        let (i, j) = PAIRS[c];
        v[0][i] * c0[j] + v[1][i] * c1[j] + v[2][i] * c2[j]
    })
}
