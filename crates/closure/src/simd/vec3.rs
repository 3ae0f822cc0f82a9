//! 3-vector helpers over any [`Real`] type (products, scaling, per-lane selects, and `Q v` for
//! a symmetric Q in the 6-component order): small arithmetic shared by the eigen-decomposition
//! and the contraction, apart from the number types themselves.

use super::Real;

/// A 3-vector.
pub type Vec3<T> = [T; 3];

#[inline(always)]
pub fn dot<T: Real>(a: Vec3<T>, b: Vec3<T>) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
pub fn cross<T: Real>(a: Vec3<T>, b: Vec3<T>) -> Vec3<T> {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[inline(always)]
pub fn scale<T: Real>(a: Vec3<T>, s: T) -> Vec3<T> {
    [a[0] * s, a[1] * s, a[2] * s]
}

#[inline(always)]
pub fn select3<T: Real>(m: T::Mask, yes: Vec3<T>, no: Vec3<T>) -> Vec3<T> {
    [T::select(m, yes[0], no[0]), T::select(m, yes[1], no[1]), T::select(m, yes[2], no[2])]
}

/// `Q v` for Q in the 6-component order xx, xy, xz, yy, yz, zz.
#[inline(always)]
pub fn sym_mul<T: Real>(q: &[T; 6], v: Vec3<T>) -> Vec3<T> {
    [
        q[0] * v[0] + q[1] * v[1] + q[2] * v[2],
        q[1] * v[0] + q[3] * v[1] + q[4] * v[2],
        q[2] * v[0] + q[4] * v[1] + q[5] * v[2],
    ]
}
