//! `F64x4`: four f64 lanes in an x86 AVX register, the [`Real`] and [`Quad`] impls from AVX2 and
//! FMA intrinsics. Compiled only on x86_64, and apart from the generic code because every method
//! is an intrinsic that is sound only inside `#[target_feature(enable = "avx2,fma")]` code
//! (see the parent module).

use super::{Quad, Real};
use std::arch::x86_64 as arch;
use std::ops::{Add, Div, Mul, Neg, Sub};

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
