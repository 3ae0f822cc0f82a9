//! The Chebyshev series of one patch: the polynomial values, the triangle of terms kept, and
//! the sums of the three fitted moments, per lane or for lanes sharing a patch. Apart from the
//! table's construction and lookup because this is the inner loop, with its own shape types
//! that make the shipped sizes compile-time constants.

use super::{Located, MomentTable, MAX_LANES, PAD};
use crate::simd::{Quad, Real};

/// Chebyshev values `T_0(x) .. T_{n-1}(x)`.
#[inline(always)]
fn chebyshev<T: Real, const N: usize>(x: T, n: usize) -> [T; N] {
    let mut t = [T::splat(0.0); N];
    t[0] = T::splat(1.0);
    if n > 1 {
        t[1] = x;
    }
    let x2 = x * 2.0;
    for i in 2..n {
        t[i] = x2.mul_add(t[i - 1], -t[i - 2]);
    }
    t
}

/// Terms `j` kept in row `i` of the triangle `i + j <= d` of an `n x n` table.
#[inline(always)]
pub(super) const fn row_len(n: usize, d: usize, i: usize) -> usize {
    if i > d {
        0
    } else if d + 1 - i < n {
        d + 1 - i
    } else {
        n
    }
}

/// Terms kept per patch.
pub(super) const fn terms(n: usize, d: usize) -> usize {
    let mut t = 0;
    let mut i = 0;
    while i < n {
        t += row_len(n, d, i);
        i += 1;
    }
    t
}

/// The size of a patch's series: `n` values per variable, the terms `i + j <= d`. A trait so
/// that the shipped sizes are compile-time constants (the loops unroll) and the same code
/// serves any other table at run time.
pub(super) trait Shape: Copy {
    fn n(self) -> usize;
    fn d(self) -> usize;
}

#[derive(Clone, Copy)]
pub(super) struct Fixed<const N: usize, const D: usize>;

impl<const N: usize, const D: usize> Shape for Fixed<N, D> {
    #[inline(always)]
    fn n(self) -> usize {
        N
    }
    #[inline(always)]
    fn d(self) -> usize {
        D
    }
}

#[derive(Clone, Copy)]
pub(super) struct Runtime {
    pub(super) n: usize,
    pub(super) d: usize,
}

impl Shape for Runtime {
    #[inline(always)]
    fn n(self) -> usize {
        self.n
    }
    #[inline(always)]
    fn d(self) -> usize {
        self.d
    }
}

impl MomentTable {
    /// `Σ_{i+j<=D} c_kij T_i(x) T_j(y)` for k = 0, 1, 2 at lane `l` of the Chebyshev values
    /// `tx[i] = T_i(x)`, `ty[j] = T_j(y)` (lanes as stored by [`lanes`]), on the patch whose
    /// terms start at `c`, the three moments of a term in one [`Quad`].
    ///
    /// # Safety
    /// `c` must point at a patch of `PAD * terms(N, D)` values.
    #[inline(always)]
    unsafe fn point_sum<T: Real, S: Shape, const N: usize>(shape: S, c: *const f64, tx: &[T; N], ty: &[T; N], l: usize) -> [f64; 3] {
        type Q<T> = <T as Real>::Quad;
        let (n, d) = (shape.n(), shape.d());
        let mut g = Q::<T>::zero();
        let mut t = 0;
        for i in 0..n {
            let mut acc = Q::<T>::zero();
            for j in 0..row_len(n, d, i) {
                acc = acc.add_mul(unsafe { Q::<T>::load(c.add(PAD * (t + j))) }, ty[j].lane(l));
            }
            g = g.add_mul(acc, tx[i].lane(l));
            t += row_len(n, d, i);
        }
        g.first3()
    }

    /// The same sum for every lane of `T` on one patch they all share (the usual case on a grid,
    /// where neighbouring points have nearby Q), vectorized over the lanes with the coefficients
    /// broadcast. Per lane the operations and their order are those of `point_sum`, so the
    /// result is bitwise equal.
    ///
    /// # Safety
    /// As `point_sum`.
    #[inline(always)]
    unsafe fn shared_sum<T: Real, S: Shape, const N: usize>(shape: S, c: *const f64, tx: &[T; N], ty: &[T; N]) -> [T; 3] {
        let (n, d) = (shape.n(), shape.d());
        let zero = T::splat(0.0);
        let mut g = [zero; 3];
        // One moment at a time: the `ty` vectors, one accumulator and the sum then fit in the
        // registers (all three moments at once spilled, and cost more than the point sums).
        for k in 0..3 {
            let mut t = 0;
            for i in 0..n {
                let mut acc = zero;
                for j in 0..row_len(n, d, i) {
                    acc = T::splat(unsafe { *c.add(PAD * (t + j) + k) }).mul_add(ty[j], acc);
                }
                g[k] = acc.mul_add(tx[i], g[k]);
                t += row_len(n, d, i);
            }
        }
        g
    }

    /// The sums for all lanes of one located vector, each at the patch starting at `bases[l]`;
    /// `N` bounds the degree.
    #[inline(always)]
    pub(super) fn sums<T: Real, S: Shape, const N: usize>(&self, shape: S, at: &Located<T>) -> [T; 3] {
        debug_assert!(shape.n() <= N && PAD * terms(shape.n(), shape.d()) == self.block);
        let bases = &at.bases;
        debug_assert!(bases[..T::LANES].iter().all(|&b| b + self.block <= self.coeffs.len()));
        let tx: [T; N] = chebyshev(at.x, shape.n());
        let ty: [T; N] = chebyshev(at.y, shape.n());
        let c = self.coeffs.as_ptr();
        // SAFETY: every base is `patch * block` for a patch index from `Axis::locate` (below the
        // patch count), and `coeffs` holds `patches * block` values (`MomentTable::new`).
        unsafe {
            if T::LANES > 1 && bases[1..T::LANES].iter().all(|&b| b == bases[0]) {
                Self::shared_sum::<T, S, N>(shape, c.add(bases[0]), &tx, &ty)
            } else {
                let mut g = [[0.0; MAX_LANES]; 3];
                for l in 0..T::LANES {
                    let gl = Self::point_sum::<T, S, N>(shape, c.add(bases[l]), &tx, &ty, l);
                    for k in 0..3 {
                        g[k][l] = gl[k];
                    }
                }
                // SAFETY: `T::LANES <= MAX_LANES` values.
                [T::load(g[0].as_ptr()), T::load(g[1].as_ptr()), T::load(g[2].as_ptr())]
            }
        }
    }
}
