//! `S_B(Q):A` per point: eigenframe, feasibility projection, fitted moments, contraction.
//!
//! In the eigenframe of Q the Bingham fourth moment has only the components `S_iijj` (and their
//! index permutations), so for symmetric A with `A' = Rᵀ A R`:
//! `(S:A')_ii = Σ_k S_iikk A'_kk` and `(S:A')_ij = 2 S_iijj A'_ij` for `i ≠ j`; the result is
//! rotated back with `R (S:A') Rᵀ`. No 81-component tensor is formed.

use crate::eigen::{sym_eigen, Eigen};
use crate::error::ClosureError;
use crate::table::MomentTable;
use rayon::prelude::*;

/// Points per parallel task (fixed, so results do not depend on the thread count).
const CHUNK: usize = 2048;
/// Index pairs of the 6-component symmetric order xx, xy, xz, yy, yz, zz.
const PAIRS: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];

/// The Bingham closure from a fitted moment table.
#[derive(Debug, Clone)]
pub struct BinghamClosure {
    table: MomentTable,
    tolerance: f64,
}

#[derive(Clone, Copy)]
struct QPtr(*mut f64);
unsafe impl Send for QPtr {}
unsafe impl Sync for QPtr {}

/// `Σ_k μ_k v_k v_kᵀ` in the 6-component order.
#[inline]
fn reassemble(e: &Eigen) -> [f64; 6] {
    const PAIRS: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];
    std::array::from_fn(|c| {
        let (i, j) = PAIRS[c];
        (0..3).map(|k| e.values[k] * e.vectors[k][i] * e.vectors[k][j]).sum()
    })
}

/// Euclidean projection of descending `mu` onto the simplex `{μ ≥ 0, Σμ = 1}` (order kept).
#[inline]
fn project_simplex(mu: [f64; 3]) -> [f64; 3] {
    const INV: [f64; 3] = [1.0, 0.5, 1.0 / 3.0];
    let mut cum = 0.0;
    let mut theta = 0.0;
    for j in 0..3 {
        cum += mu[j];
        let t = (cum - 1.0) * INV[j];
        if mu[j] - t > 0.0 {
            theta = t;
        }
    }
    [(mu[0] - theta).max(0.0), (mu[1] - theta).max(0.0), (mu[2] - theta).max(0.0)]
}

impl BinghamClosure {
    /// `tolerance`: eigenvalues below `-tolerance` or a trace further than `tolerance` from 1 count
    /// as infeasible (every Q is projected before evaluation; only those are counted).
    pub fn new(table: MomentTable, tolerance: f64) -> Result<Self, ClosureError> {
        if !(tolerance.is_finite() && tolerance >= 0.0) {
            return Err(ClosureError::Tolerance(tolerance));
        }
        Ok(BinghamClosure { table, tolerance })
    }

    pub fn table(&self) -> &MomentTable {
        &self.table
    }

    /// Eigen-decomposition, projected eigenvalues and whether the projection was needed.
    #[inline]
    fn frame(&self, q: &[f64; 6]) -> (Eigen, bool) {
        let mut e = sym_eigen(q);
        let v = e.values;
        // Written so that a non-finite Q also counts (its result is non-finite).
        let feasible = v[2] >= -self.tolerance && (v[0] + v[1] + v[2] - 1.0).abs() <= self.tolerance;
        let infeasible = !feasible;
        e.values = project_simplex(v);
        (e, infeasible)
    }

    /// `S_B(Q):A` for one point (Q, A and the result in the 6-component order); also whether Q
    /// was infeasible beyond the tolerance.
    #[inline]
    pub fn contract_point(&self, q: &[f64; 6], a: &[f64; 6]) -> ([f64; 6], bool) {
        let (e, infeasible) = self.frame(q);
        let s = self.table.moments(e.values);
        (contract_frame(&e, &s, a), infeasible)
    }

    /// The full fourth moment `S_ijkl` (81 values, C order) for one point, and the infeasible flag.
    pub fn fourth_moment_point(&self, q: &[f64; 6]) -> ([f64; 81], bool) {
        let (e, infeasible) = self.frame(q);
        let s = self.table.moments(e.values);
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
        (out, infeasible)
    }

    /// `out = S_B(Q):A` on structure-of-arrays fields of `m` points: `q`, `a` and `out` hold 6
    /// components of `m` values each (component-major). Parallel over points; returns the
    /// number of infeasible Q that were projected.
    pub fn contract(&self, q: &[f64], a: &[f64], out: &mut [f64]) -> Result<usize, ClosureError> {
        self.contract_many(q, a, out)
    }

