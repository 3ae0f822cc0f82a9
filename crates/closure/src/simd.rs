//! `Real`: the number type the closure kernel is written over: `f64` itself, or four f64
//! values in one AVX register (`F64x4`).
//!
//! The kernel (eigen-decomposition, simplex projection, moments, contraction) is written once,
//! generic over `Real`, with branches as per-lane selects; [`crate::closure`] picks the vector
//! type when the processor has AVX2 and FMA, at run time. Only correctly rounded operations are
//! used (`+ - * /`, `sqrt`, fused multiply-add, comparisons, and `max`/`min`/selects defined
//! identically for every type), so every type gives bitwise the same result as the scalar path.
//!
//! The vector types are crate-private and built only inside functions compiled with their
//! instruction set (`#[target_feature]`) after run-time detection: that is what makes the
//! intrinsics in their methods sound.
//!
//! Here: the trait, the scalar type and the small helpers the kernel uses on every type; the
//! interleaved pair of any type ([`pair`]), the x86 AVX2 type ([`x86`]) and the 3-vector
//! helpers ([`vec3`]) are in their own files.

use std::ops::{Add, Div, Mul, Neg, Sub};

mod pair;
mod vec3;
#[cfg(target_arch = "x86_64")]
mod x86;

pub use pair::Pair;
pub use vec3::{cross, dot, scale, select3, sym_mul, Vec3};
#[cfg(target_arch = "x86_64")]
pub(crate) use x86::F64x4;

/// A number, or a vector of numbers operated on lane by lane.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    /// Per-lane truth values.
    type Mask: Copy;
    /// The four-value type of the per-point table sums under this type's instruction set.
    type Quad: Quad;
    const LANES: usize;
    fn splat(x: f64) -> Self;
    fn sqrt(self) -> Self;
    /// `self * a + b` with one rounding (fused multiply-add). Correctly rounded on every type,
    /// so the types still agree bitwise; the vector kernels are compiled with FMA.
    fn mul_add(self, a: Self, b: Self) -> Self;
    fn abs(self) -> Self;
    /// `if self > o { self } else { o }` per lane (NaN in either gives `o`).
    fn max(self, o: Self) -> Self;
    /// `if self < o { self } else { o }` per lane.
    fn min(self, o: Self) -> Self;
    fn ge(self, o: Self) -> Self::Mask;
    fn gt(self, o: Self) -> Self::Mask;
    fn le(self, o: Self) -> Self::Mask;
    fn lt(self, o: Self) -> Self::Mask;
    fn eq(self, o: Self) -> Self::Mask;
    /// `yes` where `m` holds, `no` elsewhere.
    fn select(m: Self::Mask, yes: Self, no: Self) -> Self;
    fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    fn not(m: Self::Mask) -> Self::Mask;
    /// Bit `l` set where lane `l` of `m` holds.
    fn bits(m: Self::Mask) -> u32;
    /// Lane `l`.
    fn lane(self, l: usize) -> f64;
    fn from_lanes(f: impl FnMut(usize) -> f64) -> Self;
    /// `LANES` values from `p`.
    ///
    /// # Safety
    /// `p..p + LANES` must be readable.
    unsafe fn load(p: *const f64) -> Self;
    /// # Safety
    /// `p..p + LANES` must be writable.
    unsafe fn store(self, p: *mut f64);

    /// Clamp into `[lo, hi]`; a NaN stays NaN (as `f64::clamp`).
    #[inline(always)]
    fn clamp(self, lo: f64, hi: f64) -> Self {
        Self::splat(hi).min(Self::splat(lo).max(self))
    }
}

/// Four values accumulated together: the three moments of one table term and a zero pad.
pub trait Quad: Copy {
    fn zero() -> Self;
    /// # Safety
    /// `p..p + 4` must be readable.
    unsafe fn load(p: *const f64) -> Self;
    /// `c * t + self`, per value, fused (one rounding).
    fn add_mul(self, c: Self, t: f64) -> Self;
    fn first3(self) -> [f64; 3];
}

impl Quad for [f64; 4] {
    #[inline(always)]
    fn zero() -> Self {
        [0.0; 4]
    }
    #[inline(always)]
    unsafe fn load(p: *const f64) -> Self {
        unsafe { std::ptr::read_unaligned(p as *const [f64; 4]) }
    }
    #[inline(always)]
    fn add_mul(self, c: Self, t: f64) -> Self {
        array(|k| c[k].mul_add(t, self[k]))
    }
    #[inline(always)]
    fn first3(self) -> [f64; 3] {
        [self[0], self[1], self[2]]
    }
}

