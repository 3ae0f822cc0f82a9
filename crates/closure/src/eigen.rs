//! Eigen-decomposition of a symmetric 3x3 matrix, robust to repeated eigenvalues.
//!
//! The extreme eigenvalue furthest from the middle one comes from Newton on the depressed cubic
//! (no trigonometry); its eigenvector (its gap is at least a quarter of the spread) is
//! the largest cross product of two rows of `Q - λI`; the other two come from an exact Jacobi
//! rotation of Q restricted to the orthogonal complement. The vectors are orthonormal to
//! round-off for any spectrum, including `λ1 = λ2`, `λ2 = λ3` and `Q ∝ I`. Written over
//! [`Real`] with branches as selects, so the closure kernel decomposes several points at once.

use crate::simd::{cross, dot, scale, select3, sym_mul as sym_mul_t, Pair, Real, Vec3};

/// Eigenvalues in descending order and the matching orthonormal eigenvectors (`vectors[k]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eigen<T = f64> {
    pub values: [T; 3],
    pub vectors: [Vec3<T>; 3],
}

/// Power-series coefficients (in ρ, on [0, 1]) of a degree-8 fit of `2 cos(acos(ρ)/3)`, the
/// largest root of `x³ - 3x = 2ρ`; max error 8.5e-9 (Chebyshev least squares).
const ROOT_FIT: [f64; 9] = [
    1.732050816082167,
    0.333_332_535_423_973_34,
    -0.096_206_550_542_126_87,
    0.049_197_677_066_983_62,
    -0.030_190_559_198_315_956,
    0.018_744_165_605_266_833,
    -0.009_859_050_384_626_308,
    0.003_542_755_588_713_062_5,
    -0.000_611_795_886_913_952,
];

/// Unit eigenvector of the simple eigenvalue `l`: the largest cross product of rows of `Q - l I`.
#[inline(always)]
fn isolated_vector<T: Real>(q: &[T; 6], l: T) -> Vec3<T> {
    let r0 = [q[0] - l, q[1], q[2]];
    let r1 = [q[1], q[3] - l, q[4]];
    let r2 = [q[2], q[4], q[5] - l];
    let c01 = cross(r0, r1);
    let c02 = cross(r0, r2);
    let c12 = cross(r1, r2);
    let (n01, n02, n12) = (dot(c01, c01), dot(c02, c02), dot(c12, c12));
    let first = T::and(n01.ge(n02), n01.ge(n12));
    let second = n02.ge(n12);
    let c = select3(first, c01, select3(second, c02, c12));
    let n = T::select(first, n01, T::select(second, n02, n12));
    scale(c, T::splat(1.0) / n.sqrt())
}

/// A unit vector orthogonal to the unit vector `w`.
#[inline(always)]
fn orthogonal<T: Real>(w: Vec3<T>) -> Vec3<T> {
    let zero = T::splat(0.0);
    let u = select3(w[0].abs().gt(w[1].abs()), [-w[2], zero, w[0]], [zero, w[2], -w[1]]);
    scale(u, T::splat(1.0) / dot(u, u).sqrt())
}

/// First step of [`sym_eigen`]: the extreme eigenvalue furthest from the middle one, whether it
/// is the top one, and whether Q is a multiple of I.
#[derive(Clone, Copy)]
struct Extreme<T: Real> {
    mean: T,
    value: T,
    top: T::Mask,
    scalar: T::Mask,
}

/// Second step of [`sym_eigen`]: the isolated unit eigenvector `w` and an orthonormal basis
/// `u, v` of its complement.
#[derive(Clone, Copy)]
struct Basis<T> {
    w: Vec3<T>,
    u: Vec3<T>,
    v: Vec3<T>,
}

/// Eigen-decomposition of the symmetric matrix `q` (order xx, xy, xz, yy, yz, zz), for one
/// matrix (`T = f64`) or one per lane of a vector type.
#[inline(always)]
pub fn sym_eigen<T: Real>(q: &[T; 6]) -> Eigen<T> {
    let x = extreme(q);
    let b = basis(q, &x);
    finish(q, &x, &b)
}

