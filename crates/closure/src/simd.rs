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

use std::ops::{Add, Div, Mul, Neg, Sub};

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

/// Two values of a [`Real`] type operated on together: twice the lanes, and two independent
/// dependency chains interleaved instruction by instruction, so that the long-latency divisions
/// and square roots of one half overlap the other half's (the kernel is latency-bound otherwise).
#[derive(Clone, Copy)]
pub struct Pair<T>(pub T, pub T);

macro_rules! pair_binop {
    ($tr:ident, $f:ident) => {
        impl<T: Real> $tr for Pair<T> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                Pair(self.0.$f(o.0), self.1.$f(o.1))
            }
        }
        impl<T: Real> $tr<f64> for Pair<T> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: f64) -> Self {
                let o = T::splat(o);
                Pair(self.0.$f(o), self.1.$f(o))
            }
        }
    };
}
pair_binop!(Add, add);
pair_binop!(Sub, sub);
pair_binop!(Mul, mul);
pair_binop!(Div, div);

impl<T: Real> Neg for Pair<T> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Pair(-self.0, -self.1)
    }
}

impl<T: Real> Real for Pair<T> {
    type Mask = (T::Mask, T::Mask);
    type Quad = T::Quad;
    const LANES: usize = 2 * T::LANES;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Pair(T::splat(x), T::splat(x))
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Pair(self.0.sqrt(), self.1.sqrt())
    }
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        Pair(self.0.mul_add(a.0, b.0), self.1.mul_add(a.1, b.1))
    }
    #[inline(always)]
    fn abs(self) -> Self {
        Pair(self.0.abs(), self.1.abs())
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        Pair(self.0.max(o.0), self.1.max(o.1))
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        Pair(self.0.min(o.0), self.1.min(o.1))
    }
    #[inline(always)]
    fn ge(self, o: Self) -> Self::Mask {
        (self.0.ge(o.0), self.1.ge(o.1))
    }
    #[inline(always)]
    fn gt(self, o: Self) -> Self::Mask {
        (self.0.gt(o.0), self.1.gt(o.1))
    }
    #[inline(always)]
    fn le(self, o: Self) -> Self::Mask {
        (self.0.le(o.0), self.1.le(o.1))
    }
    #[inline(always)]
    fn lt(self, o: Self) -> Self::Mask {
        (self.0.lt(o.0), self.1.lt(o.1))
    }
    #[inline(always)]
    fn eq(self, o: Self) -> Self::Mask {
        (self.0.eq(o.0), self.1.eq(o.1))
    }
    #[inline(always)]
    fn select(m: Self::Mask, yes: Self, no: Self) -> Self {
        Pair(T::select(m.0, yes.0, no.0), T::select(m.1, yes.1, no.1))
    }
    #[inline(always)]
    fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask {
        (T::and(a.0, b.0), T::and(a.1, b.1))
    }
    #[inline(always)]
    fn not(m: Self::Mask) -> Self::Mask {
        (T::not(m.0), T::not(m.1))
    }
    #[inline(always)]
    fn bits(m: Self::Mask) -> u32 {
        T::bits(m.0) | (T::bits(m.1) << T::LANES)
    }
    #[inline(always)]
    fn lane(self, l: usize) -> f64 {
        if l < T::LANES { self.0.lane(l) } else { self.1.lane(l - T::LANES) }
    }
    #[inline(always)]
    fn from_lanes(mut f: impl FnMut(usize) -> f64) -> Self {
        let lo = T::from_lanes(&mut f);
        Pair(lo, T::from_lanes(|l| f(l + T::LANES)))
    }
    #[inline(always)]
    unsafe fn load(p: *const f64) -> Self {
        unsafe { Pair(T::load(p), T::load(p.add(T::LANES))) }
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f64) {
        unsafe {
            self.0.store(p);
            self.1.store(p.add(T::LANES));
        }
    }
}

