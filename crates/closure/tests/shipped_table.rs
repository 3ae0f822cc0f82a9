//! The shipped closure table (`python/activefiber/data/bingham_closure.npz`, read here without
//! Python) against the Bingham distribution's moments computed in this file by brute-force
//! quadrature on the sphere, with exponents found here by Newton's method on the second moments.
//! Nothing is shared with the fit or its ground truth (`activefiber.closure.truth`, which
//! reduces the azimuthal integral to Bessel functions): the rule is Gauss-Legendre in the polar
//! angle θ and the trapezoid rule in φ, and its own convergence is checked by doubling both.

mod common;

use activefiber_closure::{BinghamClosure, MomentTable};
use common::npz;
use std::f64::consts::PI;

/// The shipped file, as the Python package loads it.
const TABLE_FILE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../python/activefiber/data/bingham_closure.npz");

/// `activefiber.closure.TOLERANCE`, the feasibility tolerance the package builds the closure with.
const FEASIBILITY_TOLERANCE: f64 = 1e-10;

/// docs/closure.md ("The shipped table"): the regenerated file's max error of S against the
/// ground truth on 7003 check points is 6.5e-12 (the requirement is 1e-10). Allowed
/// here: 1e-11, the documented error with a margin for points between the check points and
/// for the eigen-decomposition of a rotated Q.
const S_TOLERANCE: f64 = 1e-11;

fn shipped_closure() -> BinghamClosure {
    let bytes = std::fs::read(TABLE_FILE).unwrap_or_else(|e| panic!("{TABLE_FILE}: {e}"));
    let files = npz::members(&bytes);
    let get = |name: &str| npz::npy_f64(files.get(name).unwrap_or_else(|| panic!("{TABLE_FILE}: no {name}")));
    // activefiber/closure/table.py FORMAT_VERSION: the layout read below (an int64 scalar).
    let version = files.get("format_version.npy").expect("format_version.npy");
    assert_eq!(i64::from_le_bytes(version[version.len() - 8..].try_into().unwrap()), 1, "closure table format_version");
    let (_, r) = get("r_breaks.npy");
    let (_, s) = get("s_breaks.npy");
    let (shape, coeffs) = get("coeffs.npy");
    assert_eq!(shape.len(), 5, "coeffs shape {shape:?}");
    let table = MomentTable::new(&r, &s, shape[4] - 1, &coeffs).unwrap();
    BinghamClosure::new(table, FEASIBILITY_TOLERANCE).unwrap()
}

/// Quadrature nodes on the half sphere p1 >= 0 (the Bingham density is even in p), polar axis
/// e1: `p = (cos θ, sin θ cos φ, sin θ sin φ)`; stores `(p1², p2², p3², weight)`.
/// θ in [0, π/2]: `panels` Gauss-Legendre panels of 16 points; φ: `nphi` trapezoid nodes.
/// The trapezoid rule converges geometrically for the periodic analytic integrands here.
struct Rule {
    nodes: Vec<[f64; 4]>,
    rows: usize,
}

/// Gauss-Legendre nodes and weights on [-1, 1] (Newton on P_n from Chebyshev guesses).
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let mut x = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    (p0, p1) = (p1, ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64);
                }
                let dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let dx = p1 / dp;
                x -= dx;
                if dx.abs() < 1e-15 {
                    let mut q = (1.0, x);
                    for k in 2..=n {
                        q = (q.1, ((2 * k - 1) as f64 * x * q.1 - (k - 1) as f64 * q.0) / k as f64);
                    }
                    let dp = n as f64 * (x * q.1 - q.0) / (x * x - 1.0);
                    return (x, 2.0 / ((1.0 - x * x) * dp * dp));
                }
            }
            panic!("Gauss-Legendre: Newton did not converge for node {i} of {n}");
        })
        .collect()
}

impl Rule {
    fn new(panels: usize, nphi: usize) -> Rule {
        let gl = gauss_legendre(16);
        let mut nodes = Vec::new();
        let width = 0.5 * PI / panels as f64;
        for p in 0..panels {
            for &(x, w) in &gl {
                let th = width * (p as f64 + 0.5 * (x + 1.0));
                let (st, ct) = th.sin_cos();
                for k in 0..nphi {
                    let (sp, cp) = (2.0 * PI * k as f64 / nphi as f64).sin_cos();
                    let (p2, p3) = (st * cp, st * sp);
                    nodes.push([ct * ct, p2 * p2, p3 * p3, 0.5 * width * w * st * 2.0 * PI / nphi as f64]);
                }
            }
        }
        Rule { nodes, rows: nphi }
    }

