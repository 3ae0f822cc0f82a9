//! `Pair<T>`: two values of a [`Real`] type operated on together. Generic over the lane type,
//! so it is apart from the scalar and the vector types it doubles.

use super::Real;
use std::ops::{Add, Div, Mul, Neg, Sub};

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