/// The operators of a vector type from its intrinsics, and the lane-array helpers.
macro_rules! vector_ops {
    ($ty:ident, $lanes:expr, $add:ident, $sub:ident, $mul:ident, $div:ident, $set1:ident, $neg:expr) => {
        impl Neg for $ty {
            type Output = Self;
            /// Flips the sign bit, as scalar negation (`0 - x` would turn -0 into +0).
            #[inline(always)]
            fn neg(self) -> Self {
                unsafe { $ty($neg(self.0)) }
            }
        }
        impl Add for $ty {
            type Output = Self;
            #[inline(always)]
            fn add(self, o: Self) -> Self {
                unsafe { $ty(arch::$add(self.0, o.0)) }
            }
        }
        impl Sub for $ty {
            type Output = Self;
            #[inline(always)]
            fn sub(self, o: Self) -> Self {
                unsafe { $ty(arch::$sub(self.0, o.0)) }
            }
        }
        impl Mul for $ty {
            type Output = Self;
            #[inline(always)]
            fn mul(self, o: Self) -> Self {
                unsafe { $ty(arch::$mul(self.0, o.0)) }
            }
        }
        impl Div for $ty {
            type Output = Self;
            #[inline(always)]
            fn div(self, o: Self) -> Self {
                unsafe { $ty(arch::$div(self.0, o.0)) }
            }
        }
        impl Add<f64> for $ty {
            type Output = Self;
            #[inline(always)]
            fn add(self, o: f64) -> Self {
                self + unsafe { $ty(arch::$set1(o)) }
            }
        }
        impl Sub<f64> for $ty {
            type Output = Self;
            #[inline(always)]
            fn sub(self, o: f64) -> Self {
                self - unsafe { $ty(arch::$set1(o)) }
            }
        }
        impl Mul<f64> for $ty {
            type Output = Self;
            #[inline(always)]
            fn mul(self, o: f64) -> Self {
                self * unsafe { $ty(arch::$set1(o)) }
            }
        }
        impl Div<f64> for $ty {
            type Output = Self;
            #[inline(always)]
            fn div(self, o: f64) -> Self {
                self / unsafe { $ty(arch::$set1(o)) }
            }
        }
        impl $ty {
            #[inline(always)]
            fn to_array(self) -> [f64; $lanes] {
                let mut a = [0.0; $lanes];
                unsafe { Real::store(self, a.as_mut_ptr()) };
                a
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::F64x4;

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::*;
    use std::arch::x86_64 as arch;

    /// Four lanes in an AVX register; only built under `#[target_feature(enable = "avx2,fma")]`.
    #[derive(Clone, Copy)]
    pub struct F64x4(arch::__m256d);

    vector_ops!(F64x4, 4, _mm256_add_pd, _mm256_sub_pd, _mm256_mul_pd, _mm256_div_pd, _mm256_set1_pd, |x| arch::_mm256_xor_pd(x, arch::_mm256_set1_pd(-0.0)));

    impl Real for F64x4 {
        /// All-ones lanes where true.
        type Mask = arch::__m256d;
        type Quad = F64x4;
        const LANES: usize = 4;
        #[inline(always)]
        fn splat(x: f64) -> Self {
            unsafe { F64x4(arch::_mm256_set1_pd(x)) }
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            unsafe { F64x4(arch::_mm256_sqrt_pd(self.0)) }
        }
        #[inline(always)]
        fn mul_add(self, a: Self, b: Self) -> Self {
            unsafe { F64x4(arch::_mm256_fmadd_pd(self.0, a.0, b.0)) }
        }
        #[inline(always)]
        fn abs(self) -> Self {
            unsafe { F64x4(arch::_mm256_andnot_pd(arch::_mm256_set1_pd(-0.0), self.0)) }
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            // maxpd returns its second operand unless the first is strictly greater.
            unsafe { F64x4(arch::_mm256_max_pd(self.0, o.0)) }
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            unsafe { F64x4(arch::_mm256_min_pd(self.0, o.0)) }
        }
        #[inline(always)]
        fn ge(self, o: Self) -> Self::Mask {
            unsafe { arch::_mm256_cmp_pd::<{ arch::_CMP_GE_OQ }>(self.0, o.0) }
        }
        #[inline(always)]
        fn gt(self, o: Self) -> Self::Mask {
            unsafe { arch::_mm256_cmp_pd::<{ arch::_CMP_GT_OQ }>(self.0, o.0) }
        }
        #[inline(always)]
        fn le(self, o: Self) -> Self::Mask {
            unsafe { arch::_mm256_cmp_pd::<{ arch::_CMP_LE_OQ }>(self.0, o.0) }
        }
        #[inline(always)]
        fn lt(self, o: Self) -> Self::Mask {
            unsafe { arch::_mm256_cmp_pd::<{ arch::_CMP_LT_OQ }>(self.0, o.0) }
        }
        #[inline(always)]
        fn eq(self, o: Self) -> Self::Mask {
            unsafe { arch::_mm256_cmp_pd::<{ arch::_CMP_EQ_OQ }>(self.0, o.0) }
        }
        #[inline(always)]
        fn select(m: Self::Mask, yes: Self, no: Self) -> Self {
            unsafe { F64x4(arch::_mm256_blendv_pd(no.0, yes.0, m)) }
        }
        #[inline(always)]
        fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask {
            unsafe { arch::_mm256_and_pd(a, b) }
        }
        #[inline(always)]
        fn not(m: Self::Mask) -> Self::Mask {
            unsafe { arch::_mm256_xor_pd(m, arch::_mm256_castsi256_pd(arch::_mm256_set1_epi64x(-1))) }
        }
        #[inline(always)]
        fn bits(m: Self::Mask) -> u32 {
            unsafe { arch::_mm256_movemask_pd(m) as u32 }
        }
        #[inline(always)]
        fn lane(self, l: usize) -> f64 {
            self.to_array()[l]
        }
        #[inline(always)]
        fn from_lanes(f: impl FnMut(usize) -> f64) -> Self {
            let a: [f64; 4] = super::array(f);
            unsafe { <Self as Real>::load(a.as_ptr()) }
        }
        #[inline(always)]
        unsafe fn load(p: *const f64) -> Self {
            unsafe { F64x4(arch::_mm256_loadu_pd(p)) }
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f64) {
            unsafe { arch::_mm256_storeu_pd(p, self.0) }
        }
    }

    impl Quad for F64x4 {
        #[inline(always)]
        fn zero() -> Self {
            Self::splat(0.0)
        }
        #[inline(always)]
        unsafe fn load(p: *const f64) -> Self {
            unsafe { <Self as Real>::load(p) }
        }
        #[inline(always)]
        fn add_mul(self, c: Self, t: f64) -> Self {
            c.mul_add(Self::splat(t), self)
        }
        #[inline(always)]
        fn first3(self) -> [f64; 3] {
            let a = self.to_array();
            [a[0], a[1], a[2]]
        }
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
