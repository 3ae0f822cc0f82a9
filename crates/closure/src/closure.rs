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
//!
//! Here: the closure type and its field kernel (chunks in parallel, the vector type chosen at
//! run time, the staged blocks); the per-point math (eigenframe, projection, contraction) is in
//! [`point`], the unit tests in `closure/tests.rs`.

use crate::eigen::{sym_eigen_block, Eigen};
use crate::error::ClosureError;
use crate::layout::{check_lengths, check_tensors, gather_checked, load, scatter, store, Fields};
use crate::simd::{array, Real};
use crate::table::MomentTable;
use rayon::prelude::*;

mod point;
#[cfg(test)]
mod tests;

use point::{contract_frame, reassemble};

/// Points per parallel task (fixed, so results do not depend on the thread count).
const CHUNK: usize = 2048;
/// Vectors per block of the staged kernel: enough for the processor to overlap the stages'
/// dependency chains, few enough that the block's intermediates stay in L1.
const BLOCK: usize = 8;
/// The six components of a symmetric tensor field, in the grid's storage order.
pub(crate) const PAIRS: [(usize, usize); 6] = activefiber_grid::SYM_COMPONENTS;
thread_local! {
    /// Each thread's structure-of-arrays copy of one chunk of full tensors (Q, A and the result,
    /// `6 CHUNK` values each; 295 KB, within a core's L2), allocated on its first call.
    static SCRATCH: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
}
/// Stand-in for the lanes past the end of a field: the isotropic state (feasible).
const FILL_Q: [f64; 6] = [1.0 / 3.0, 0.0, 0.0, 1.0 / 3.0, 0.0, 1.0 / 3.0];

/// The Bingham closure from a fitted moment table.
#[derive(Debug, Clone)]
pub struct BinghamClosure {
    table: MomentTable,
    tolerance: f64,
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
        Ok(self.run(Fields { q: q.as_ptr() as *mut f64, a: a.as_ptr(), out: out.as_mut_ptr(), m: q.len() / 6, k, write_back: false }))
    }

    /// As [`BinghamClosure::contract_many`], and every infeasible Q is replaced in `q` by its
    /// projection (same eigenvectors, eigenvalues projected onto the simplex), so the state the
    /// time step carries is the one the closure was evaluated on: the trace identity
    /// `tr(S_B(Q):A) = Q:A` then holds exactly and `tr Q = 1` does not drift. One pass.
    pub fn contract_projecting(&self, q: &mut [f64], a: &[f64], out: &mut [f64]) -> Result<usize, ClosureError> {
        let k = check_lengths(q, a, out)?;
        Ok(self.run(Fields { q: q.as_mut_ptr(), a: a.as_ptr(), out: out.as_mut_ptr(), m: q.len() / 6, k, write_back: true }))
    }

    /// `out = S_B(Q):A` on `m` full symmetric tensors as users hold them: `q`, `a` and `out`
    /// are `(m, 3, 3)` in C order (9 values per point). `q` and `a` must be finite and
    /// symmetric (checked, naming the first offending point); `out` is written in full.
    /// Same kernel and bits as [`BinghamClosure::contract`], run on a structure-of-arrays copy
    /// of each chunk.
    pub fn contract_tensors(&self, q: &[f64], a: &[f64], out: &mut [f64]) -> Result<usize, ClosureError> {
        let m = q.len() / 9;
        for (name, len) in [("Q", q.len()), ("A", a.len()), ("out", out.len())] {
            if len != 9 * m {
                return Err(ClosureError::Length { name, got: len, expected: 9 * m, points: m });
            }
        }
        // Each task copies its points' upper triangles into a structure-of-arrays scratch of its
        // thread (checking them on the way, while they are in cache), runs the field kernel on it
        // and writes both triangles back: the kernel then loads and stores whole vectors, as in
        // the time step, and the first offending point of the whole call is reported, the same
        // error for any thread count.
        let counts: Vec<Result<usize, ClosureError>> = out
            .par_chunks_mut(9 * CHUNK)
            .enumerate()
            .map(|(chunk, out)| {
                let (start, len) = (chunk * CHUNK, out.len() / 9);
                let points = 9 * start..9 * (start + len);
                SCRATCH.with(|cell| {
                    let mut scratch = cell.borrow_mut();
                    if scratch.len() < 18 * CHUNK {
                        scratch.resize(18 * CHUNK, 0.0);
                    }
                    let (qs, rest) = scratch.split_at_mut(6 * len);
                    let (as_, rest) = rest.split_at_mut(6 * len);
                    let os = &mut rest[..6 * len];
                    gather_checked("Q", &q[points.clone()], qs, start)?;
                    gather_checked("A", &a[points], as_, start)?;
                    let f = Fields { q: qs.as_mut_ptr(), a: as_.as_ptr(), out: os.as_mut_ptr(), m: len, k: 1, write_back: false };
                    // SAFETY: the scratch holds the chunk's `len` points in each of its three fields.
                    let count = unsafe { self.chunk_dispatch(&f, 0, len) };
                    scatter(os, out);
                    Ok(count)
                })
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
                    q[v][c] = unsafe { load(f.q, m, c, p0 + v * T::LANES, len(v), FILL_Q[c]) };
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
                        let a_base = f.a.add(6 * m * field);
                        let a: [T; 6] = array(|c| load(a_base, m, c, p, len, 0.0));
                        let b = contract_frame(&e[v], &s[v], &a);
                        for (c, &bc) in b.iter().enumerate() {
                            store(f.out.add(6 * m * field), m, c, p, len, bc);
                        }
                    }
                    if f.write_back && bad_bits != 0 {
                        let fixed = reassemble(&e[v]);
                        for c in 0..6 {
                            store(f.q, m, c, p, len, T::select(bad[v], fixed[c], q[v][c]));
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
