//! Eigen-decomposition of a symmetric 3x3 matrix, robust to repeated eigenvalues.
//!
//! The eigenvalues come from the trigonometric formula; the eigenvector of whichever extreme
//! eigenvalue is further from the middle one (so its gap is at least a quarter of the spread) is
//! the largest cross product of two rows of `Q - λI`; the other two come from an exact Jacobi
//! rotation of Q restricted to the orthogonal complement. The vectors are orthonormal to
//! round-off for any spectrum, including `λ1 = λ2`, `λ2 = λ3` and `Q ∝ I`.

/// Eigenvalues in descending order and the matching orthonormal eigenvectors (`vectors[k]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eigen {
    pub values: [f64; 3],
    pub vectors: [[f64; 3]; 3],
}

#[inline]
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[inline]
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// `Q v` for Q in the 6-component order xx, xy, xz, yy, yz, zz.
#[inline]
pub fn sym_mul(q: &[f64; 6], v: [f64; 3]) -> [f64; 3] {
    [
        q[0] * v[0] + q[1] * v[1] + q[2] * v[2],
        q[1] * v[0] + q[3] * v[1] + q[4] * v[2],
        q[2] * v[0] + q[4] * v[1] + q[5] * v[2],
    ]
}

/// Unit eigenvector of the simple eigenvalue `l`: the largest cross product of rows of `Q - l I`.
#[inline]
fn isolated_vector(q: &[f64; 6], l: f64) -> [f64; 3] {
    let r0 = [q[0] - l, q[1], q[2]];
    let r1 = [q[1], q[3] - l, q[4]];
    let r2 = [q[2], q[4], q[5] - l];
    let c01 = cross(r0, r1);
    let c02 = cross(r0, r2);
    let c12 = cross(r1, r2);
    let (n01, n02, n12) = (dot(c01, c01), dot(c02, c02), dot(c12, c12));
    let (c, n) = if n01 >= n02 && n01 >= n12 {
        (c01, n01)
    } else if n02 >= n12 {
        (c02, n02)
    } else {
        (c12, n12)
    };
    scale(c, 1.0 / n.sqrt())
}

/// A unit vector orthogonal to the unit vector `w`.
#[inline]
fn orthogonal(w: [f64; 3]) -> [f64; 3] {
    let u = if w[0].abs() > w[1].abs() {
        [-w[2], 0.0, w[0]]
    } else {
        [0.0, w[2], -w[1]]
    };
    scale(u, 1.0 / dot(u, u).sqrt())
}

/// Eigen-decomposition of the symmetric matrix `q` (order xx, xy, xz, yy, yz, zz).
#[inline]
pub fn sym_eigen(q: &[f64; 6]) -> Eigen {
    let mean = (q[0] + q[3] + q[5]) / 3.0;
    let (a, b, c) = (q[0] - mean, q[3] - mean, q[5] - mean);
    let off = q[1] * q[1] + q[2] * q[2] + q[4] * q[4];
    let p2 = a * a + b * b + c * c + 2.0 * off;
    if p2 == 0.0 {
        return Eigen { values: [mean; 3], vectors: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]] };
    }
    let p = (p2 / 6.0).sqrt();
    let det = a * (b * c - q[4] * q[4]) - q[1] * (q[1] * c - q[4] * q[2]) + q[2] * (q[1] * q[4] - b * q[2]);
    let r = (0.5 * det / (p * p * p)).clamp(-1.0, 1.0);
    // The eigenvalues of B = (Q - mean I)/p solve x³ - 3x = 2r. The extreme one furthest from the
    // middle is the largest root of x³ - 3x = 2|r|, in [√3, 2], for the top eigenvalue when r ≥ 0
    // and the bottom one (negated) otherwise. On that interval f' = 3x² - 3 ≥ 6, so Newton from a
    // quadratic guess (error < 5e-3) reaches round-off in three steps, without trigonometry.
    let rho = r.abs();
    let mut x = 3f64.sqrt() + rho * (1.0 / 3.0 - 0.065_384_140_902_210_3 * rho);
    for _ in 0..3 {
        x -= (x * (x * x - 3.0) - 2.0 * rho) / (3.0 * (x * x - 1.0));
    }
    let top_isolated = r >= 0.0;
    let (l1, l3) = (mean + p * x, mean - p * x);
    let w = isolated_vector(q, if top_isolated { l1 } else { l3 });
    let u = orthogonal(w);
    let v = cross(w, u);
    let (qu, qv) = (sym_mul(q, u), sym_mul(q, v));
    let (auu, auv, avv) = (dot(u, qu), dot(u, qv), dot(v, qv));
    // The 2x2 block [[auu, auv], [auv, avv]]: eigenvalues mid ± rad, and the eigenvector of the
    // larger one written in the form without cancellation.
    let half = 0.5 * (auu - avv);
    let mid = 0.5 * (auu + avv);
    let rad = (half * half + auv * auv).sqrt();
    let (x, y) = if half >= 0.0 { (half + rad, auv) } else { (auv, rad - half) };
    let norm = (x * x + y * y).sqrt();
    let (x, y) = if norm > 0.0 { (x / norm, y / norm) } else { (1.0, 0.0) };
    let xh = [x * u[0] + y * v[0], x * u[1] + y * v[1], x * u[2] + y * v[2]];
    let xl = [x * v[0] - y * u[0], x * v[1] - y * u[1], x * v[2] - y * u[2]];
    let (eh, el) = (mid + rad, mid - rad);
    let lw = dot(w, sym_mul(q, w));
    if top_isolated {
        Eigen { values: [lw, eh, el], vectors: [w, xh, xl] }
    } else {
        Eigen { values: [eh, el, lw], vectors: [xh, xl, w] }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn residual(q: &[f64; 6], e: &Eigen) -> f64 {
        let mut worst = 0.0f64;
        for k in 0..3 {
            let qv = sym_mul(q, e.vectors[k]);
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