    /// `<p_i²>` and `<p_i² p_j²>` for the density `exp(λ1 p1² + λ2 p2²)` (λ3 = 0). Summed one
    /// ring of constant θ at a time, then over rings, to keep the round-off of 10⁵ terms small.
    fn moments(&self, lam: [f64; 2]) -> ([f64; 3], [[f64; 3]; 3]) {
        let shift = lam[0].max(lam[1]).max(0.0);
        let (mut z, mut m2, mut m4) = (0.0, [0.0; 3], [[0.0; 3]; 3]);
        for ring in self.nodes.chunks(self.rows) {
            let (mut rz, mut r2, mut r4) = (0.0, [0.0; 3], [[0.0; 3]; 3]);
            for &[a, b, c, w] in ring {
                let f = w * (lam[0] * a + lam[1] * b - shift).exp();
                let p = [a, b, c];
                rz += f;
                for i in 0..3 {
                    r2[i] += f * p[i];
                    for j in 0..3 {
                        r4[i][j] += f * p[i] * p[j];
                    }
                }
            }
            z += rz;
            for i in 0..3 {
                m2[i] += r2[i];
                for j in 0..3 {
                    m4[i][j] += r4[i][j];
                }
            }
        }
        (m2.map(|v| v / z), m4.map(|row| row.map(|v| v / z)))
    }

    /// Exponents `(λ1, λ2)` (λ3 = 0) whose second moments are `μ1 >= μ2 >= μ3` (sum 1): Newton
    /// on `<p1²> = μ1`, `<p2²> = μ2`, the Jacobian being `cov(p_i², p_j²)`, with step halving.
    /// Returns the exponents and the eigenframe moments `S_iijj = <p_i² p_j²>` there.
    fn bingham(&self, mu: [f64; 3]) -> ([f64; 2], [[f64; 3]; 3]) {
        let residual = |lam: [f64; 2]| {
            let (m2, m4) = self.moments(lam);
            ([m2[0] - mu[0], m2[1] - mu[1]], m2, m4)
        };
        // Start from the Gaussian (strong-alignment) estimate λ_i = 1/(2μ3) - 1/(2μ_i).
        let mut lam = [(0.5 / mu[2] - 0.5 / mu[0]).max(0.0), (0.5 / mu[2] - 0.5 / mu[1]).max(0.0)];
        let (mut r, mut m2, mut m4) = residual(lam);
        for _ in 0..100 {
            let norm = r[0].abs().max(r[1].abs());
            if norm < 1e-15 {
                return (lam, m4);
            }
            let j = [[m4[0][0] - m2[0] * m2[0], m4[0][1] - m2[0] * m2[1]], [m4[1][0] - m2[1] * m2[0], m4[1][1] - m2[1] * m2[1]]];
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            let step = [(j[1][1] * r[0] - j[0][1] * r[1]) / det, (j[0][0] * r[1] - j[1][0] * r[0]) / det];
            let mut t = 1.0;
            loop {
                let trial = [lam[0] - t * step[0], lam[1] - t * step[1]];
                let (rt, m2t, m4t) = residual(trial);
                if rt[0].abs().max(rt[1].abs()) < norm || t < 1e-3 {
                    (lam, r, m2, m4) = (trial, rt, m2t, m4t);
                    break;
                }
                t *= 0.5;
            }
        }
        panic!("Bingham Newton did not converge at mu = {mu:?}: residual {r:?}");
    }
}

/// The full tensor `S_ijkl` (C order) of a density with eigenframe moments `s[a][b] = <p_a² p_b²>`
/// (odd moments vanish: the density is even in each eigenframe coordinate), rotated to the lab
/// frame by the orthogonal `rot` (columns the eigenvectors).
fn lab_tensor(s: &[[f64; 3]; 3], rot: &[[f64; 3]; 3]) -> [f64; 81] {
    let eig = |a: usize, b: usize, c: usize, d: usize| {
        if a == b && c == d {
            s[a][c]
        } else if (a == c && b == d) || (a == d && b == c) {
            s[a][b]
        } else {
            0.0
        }
    };
    let mut out = [0.0; 81];
    for (n, v) in out.iter_mut().enumerate() {
        let (i, j, k, l) = (n / 27, n / 9 % 3, n / 3 % 3, n % 3);
        for a in 0..3 {
            for b in 0..3 {
                for c in 0..3 {
                    for d in 0..3 {
                        *v += rot[i][a] * rot[j][b] * rot[k][c] * rot[l][d] * eig(a, b, c, d);
                    }
                }
            }
        }
    }
    out
}

/// The rotation by `angle` about the unit `axis` (Rodrigues).
fn rotation(axis: [f64; 3], angle: f64) -> [[f64; 3]; 3] {
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let [x, y, z] = axis.map(|v| v / n);
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    [[c + t * x * x, t * x * y - s * z, t * x * z + s * y], [t * x * y + s * z, c + t * y * y, t * y * z - s * x], [t * x * z - s * y, t * y * z + s * x, c + t * z * z]]
}