    /// `out_k = S_B(Q):A_k` for `K >= 1` tensor fields sharing one Q field (the time step needs
    /// two): `a` and `out` hold `K` stacked `(6, m)` fields, so the eigen-decomposition and the
    /// table are evaluated once per point for all of them. Returns the number of projected Q.
    pub fn contract_many(&self, q: &[f64], a: &[f64], out: &mut [f64]) -> Result<usize, ClosureError> {
        let m = q.len() / 6;
        if q.len() != 6 * m {
            return Err(ClosureError::Length { name: "q", got: q.len(), expected: 6 * m, points: m });
        }
        if m == 0 && a.is_empty() && out.is_empty() {
            return Ok(0);
        }
        let k = a.len() / (6 * m.max(1));
        if a.len() != 6 * m * k || k == 0 {
            return Err(ClosureError::Length { name: "a", got: a.len(), expected: 6 * m * k.max(1), points: m });
        }
        if out.len() != a.len() {
            return Err(ClosureError::Length { name: "out", got: out.len(), expected: a.len(), points: m });
        }
        let dst = SharedOut(out.as_mut_ptr());
        let chunks = m.div_ceil(CHUNK);
        let count = (0..chunks)
            .into_par_iter()
            .map(|chunk| {
                let dst = &dst;
                let mut projected = 0usize;
                for p in chunk * CHUNK..((chunk + 1) * CHUNK).min(m) {
                    let qp = [q[p], q[m + p], q[2 * m + p], q[3 * m + p], q[4 * m + p], q[5 * m + p]];
                    let (e, bad) = self.frame(&qp);
                    let s = self.table.moments(e.values);
                    projected += bad as usize;
                    for f in 0..k {
                        let base = 6 * m * f + p;
                        let ap = [a[base], a[base + m], a[base + 2 * m], a[base + 3 * m], a[base + 4 * m], a[base + 5 * m]];
                        let b = contract_frame(&e, &s, &ap);
                        for (c, &bc) in b.iter().enumerate() {
                            // SAFETY: index < out.len() (checked above); every chunk writes only
                            // the points of its own range, so the writes of tasks are disjoint.
                            unsafe { *dst.0.add(base + c * m) = bc };
                        }
                    }
                }
                projected
            })
            .sum();
        Ok(count)
    }

    /// As [`BinghamClosure::contract`], and every infeasible Q is replaced in `q` by its
    /// projection (same eigenvectors, eigenvalues projected onto the simplex), so the state the
    /// time step carries is the one the closure was evaluated on: the trace identity
    /// `tr(S_B(Q):A) = Q:A` then holds exactly and `tr Q = 1` does not drift.
    pub fn contract_projecting(&self, q: &mut [f64], a: &[f64], out: &mut [f64]) -> Result<usize, ClosureError> {
        let count = self.contract(q, a, out)?;
        if count == 0 {
            return Ok(0);
        }
        let m = q.len() / 6;
        let qp = QPtr(q.as_mut_ptr());
        (0..m.div_ceil(CHUNK)).into_par_iter().for_each(|chunk| {
            let ptr = qp;
            for p in chunk * CHUNK..((chunk + 1) * CHUNK).min(m) {
                // SAFETY: each chunk reads and writes only its own points `p` of the six
                // component arrays of length m; chunks are disjoint.
                unsafe {
                    let point: [f64; 6] = std::array::from_fn(|c| *ptr.0.add(c * m + p));
                    let (e, infeasible) = self.frame(&point);
                    if infeasible {
                        let projected = reassemble(&e);
                        for (c, v) in projected.iter().enumerate() {
                            *ptr.0.add(c * m + p) = *v;
                        }
                    }
                }
            }
        });
        Ok(count)
    }

    /// Full fourth moments of `m` points: `q` structure-of-arrays `(6, m)`, `out` `(m, 81)`
    /// (C order `S_ijkl` per point). Returns the number of projected Q.
    pub fn fourth_moment(&self, q: &[f64], out: &mut [f64]) -> Result<usize, ClosureError> {
        let m = q.len() / 6;
        if q.len() != 6 * m {
            return Err(ClosureError::Length { name: "q", got: q.len(), expected: 6 * m, points: m });
        }
        if out.len() != 81 * m {
            return Err(ClosureError::Length { name: "out", got: out.len(), expected: 81 * m, points: m });
        }
        let count = out
            .par_chunks_mut(81)
            .enumerate()
            .map(|(p, o)| {
                let qp = [q[p], q[m + p], q[2 * m + p], q[3 * m + p], q[4 * m + p], q[5 * m + p]];
                let (s, bad) = self.fourth_moment_point(&qp);
                o.copy_from_slice(&s);
                bad as usize
            })
            .sum();
        Ok(count)
    }
}

