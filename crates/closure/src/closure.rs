//! `S_B(Q):A` per point: eigenframe, feasibility projection, fitted moments, contraction.
//!
//! In the eigenframe of Q the Bingham fourth moment has only the components `S_iijj` (and their
//! index permutations), so for symmetric A with `A' = Rᵀ A R`:
//! `(S:A')_ii = Σ_k S_iikk A'_kk` and `(S:A')_ij = 2 S_iijj A'_ij` for `i ≠ j`; the result is
//! rotated back with `R (S:A') Rᵀ`. No 81-component tensor is formed.
//!
//! The field kernel is written once over [`Real`] and runs on consecutive points a vector at a
//! time: four with AVX2 and FMA, one otherwise, chosen at run time. It works on blocks of
//! [`BLOCK`] vectors, one stage (eigen-decomposition, projection, moments, contraction) over the
//! whole block before the next, because each stage is a long chain of dependent operations that
//! the processor only overlaps across independent points. The single-point functions are the
//! same code on `f64`, so every path agrees bitwise.

use crate::eigen::{sym_eigen, sym_eigen_block, Eigen};
use crate::error::ClosureError;
use crate::layout::{check_lengths, check_tensors, load, store, Fields, Layout};
use crate::simd::{array, dot, sym_mul, Real};
use crate::table::MomentTable;
use rayon::prelude::*;

/// Points per parallel task (fixed, so results do not depend on the thread count).
const CHUNK: usize = 2048;
/// Vectors per block of the staged kernel: enough for the processor to overlap the stages'
/// dependency chains, few enough that the block's intermediates stay in L1.
const BLOCK: usize = 8;
/// The six components of a symmetric tensor field, in the grid's storage order.
pub(crate) const PAIRS: [(usize, usize); 6] = activefiber_grid::SYM_COMPONENTS;
/// Stand-in for the lanes past the end of a field: the isotropic state (feasible).
const FILL_Q: [f64; 6] = [1.0 / 3.0, 0.0, 0.0, 1.0 / 3.0, 0.0, 1.0 / 3.0];

/// The Bingham closure from a fitted moment table.
#[derive(Debug, Clone)]
pub struct BinghamClosure {
    table: MomentTable,
    tolerance: f64,
}

