//! How the kernel reads and writes its fields, structure-of-arrays components `(6, m)`
//! (component-major: `c * m + p`), and the full `(m, 3, 3)` tensors users hold: their checks and
//! their copies to and from a task's structure-of-arrays scratch.

use crate::closure::PAIRS;
use crate::error::ClosureError;
use crate::simd::Real;

/// Raw views of the fields of one call, shared by its tasks.
#[derive(Clone, Copy)]
pub(crate) struct Fields {
    /// Q; written only when `write_back` (then it came from a `&mut`).
    pub q: *mut f64,
    /// `k` stacked fields, and `out` alike.
    pub a: *const f64,
    pub out: *mut f64,
    pub m: usize,
    pub k: usize,
    pub write_back: bool,
}
// SAFETY: the tasks of one call touch disjoint points (see `BinghamClosure::run`), and the call
// outlives them.
unsafe impl Send for Fields {}
unsafe impl Sync for Fields {}

/// Component `c` of the `len <= LANES` points from `p` of the `(6, m)` field at `base`, padded
/// with `fill`.
///
/// # Safety
/// Those points must be in the field.
#[inline(always)]
pub(crate) unsafe fn load<T: Real>(base: *const f64, m: usize, c: usize, p: usize, len: usize, fill: f64) -> T {
    unsafe {
        let src = base.add(c * m + p);
        if len == T::LANES { T::load(src) } else { T::from_lanes(|l| if l < len { *src.add(l) } else { fill }) }
    }
}

/// # Safety
/// As [`load`], for writing.
#[inline(always)]
pub(crate) unsafe fn store<T: Real>(base: *mut f64, m: usize, c: usize, p: usize, len: usize, v: T) {
    unsafe {
        let dst = base.add(c * m + p);
        if len == T::LANES {
            v.store(dst);
        } else {
            for l in 0..len {
                *dst.add(l) = v.lane(l);
            }
        }
    }
}

/// The number `K` of stacked A fields, after checking that `q` is `(6, m)` and `a`, `out` are
/// `(K, 6, m)`.
pub(crate) fn check_lengths(q: &[f64], a: &[f64], out: &[f64]) -> Result<usize, ClosureError> {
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
    Ok(k)
}

/// Relative asymmetry `|x_ij - x_ji|` allowed, per point, against `max(1, max |x|)`.
pub const SYMMETRY_TOLERANCE: f64 = 1e-12;

/// Check that every value of the `(3, 3)` tensors `x` is finite and every tensor symmetric to
/// [`SYMMETRY_TOLERANCE`]; `first` is the index of the first tensor, for the error.
pub(crate) fn check_tensors(name: &'static str, x: &[f64], first: usize) -> Result<(), ClosureError> {
    let asymmetry = |t: &[f64]| (t[1] - t[3]).abs().max((t[2] - t[6]).abs()).max((t[5] - t[7]).abs());
    for (i, t) in x.chunks_exact(9).enumerate() {
        let finite = t.iter().all(|v| v.is_finite());
        let scale = t.iter().fold(1.0f64, |s, v| s.max(v.abs()));
        if !(finite && asymmetry(t) <= SYMMETRY_TOLERANCE * scale) {
            let index = first + i;
            return Err(if finite { ClosureError::NotSymmetric { name, index, asymmetry: asymmetry(t) } } else { ClosureError::NonFinite { name, index } });
        }
    }
    Ok(())
}

/// Copy the upper triangles of the `(3, 3)` tensors `x` into the `(6, m)` structure of arrays
/// `soa`, checking them as [`check_tensors`] does (`first`: the index of the first tensor, for
/// the error). The check is branch-free per tensor; only a failing chunk is scanned again to
/// name its first offending tensor.
pub(crate) fn gather_checked(name: &'static str, x: &[f64], soa: &mut [f64], first: usize) -> Result<(), ClosureError> {
    let m = x.len() / 9;
    let mut ok = true;
    for (p, t) in x.chunks_exact(9).enumerate() {
        for (c, &(i, j)) in PAIRS.iter().enumerate() {
            soa[c * m + p] = t[3 * i + j];
        }
        // `v * 0` is 0 for every finite v and NaN otherwise
        let finite = t.iter().fold(0.0, |s, v| s + v * 0.0) == 0.0;
        let scale = t.iter().fold(1.0f64, |s, v| s.max(v.abs()));
        let asymmetry = (t[1] - t[3]).abs().max((t[2] - t[6]).abs()).max((t[5] - t[7]).abs());
        ok &= finite & (asymmetry <= SYMMETRY_TOLERANCE * scale);
    }
    if ok { Ok(()) } else { check_tensors(name, x, first) }
}

/// Write the `(6, m)` structure of arrays `soa` into the `(m, 3, 3)` tensors `x`, both triangles.
pub(crate) fn scatter(soa: &[f64], x: &mut [f64]) {
    let m = x.len() / 9;
    for (p, t) in x.chunks_exact_mut(9).enumerate() {
        for (c, &(i, j)) in PAIRS.iter().enumerate() {
            let v = soa[c * m + p];
            (t[3 * i + j], t[3 * j + i]) = (v, v);
        }
    }
}