/// [`sym_eigen`] of the first `n` matrices of a block, two vectors at a time as one [`Pair`]:
/// the decomposition is one long chain of dependent square roots and divisions, and the pair
/// interleaves two independent chains instruction by instruction, which consecutive matrices
/// one at a time do not get from the processor (measured in `docs/closure.md`). The same
/// operations per lane as [`sym_eigen`], so the same bits.
#[inline(always)]
pub fn sym_eigen_block<T: Real, const B: usize>(q: &[[T; 6]; B], n: usize, out: &mut [Eigen<T>; B]) {
    let mut v = 0;
    while v + 1 < n {
        let (a, b) = (&q[v], &q[v + 1]);
        let qp = [Pair(a[0], b[0]), Pair(a[1], b[1]), Pair(a[2], b[2]), Pair(a[3], b[3]), Pair(a[4], b[4]), Pair(a[5], b[5])];
        let e = sym_eigen(&qp);
        for k in 0..3 {
            (out[v].values[k], out[v + 1].values[k]) = (e.values[k].0, e.values[k].1);
            for i in 0..3 {
                (out[v].vectors[k][i], out[v + 1].vectors[k][i]) = (e.vectors[k][i].0, e.vectors[k][i].1);
            }
        }
        v += 2;
    }
    if v < n {
        out[v] = sym_eigen(&q[v]);
    }
}

#[inline(always)]
fn extreme<T: Real>(q: &[T; 6]) -> Extreme<T> {
    let (zero, one) = (T::splat(0.0), T::splat(1.0));
    let mean = (q[0] + q[3] + q[5]) * (1.0 / 3.0);
    let (a, b, c) = (q[0] - mean, q[3] - mean, q[5] - mean);
    let off = q[1] * q[1] + q[2] * q[2] + q[4] * q[4];
    let p2 = a * a + b * b + c * c + off * 2.0;
    // Q = mean I: any orthonormal frame; computed on a stand-in p and replaced at the end.
    let scalar = p2.eq(zero);
    let p = (T::select(scalar, one, p2) * (1.0 / 6.0)).sqrt();
    let det = a * (b * c - q[4] * q[4]) - q[1] * (q[1] * c - q[4] * q[2]) + q[2] * (q[1] * q[4] - b * q[2]);
    let r = (det * 0.5 / (p * p * p)).clamp(-1.0, 1.0);
    // The eigenvalues of B = (Q - mean I)/p solve x³ - 3x = 2r. The extreme one furthest from the
    // middle is the largest root of x³ - 3x = 2|r|, in [√3, 2], for the top eigenvalue when r ≥ 0
    // and the bottom one (negated) otherwise. On that interval f' = 3x² - 3 ≥ 6, so one Newton
    // step from a degree-8 polynomial fit of the root (error < 1e-8) reaches round-off, without
    // trigonometry and with one division (the kernel is bound by its divisions and roots).
    let rho = r.abs();
    let mut x = T::splat(ROOT_FIT[8]);
    for &c in ROOT_FIT[..8].iter().rev() {
        x = x.mul_add(rho, T::splat(c));
    }
    x = x - (x * (x * x - 3.0) - rho * 2.0) / ((x * x - 1.0) * 3.0);
    let top = r.ge(zero);
    Extreme { mean, value: T::select(top, mean + p * x, mean - p * x), top, scalar }
}

#[inline(always)]
fn basis<T: Real>(q: &[T; 6], x: &Extreme<T>) -> Basis<T> {
    let w = isolated_vector(q, x.value);
    let u = orthogonal(w);
    Basis { w, u, v: cross(w, u) }
}