/// `Σ_k μ_k v_k v_kᵀ` in the 6-component order.
#[inline(always)]
fn reassemble<T: Real>(e: &Eigen<T>) -> [T; 6] {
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
    fn project<T: Real>(&self, e: &mut Eigen<T>) -> T::Mask {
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
        let k = check_lengths(q, a, out)?;
        // The kernel never writes `q` without `write_back`.
        Ok(self.run(Fields { q: q.as_ptr() as *mut f64, a: a.as_ptr(), out: out.as_mut_ptr(), m: q.len() / 6, k, write_back: false, layout: Layout::Components }))
    }

    /// As [`BinghamClosure::contract_many`], and every infeasible Q is replaced in `q` by its
    /// projection (same eigenvectors, eigenvalues projected onto the simplex), so the state the
    /// time step carries is the one the closure was evaluated on: the trace identity
    /// `tr(S_B(Q):A) = Q:A` then holds exactly and `tr Q = 1` does not drift. One pass.
    pub fn contract_projecting(&self, q: &mut [f64], a: &[f64], out: &mut [f64]) -> Result<usize, ClosureError> {
        let k = check_lengths(q, a, out)?;
        Ok(self.run(Fields { q: q.as_mut_ptr(), a: a.as_ptr(), out: out.as_mut_ptr(), m: q.len() / 6, k, write_back: true, layout: Layout::Components }))
    }

    /// `out = S_B(Q):A` on `m` full symmetric tensors as users hold them: `q`, `a` and `out`
    /// are `(m, 3, 3)` in C order (9 values per point). `q` and `a` must be finite and
    /// symmetric (checked, naming the first offending point); `out` is written in full.
    /// Same kernel and bits as [`BinghamClosure::contract`], without repacking.
    pub fn contract_tensors(&self, q: &[f64], a: &[f64], out: &mut [f64]) -> Result<usize, ClosureError> {
        let m = q.len() / 9;
        for (name, len) in [("Q", q.len()), ("A", a.len()), ("out", out.len())] {
            if len != 9 * m {
                return Err(ClosureError::Length { name, got: len, expected: 9 * m, points: m });
            }
        }
        let f = Fields { q: q.as_ptr() as *mut f64, a: a.as_ptr(), out: out.as_mut_ptr(), m, k: 1, write_back: false, layout: Layout::Tensors };
        // Each task checks its points just before the kernel reads them (still in cache), and the
        // first offending point of the whole call is reported: the same error for any thread count.
        let counts: Vec<Result<usize, ClosureError>> = (0..m.div_ceil(CHUNK))
            .into_par_iter()
            .map(|chunk| {
                let (start, end) = (chunk * CHUNK, ((chunk + 1) * CHUNK).min(m));
                check_tensors("Q", &q[9 * start..9 * end], start)?;
                check_tensors("A", &a[9 * start..9 * end], start)?;
                // SAFETY: chunks are disjoint ranges of points, within the checked lengths.
                Ok(unsafe { self.chunk_dispatch(&f, start, end) })
            })
            .collect();
        counts.into_iter().sum()
    }

    /// Run the kernel over all points in fixed chunks, in parallel; the projection count.
    fn run(&self, f: Fields) -> usize {
        (0..f.m.div_ceil(CHUNK))
            .into_par_iter()
            .map(|chunk| {
                let (start, end) = (chunk * CHUNK, ((chunk + 1) * CHUNK).min(f.m));
                // SAFETY: chunks are disjoint ranges of points, within the checked lengths.
                unsafe { self.chunk_dispatch(&f, start, end) }
            })
            .sum()
    }

    /// The kernel on the vectors this processor has: four lanes with AVX2 and FMA, else one. (AVX-512,
    /// eight lanes or two vectors of them in flight, measured 10-30% slower on the machines we
    /// run on, see `docs/closure.md`.)
    ///
    /// # Safety
    /// `start..end` must be points of `f`, touched by no other task.
    unsafe fn chunk_dispatch(&self, f: &Fields, start: usize, end: usize) -> usize {
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx2,fma")]
            unsafe fn avx2(c: &BinghamClosure, f: &Fields, start: usize, end: usize) -> usize {
                unsafe { c.chunk::<crate::simd::F64x4>(f, start, end) }
            }
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                return unsafe { avx2(self, f, start, end) };
            }
        }
        unsafe { self.chunk::<f64>(f, start, end) }
    }

    /// Points `start..end` a block of [`BLOCK`] vectors at a time, each stage over the whole
    /// block (see [`sym_eigen_block`]); the last vector is padded with isotropic Q (whose lanes
    /// are neither stored nor counted).
    ///
    /// # Safety
    /// As [`BinghamClosure::chunk_dispatch`].
    #[inline(always)]
    unsafe fn chunk<T: Real>(&self, f: &Fields, start: usize, end: usize) -> usize {
        let m = f.m;
        let zero = T::splat(0.0);
        let mut q = [[zero; 6]; BLOCK];
        let mut e = [Eigen { values: [zero; 3], vectors: [[zero; 3]; 3] }; BLOCK];
        let mut s = [[[zero; 3]; 3]; BLOCK];
        let mut projected = 0;
        let mut p0 = start;
        while p0 < end {
            let count = (end - p0).min(BLOCK * T::LANES);
            let nv = count.div_ceil(T::LANES);
            let len = |v: usize| T::LANES.min(count - v * T::LANES);
            for v in 0..nv {
                // SAFETY: the points p0 + v * LANES .. + len(v) are in `start..end`.
                for c in 0..6 {
                    q[v][c] = unsafe { load(f.q, f.layout, m, c, p0 + v * T::LANES, len(v), FILL_Q[c]) };
                }
            }
            sym_eigen_block(&q, nv, &mut e);
            let mut bad = [T::lt(zero, zero); BLOCK];
            let mut mu = [[zero; 3]; BLOCK];
            for v in 0..nv {
                bad[v] = self.project(&mut e[v]);
                mu[v] = e[v].values;
            }
            self.table.moments_block(&mu, nv, &mut s);
            for v in 0..nv {
                let (p, len) = (p0 + v * T::LANES, len(v));
                let bad_bits = T::bits(bad[v]) & ((1u32 << len) - 1);
                projected += bad_bits.count_ones() as usize;
                // SAFETY: as above, and `out` holds `k` fields like `a`.
                unsafe {
                    for field in 0..f.k {
                        let a_base = f.a.add(f.layout.field_len(m) * field);
                        let a: [T; 6] = array(|c| load(a_base, f.layout, m, c, p, len, 0.0));
                        let b = contract_frame(&e[v], &s[v], &a);
                        for (c, &bc) in b.iter().enumerate() {
                            store(f.out.add(f.layout.field_len(m) * field), f.layout, m, c, p, len, bc);
                        }
                    }
                    if f.write_back && bad_bits != 0 {
                        let fixed = reassemble(&e[v]);
                        for c in 0..6 {
                            store(f.q, f.layout, m, c, p, len, T::select(bad[v], fixed[c], q[v][c]));
                        }
                    }
                }
            }
            p0 += count;
        }
        projected
    }

    /// Full fourth moments of `m` full tensors `q` (`(m, 3, 3)`, finite and symmetric,
    /// checked), `out` `(m, 81)`. Returns the number of projected Q.
    pub fn fourth_moment_tensors(&self, q: &[f64], out: &mut [f64]) -> Result<usize, ClosureError> {
        let m = q.len() / 9;
        if q.len() != 9 * m {
            return Err(ClosureError::Length { name: "Q", got: q.len(), expected: 9 * m, points: m });
        }
        check_tensors("Q", q, 0)?;
        if out.len() != 81 * m {
            return Err(ClosureError::Length { name: "out", got: out.len(), expected: 81 * m, points: m });
        }
        Ok(out
            .par_chunks_mut(81)
            .zip(q.par_chunks(9))
            .map(|(o, t)| {
                let (s, bad) = self.fourth_moment_point(&PAIRS.map(|(i, j)| t[3 * i + j]));
                o.copy_from_slice(&s);
                bad as usize
            })
            .sum())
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

/// Contract in the eigenframe of `e` with moments `s` and rotate back.
#[inline(always)]
fn contract_frame<T: Real>(e: &Eigen<T>, s: &[[T; 3]; 3], a: &[T; 6]) -> [T; 6] {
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

    /// A table with random coefficients on the triangle i + j <= 5 (degree 4 per variable plus a
    /// zero square corner), on uneven patches, so lanes land in different patches.
    fn random_table() -> MomentTable {
        let n = 6;
        let (rb, sb) = ([0.0, 0.3, 0.7, 0.95, 1.0], [0.0, 0.45, 0.8, 1.0]);
        let mut seed = 7u64;
        let coeffs: Vec<f64> = (0..4 * 3 * 3 * n * n)
            .map(|t| {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let (i, j) = ((t / n) % n, t % n);
                if i + j <= 5 { 1e-2 * ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) } else { 0.0 }
            })
            .collect();
        MomentTable::new(&rb, &sb, n - 1, &coeffs).unwrap()
    }

    #[test]
    fn field_kernel_equals_point_kernel_bitwise() {
        // Runs of nearby Q (lanes sharing a patch) and scattered Q (lanes in different patches),
        // a length that leaves a partial last vector, and infeasible points.
        let c = BinghamClosure::new(random_table(), 1e-12).unwrap();
        let m = 4099;
        let mut q = vec![0.0; 6 * m];
        let mut a = vec![0.0; 12 * m];
        for p in 0..m {
            let t = p as f64;
            let (l1, l2) = if p % 64 < 32 { (0.5 + 1e-4 * (t * 0.01).sin(), 0.3) } else { (0.34 + 0.6 * ((t * 0.77).sin() * 0.5 + 0.5), 0.1 + 0.1 * (t * 1.3).cos()) };
            let l3 = if p % 97 == 5 { -0.05 } else { 1.0 - l1 - l2 };
            let qp = rotated([l1, l2.min(l1), l3], t * 0.37);
            for k in 0..6 {
                q[k * m + p] = qp[k];
                a[k * m + p] = (t * 0.1 + k as f64).sin();
                a[6 * m + k * m + p] = (t * 0.2 - k as f64).cos();
            }
        }
        let mut out = vec![0.0; 12 * m];
        let mut projected_q = q.clone();
        let count = c.contract_projecting(&mut projected_q, &a, &mut out).unwrap();
        let mut expect_count = 0;
        for p in 0..m {
            let qp: [f64; 6] = std::array::from_fn(|k| q[k * m + p]);
            for f in 0..2 {
                let ap: [f64; 6] = std::array::from_fn(|k| a[6 * m * f + k * m + p]);
                let (b, bad) = c.contract_point(&qp, &ap);
                for k in 0..6 {
                    assert_eq!(out[6 * m * f + k * m + p].to_bits(), b[k].to_bits(), "point {p}, field {f}, component {k}");
                }
                expect_count += (bad && f == 0) as usize;
            }
        }
        assert_eq!(count, expect_count);
        assert!(count > 30);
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