/// The output pointer shared by the tasks of one call, which write disjoint points.
struct SharedOut(*mut f64);
// SAFETY: the tasks write disjoint indices (see `contract_many`) and the call outlives them.
unsafe impl Sync for SharedOut {}

/// Contract in the eigenframe of `e` with moments `s` and rotate back.
#[inline(always)]
fn contract_frame(e: &Eigen, s: &[[f64; 3]; 3], a: &[f64; 6]) -> [f64; 6] {
    let v = &e.vectors;
    // A' = Rᵀ A R, with R's columns the eigenvectors: A'_kl = v_k · A v_l.
    let av = [
        crate::eigen::sym_mul(a, v[0]),
        crate::eigen::sym_mul(a, v[1]),
        crate::eigen::sym_mul(a, v[2]),
    ];
    let d = |x: [f64; 3], y: [f64; 3]| x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
    let a00 = d(v[0], av[0]);
    let a11 = d(v[1], av[1]);
    let a22 = d(v[2], av[2]);
    let a01 = d(v[0], av[1]);
    let a02 = d(v[0], av[2]);
    let a12 = d(v[1], av[2]);
    let b00 = s[0][0] * a00 + s[0][1] * a11 + s[0][2] * a22;
    let b11 = s[1][0] * a00 + s[1][1] * a11 + s[1][2] * a22;
    let b22 = s[2][0] * a00 + s[2][1] * a11 + s[2][2] * a22;
    let b01 = 2.0 * s[0][1] * a01;
    let b02 = 2.0 * s[0][2] * a02;
    let b12 = 2.0 * s[1][2] * a12;
    // B = R B' Rᵀ: first C = B' Rᵀ (row k of C is Σ_l B'_kl v_l), then B_ij = Σ_k v_k[i] C_kj.
    let row = |d: f64, x: f64, y: f64, vx: [f64; 3], vy: [f64; 3], vd: [f64; 3]| {
        [d * vd[0] + x * vx[0] + y * vy[0], d * vd[1] + x * vx[1] + y * vy[1], d * vd[2] + x * vx[2] + y * vy[2]]
    };
    let c0 = row(b00, b01, b02, v[1], v[2], v[0]);
    let c1 = row(b11, b01, b12, v[0], v[2], v[1]);
    let c2 = row(b22, b02, b12, v[0], v[1], v[2]);
    let mut out = [0.0; 6];
    for (c, &(i, j)) in PAIRS.iter().enumerate() {
        out[c] = v[0][i] * c0[j] + v[1][i] * c1[j] + v[2][i] * c2[j];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eigen::tests::rotated;
    use crate::table::tests::flat_table;

    fn closure() -> BinghamClosure {
        BinghamClosure::new(flat_table(), 1e-12).unwrap()
    }

    #[test]
    fn isotropic_q_gives_isotropic_contraction() {
        // S_iso:A = (2A + tr(A) I)/15 for symmetric A.
        let c = closure();
        let q = [1.0 / 3.0, 0.0, 0.0, 1.0 / 3.0, 0.0, 1.0 / 3.0];
        let a = [1.0, 0.2, -0.3, 2.0, 0.5, -1.0];
        let (b, bad) = c.contract_point(&q, &a);
        let tr = a[0] + a[3] + a[5];
        for (k, &(i, j)) in PAIRS.iter().enumerate() {
            let expect = (2.0 * a[k] + if i == j { tr } else { 0.0 }) / 15.0;
            assert!((b[k] - expect).abs() < 1e-16, "{k}: {} vs {expect}", b[k]);
        }
        assert!(!bad);
    }

    #[test]
    fn contraction_with_identity_gives_q() {
        // S_ijkk = Q_ij for any feasible Q, whatever the table (rows sum to μ).
        let c = closure();
        let q = rotated([0.7, 0.2, 0.1], 0.8);
        let (b, _) = c.contract_point(&q, &[1.0, 0.0, 0.0, 1.0, 0.0, 1.0]);
        for k in 0..6 {
            assert!((b[k] - q[k]).abs() < 1e-15);
        }
    }

    #[test]
    fn fourth_moment_matches_contraction() {
        let c = closure();
        let q = rotated([0.5, 0.3, 0.2], 0.4);
        let a = [0.3, -0.1, 0.7, 1.1, 0.2, -0.4];
        let (s, _) = c.fourth_moment_point(&q);
        let (b, _) = c.contract_point(&q, &a);
        let full = |k: usize, l: usize| {
            let idx = PAIRS.iter().position(|&p| p == (k.min(l), k.max(l))).unwrap();
            a[idx]
        };
        for (d, &(i, j)) in PAIRS.iter().enumerate() {
            let sum: f64 = (0..9).map(|kl| s[(i * 3 + j) * 9 + kl] * full(kl / 3, kl % 3)).sum();
            assert!((sum - b[d]).abs() < 1e-15);
        }
    }

    #[test]
    fn contract_projecting_replaces_only_infeasible_q_by_its_projection() {
        let c = closure();
        let m = 2;
        let good = rotated([0.5, 0.3, 0.2], 0.3);
        let bad = rotated([0.6, 0.45, -0.05], 0.7);
        let mut q = vec![0.0; 6 * m];
        for k in 0..6 {
            q[k * m] = good[k];
            q[k * m + 1] = bad[k];
        }
        let a = vec![0.1; 6 * m];
        let mut out = vec![0.0; 6 * m];
        assert_eq!(c.contract_projecting(&mut q, &a, &mut out).unwrap(), 1);
        let expect = rotated([0.575, 0.425, 0.0], 0.7);
        for k in 0..6 {
            assert_eq!(q[k * m], good[k]);
            assert!((q[k * m + 1] - expect[k]).abs() < 1e-14, "{k}: {} vs {}", q[k * m + 1], expect[k]);
        }
        // the projected state is feasible: a second call projects nothing
        assert_eq!(c.contract_projecting(&mut q, &a, &mut out).unwrap(), 0);
    }

    #[test]
    fn infeasible_points_are_projected_and_counted() {
        let c = closure();
        let m = 5;
        let pts = [
            rotated([0.5, 0.3, 0.2], 0.3),
            rotated([0.7, 0.4, -0.1], 0.3),   // negative eigenvalue
            rotated([0.5, 0.3, 0.3], 1.0),    // trace 1.1
            rotated([0.6, 0.4, -1e-14], 0.2), // within tolerance
            rotated([0.6, 0.4, -1e-14], 0.2),
        ];
        let mut q = vec![0.0; 6 * m];
        for (p, qp) in pts.iter().enumerate() {
            for k in 0..6 {
                q[k * m + p] = qp[k];
            }
        }
        let a = vec![1.0; 6 * m];
        let mut out = vec![0.0; 6 * m];
        assert_eq!(c.contract(&q, &a, &mut out).unwrap(), 2);
        // Projection of (0.7, 0.4, -0.1): θ = 0.05 -> (0.65, 0.35, 0), trace 1.
        let (b, bad) = c.contract_point(&pts[1], &[1.0, 0.0, 0.0, 1.0, 0.0, 1.0]);
        assert!(bad);
        let p = rotated([0.65, 0.35, 0.0], 0.3);
        for k in 0..6 {
            assert!((b[k] - p[k]).abs() < 1e-15);
        }
    }

    #[test]
    fn contract_many_equals_separate_contractions() {
        let c = closure();
        let m = 3000; // more than one chunk
        let mut q = vec![0.0; 6 * m];
        let mut a = vec![0.0; 12 * m];
        for p in 0..m {
            let qp = rotated([0.5, 0.3, 0.2], p as f64 * 1e-3);
            for k in 0..6 {
                q[k * m + p] = qp[k];
                a[k * m + p] = (p + k) as f64 * 1e-3;
                a[6 * m + k * m + p] = ((p * k) % 7) as f64;
            }
        }
        let mut both = vec![0.0; 12 * m];
        c.contract_many(&q, &a, &mut both).unwrap();
        let mut one = vec![0.0; 6 * m];
        for f in 0..2 {
            c.contract(&q, &a[6 * m * f..6 * m * (f + 1)], &mut one).unwrap();
            assert_eq!(&both[6 * m * f..6 * m * (f + 1)], &one[..]);
        }
    }

    #[test]
    fn non_finite_q_is_counted() {
        let c = closure();
        let mut q = rotated([0.5, 0.3, 0.2], 0.1);
        q[1] = f64::NAN;
        let (b, bad) = c.contract_point(&q, &[1.0; 6]);
        assert!(bad && b.iter().all(|x| x.is_nan()));
    }

    #[test]
    fn wrong_lengths_are_rejected() {
        let c = closure();
        let mut out = vec![0.0; 12];
        let err = c.contract(&[0.0; 12], &[0.0; 6], &mut out).unwrap_err();
        assert!(matches!(err, ClosureError::Length { name: "a", .. }));
    }
}