/// `[f(0), .., f(N - 1)]`, always inlined: `std::array::from_fn` calls its closure through a
/// function that is not, which inside the `#[target_feature]` kernels leaves every vector
/// intrinsic in the closure an out-of-line call.
#[inline(always)]
pub fn array<T: Copy, const N: usize>(mut f: impl FnMut(usize) -> T) -> [T; N] {
    let mut out = [std::mem::MaybeUninit::<T>::uninit(); N];
    for (i, o) in out.iter_mut().enumerate() {
        *o = std::mem::MaybeUninit::new(f(i));
    }
    // SAFETY: every element was written above; `[MaybeUninit<T>; N]` has the layout of `[T; N]`.
    unsafe { std::ptr::read(out.as_ptr() as *const [T; N]) }
}

impl Real for f64 {
    type Mask = bool;
    type Quad = [f64; 4];
    const LANES: usize = 1;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        f64::mul_add(self, a, b)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        if self > o { self } else { o }
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        if self < o { self } else { o }
    }
    #[inline(always)]
    fn ge(self, o: Self) -> bool {
        self >= o
    }
    #[inline(always)]
    fn gt(self, o: Self) -> bool {
        self > o
    }
    #[inline(always)]
    fn le(self, o: Self) -> bool {
        self <= o
    }
    #[inline(always)]
    fn lt(self, o: Self) -> bool {
        self < o
    }
    #[inline(always)]
    fn eq(self, o: Self) -> bool {
        self == o
    }
    #[inline(always)]
    fn select(m: bool, yes: Self, no: Self) -> Self {
        if m { yes } else { no }
    }
    #[inline(always)]
    fn and(a: bool, b: bool) -> bool {
        a && b
    }
    #[inline(always)]
    fn not(m: bool) -> bool {
        !m
    }
    #[inline(always)]
    fn bits(m: bool) -> u32 {
        m as u32
    }
    #[inline(always)]
    fn lane(self, _: usize) -> f64 {
        self
    }
    #[inline(always)]
    fn from_lanes(mut f: impl FnMut(usize) -> f64) -> Self {
        f(0)
    }
    #[inline(always)]
    unsafe fn load(p: *const f64) -> Self {
        unsafe { *p }
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f64) {
        unsafe { *p = self }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same expression on every type, lane by lane against f64.
    #[cfg(target_arch = "x86_64")]
    fn agrees<T: Real>() {
        let xs = [1.0, -2.0, 0.5, f64::NAN, -0.0, 3.0, 1e-300, -7.5, 0.25, 2.0, -1e300, 0.5, 4.0, -3.0, f64::INFINITY, 0.0];
        let x = T::from_lanes(|l| xs[l]);
        let y = T::splat(0.5);
        let r = T::select(x.gt(y), x.sqrt(), (-x).abs().max(y).min(T::splat(2.0)) * 3.0 - 1.0);
        let fused = x.mul_add(T::splat(0.1), T::splat(-0.3));
        let m = T::bits(T::and(x.ge(y), T::not(x.eq(T::splat(3.0)))));
        let lt = T::bits(x.lt(y));
        for l in 0..T::LANES {
            let s = xs[l];
            let clamped = <f64 as Real>::min(<f64 as Real>::max((-s).abs(), 0.5), 2.0);
            let e = f64::select(s.gt(0.5), s.sqrt(), clamped * 3.0 - 1.0);
            assert_eq!(r.lane(l).to_bits(), e.to_bits(), "lane {l}");
            assert_eq!(fused.lane(l).to_bits(), s.mul_add(0.1, -0.3).to_bits(), "mul_add lane {l}");
            assert_eq!((m >> l) & 1 == 1, s >= 0.5 && s != 3.0, "lane {l}");
            assert_eq!((lt >> l) & 1 == 1, s < 0.5, "lane {l}");
            let c = x.clamp(-1.0, 1.0).lane(l);
            assert_eq!(c.to_bits(), s.clamp(-1.0, 1.0).to_bits(), "clamp lane {l}");
        }
    }

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn vector_types_agree_bitwise_with_scalar() {
        #[target_feature(enable = "avx2,fma")]
        fn avx2() {
            agrees::<F64x4>();
            agrees::<Pair<F64x4>>();
        }
        agrees::<f64>();
        agrees::<Pair<f64>>();
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            unsafe { avx2() }
        }
    }
}