#[inline(always)]
fn finish<T: Real>(q: &[T; 6], x: &Extreme<T>, b: &Basis<T>) -> Eigen<T> {
    let (zero, one) = (T::splat(0.0), T::splat(1.0));
    let (w, u, v) = (b.w, b.u, b.v);
    let (qu, qv) = (sym_mul_t(q, u), sym_mul_t(q, v));
    let (auu, auv, avv) = (dot(u, qu), dot(u, qv), dot(v, qv));
    // The 2x2 block [[auu, auv], [auv, avv]]: eigenvalues mid ± rad, and the eigenvector of the
    // larger one written in the form without cancellation.
    let half = (auu - avv) * 0.5;
    let mid = (auu + avv) * 0.5;
    let rad = (half * half + auv * auv).sqrt();
    let half_ge = half.ge(zero);
    let hx = T::select(half_ge, half + rad, auv);
    let hy = T::select(half_ge, auv, rad - half);
    let norm = (hx * hx + hy * hy).sqrt();
    let spread = norm.gt(zero);
    let inv = one / T::select(spread, norm, one);
    let hx = T::select(spread, hx * inv, one);
    let hy = T::select(spread, hy * inv, zero);
    let xh = [hx * u[0] + hy * v[0], hx * u[1] + hy * v[1], hx * u[2] + hy * v[2]];
    let xl = [hx * v[0] - hy * u[0], hx * v[1] - hy * u[1], hx * v[2] - hy * u[2]];
    let (eh, el) = (mid + rad, mid - rad);
    let lw = dot(w, sym_mul_t(q, w));
    let t = x.top;
    let values = [T::select(t, lw, eh), T::select(t, eh, el), T::select(t, el, lw)];
    let vectors = [select3(t, w, xh), select3(t, xh, xl), select3(t, xl, w)];
    let scalar = x.scalar;
    Eigen {
        values: values.map(|v| T::select(scalar, x.mean, v)),
        vectors: [
            select3(scalar, [one, zero, zero], vectors[0]),
            select3(scalar, [zero, one, zero], vectors[1]),
            select3(scalar, [zero, zero, one], vectors[2]),
        ],
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }

    fn residual(q: &[f64; 6], e: &Eigen) -> f64 {
        let mut worst = 0.0f64;
        for k in 0..3 {
            let qv = sym_mul_t(q, e.vectors[k]);
            for i in 0..3 {
                worst = worst.max((qv[i] - e.values[k] * e.vectors[k][i]).abs());
            }
            for l in 0..3 {
                let d = dot(e.vectors[k], e.vectors[l]) - if k == l { 1.0 } else { 0.0 };
                worst = worst.max(d.abs());
            }
        }
        worst
    }

    /// R diag(l) Rᵀ with R the rotation by `angle` about a generic unit axis (Rodrigues).
    pub(crate) fn rotated(l: [f64; 3], angle: f64) -> [f64; 6] {
        let n = [0.48, -0.6, 0.64];
        let (s, c) = angle.sin_cos();
        let skew = [[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]];
        let mut r = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                r[i][j] = if i == j { c } else { 0.0 } + s * skew[i][j] + (1.0 - c) * n[i] * n[j];
            }
        }
        let m = |i: usize, j: usize| (0..3).map(|k| r[i][k] * l[k] * r[j][k]).sum::<f64>();
        [m(0, 0), m(0, 1), m(0, 2), m(1, 1), m(1, 2), m(2, 2)]
    }

    #[test]
    fn eigen_residual_at_round_off_for_repeated_and_close_eigenvalues() {
        let spectra = [
            [0.5, 0.3, 0.2],
            [0.4, 0.4, 0.2],
            [0.6, 0.2, 0.2],
            [1.0 / 3.0; 3],
            [0.995, 0.0025, 0.0025],
            [0.4, 0.4 - 1e-9, 0.2 + 1e-9],
            [1.0, 0.0, 0.0],
        ];
        for l in spectra {
            for angle in [0.0, 1e-9, 0.3, 2.0] {
                let q = rotated(l, angle);
                let e = sym_eigen(&q);
                assert!(residual(&q, &e) < 2e-15, "spectrum {l:?}, angle {angle}: {}", residual(&q, &e));
                for k in 0..3 {
                    assert!((e.values[k] - l[k]).abs() < 2e-15, "{l:?} {angle} {:?}", e.values);
                }
            }
        }
    }
}
