//! How the kernel reads and writes its fields: the engine's structure-of-arrays components or
//! the full `(m, 3, 3)` tensors users hold, with the checks each layout needs.

use crate::closure::PAIRS;
use crate::error::ClosureError;
use crate::simd::Real;

/// Where component `c` of point `p` lives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Layout {
    /// `(6, m)`, component-major: `c * m + p` (grid fields, the time step).
    Components,
    /// `(m, 3, 3)` C order: `9 p + 3 i + j` for the pair `(i, j)` of `c` (both triangles on
    /// writing).
    Tensors,
}

impl Layout {
    /// Values of one field of `m` points (the stride between stacked fields).
    pub(crate) fn field_len(self, m: usize) -> usize {
        match self {
            Layout::Components => 6 * m,
            Layout::Tensors => 9 * m,
        }
    }
}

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
    pub layout: Layout,
}
// SAFETY: the tasks of one call touch disjoint points (see `BinghamClosure::run`), and the call
// outlives them.
unsafe impl Send for Fields {}
unsafe impl Sync for Fields {}

/// Component `c` of the `len <= LANES` points from `p` of the field at `base`, padded with `fill`.
///
/// # Safety
/// Those points must be in the field.
#[inline(always)]
pub(crate) unsafe fn load<T: Real>(base: *const f64, layout: Layout, m: usize, c: usize, p: usize, len: usize, fill: f64) -> T {
    unsafe {
        match layout {
            Layout::Components => {
                let src = base.add(c * m + p);
                if len == T::LANES { T::load(src) } else { T::from_lanes(|l| if l < len { *src.add(l) } else { fill }) }
            }
            Layout::Tensors => {
                let (i, j) = PAIRS[c];
                let src = base.add(9 * p + 3 * i + j);
                T::from_lanes(|l| if l < len { *src.add(9 * l) } else { fill })
            }
        }
    }
}

/// # Safety
/// As [`load`], for writing.
#[inline(always)]
pub(crate) unsafe fn store<T: Real>(base: *mut f64, layout: Layout, m: usize, c: usize, p: usize, len: usize, v: T) {
    unsafe {
        match layout {
            Layout::Components => {
                let dst = base.add(c * m + p);
                if len == T::LANES {
                    v.store(dst);
                } else {
                    for l in 0..len {
                        *dst.add(l) = v.lane(l);
                    }
                }
            }
            Layout::Tensors => {
                let (i, j) = PAIRS[c];
                let dst = base.add(9 * p);
                for l in 0..len {
                    *dst.add(9 * l + 3 * i + j) = v.lane(l);
                    *dst.add(9 * l + 3 * j + i) = v.lane(l);
                }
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