const PAIRS: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];

/// The cases: ordered eigenvalues and the frame (columns = eigenvectors in the lab).
fn cases() -> Vec<(&'static str, [f64; 3], [[f64; 3]; 3])> {
    let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    // Q = diag(μ3, μ1, μ2): a diagonal Q whose eigenvalues are not in decreasing order.
    let perm = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let r1 = rotation([1.0, 2.0, 3.0], 0.7);
    let r2 = rotation([-0.3, 0.5, 0.8], 2.1);
    vec![
        ("near-isotropic", [0.34, 0.333, 0.327], id),
        ("near-isotropic, rotated", [0.345, 0.33, 0.325], r2),
        ("uniaxial prolate", [0.6, 0.2, 0.2], id),
        ("uniaxial oblate", [0.45, 0.45, 0.1], id),
        ("biaxial", [0.5, 0.3, 0.2], perm),
        ("biaxial, rotated", [0.5, 0.3, 0.2], r1),
        ("strongly aligned", [0.95, 0.03, 0.02], id),
        ("strongly aligned, rotated", [0.95, 0.03, 0.02], r2),
        ("very strongly aligned", [0.99, 0.006, 0.004], perm),
        ("planar girdle", [0.6, 0.39, 0.01], r1),
        ("nearly planar, aligned", [0.9, 0.099, 0.001], r2),
        ("nearly uniaxial, extremely aligned", [0.998, 0.0011, 0.0009], id),
    ]
}

#[test]
fn shipped_table_matches_independent_bingham_quadrature() {
    let closure = shipped_closure();
    let rule = Rule::new(48, 384);
    let fine = Rule::new(96, 768);
    // A tensors: the identity (S:I = Q), a pure shear, and a general symmetric one.
    let a_tensors: [[f64; 6]; 3] = [[1.0, 0.0, 0.0, 1.0, 0.0, 1.0], [0.0, 1.0, 0.0, 0.0, 0.0, 0.0], [0.3, -0.7, 0.4, -1.1, 0.25, 0.8]];
    let mut worst = (0.0f64, "");
    for (name, mu, rot) in cases() {
        let (lam, s_eig) = rule.bingham(mu);
        // The quadrature's own convergence: the rule with twice the nodes in θ and in φ.
        let (m2f, m4f) = fine.moments(lam);
        let quad_err = (0..3).flat_map(|i| (0..3).map(move |j| (i, j))).map(|(i, j)| (m4f[i][j] - s_eig[i][j]).abs()).fold(0.0, f64::max);
        assert!(quad_err < 1e-14, "{name}: quadrature not converged ({quad_err:.2e})");
        assert!((m2f[0] - mu[0]).abs() < 1e-14 && (m2f[1] - mu[1]).abs() < 1e-14, "{name}: second moments {m2f:?}");
        let expect = lab_tensor(&s_eig, &rot);
        let mut q = [0.0; 6];
        for (c, &(i, j)) in PAIRS.iter().enumerate() {
            q[c] = (0..3).map(|a| rot[i][a] * mu[a] * rot[j][a]).sum();
        }
        let (got, infeasible) = closure.fourth_moment_point(&q);
        assert!(!infeasible, "{name}: Q flagged infeasible");
        let err = got.iter().zip(&expect).map(|(g, e)| (g - e).abs()).fold(0.0, f64::max);
        eprintln!("{name}: mu = {mu:?}, lambda = ({:.4}, {:.4}, 0), max |S - S_quad| = {err:.2e} (quadrature self-check {quad_err:.1e})", lam[0], lam[1]);
        assert!(err <= S_TOLERANCE, "{name}: max |S - S_quad| = {err:.3e}");
        if err > worst.0 {
            worst = (err, name);
        }
        for a in &a_tensors {
            let (b, _) = closure.contract_point(&q, a);
            let full = |k: usize, l: usize| a[PAIRS.iter().position(|&p| p == (k.min(l), k.max(l))).unwrap()];
            let scale: f64 = (0..9).map(|n| full(n / 3, n % 3).abs()).sum();
            for (c, &(i, j)) in PAIRS.iter().enumerate() {
                let e: f64 = (0..9).map(|n| expect[((i * 3 + j) * 3 + n / 3) * 3 + n % 3] * full(n / 3, n % 3)).sum();
                assert!((b[c] - e).abs() <= S_TOLERANCE * scale, "{name}: (S:A)_{i}{j} = {} against {e} for A = {a:?}", b[c]);
            }
        }
    }
    eprintln!("worst: {:.2e} ({})", worst.0, worst.1);
}
