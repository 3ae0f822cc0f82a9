//! Second-order finite differences on the periodic MAC grid.
//!
//! Fields are flat C-order slices (see the crate docs for the layouts). Every operator writes
//! into a caller-provided output so the time step allocates nothing; each is parallel over
//! x-planes, so results do not depend on the thread count.

use crate::{Grid, SYM_COMPONENTS};
use rayon::prelude::*;

/// One term of a linear stencil: `coef × input[comp][i + di][j + dj][k + dk]` (periodic).
#[derive(Clone, Copy)]
struct Term {
    comp: usize,
    shift: [i8; 3],
    coef: f64,
}

#[inline]
fn wrap(i: usize, s: i8, n: usize) -> usize {
    match s {
        1 => if i + 1 == n { 0 } else { i + 1 },
        -1 => if i == 0 { n - 1 } else { i - 1 },
        _ => i,
    }
}

/// `out[k] += coef × src[k + s]` along a periodic row, split so the loop vectorizes.
#[inline]
fn axpy_shifted(out: &mut [f64], coef: f64, src: &[f64], s: i8) {
    let n = out.len();
    match s {
        0 => out.iter_mut().zip(src).for_each(|(o, v)| *o += coef * v),
        1 => {
            for (o, v) in out[..n - 1].iter_mut().zip(&src[1..]) {
                *o += coef * v;
            }
            out[n - 1] += coef * src[0];
        }
        _ => {
            out[0] += coef * src[n - 1];
            for (o, v) in out[1..].iter_mut().zip(&src[..n - 1]) {
                *o += coef * v;
            }
        }
    }
}

/// Row `(i, j)` of component `comp` of a stacked field.
#[inline]
fn row(f: &[f64], n: usize, comp: usize, i: usize, j: usize) -> &[f64] {
    &f[((comp * n + i) * n + j) * n..][..n]
}

/// `out[c] = Σ_terms(c) coef × shifted input` for every output component `c`, row by row,
/// in parallel over output planes.
fn apply(grid: &Grid, input: &[f64], terms: &[Vec<Term>], out: &mut [f64]) {
    let n = grid.n();
    assert_eq!(out.len(), terms.len() * grid.size(), "output has the wrong length");
    out.par_chunks_mut(n * n).enumerate().for_each(|(plane, dst)| {
        let (c, i) = (plane / n, plane % n);
        for j in 0..n {
            let o = &mut dst[j * n..(j + 1) * n];
            o.fill(0.0);
            for t in &terms[c] {
                let src = row(input, n, t.comp, wrap(i, t.shift[0], n), wrap(j, t.shift[1], n));
                axpy_shifted(o, t.coef, src, t.shift[2]);
            }
        }
    });
}

/// Unit shift along `axis` scaled by `s`.
#[inline]
fn e(axis: usize, s: i8) -> [i8; 3] {
    let mut v = [0; 3];
    v[axis] = s;
    v
}

#[inline]
fn add(a: [i8; 3], b: [i8; 3]) -> [i8; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// Gradient of a centre field onto faces: `(p[i] - p[i - e_d]) / h`; `out` is `3 n³`.
pub fn gradient(grid: &Grid, p: &[f64], out: &mut [f64]) {
    let ih = 1.0 / grid.h();
    let terms: Vec<Vec<Term>> = (0..3)
        .map(|d| vec![Term { comp: 0, shift: [0; 3], coef: ih }, Term { comp: 0, shift: e(d, -1), coef: -ih }])
        .collect();
    apply(grid, p, &terms, out);
}

/// Divergence of a face field at centres: `Σ_d (u_d[i + e_d] - u_d[i]) / h`.
pub fn divergence(grid: &Grid, u: &[f64], out: &mut [f64]) {
    let ih = 1.0 / grid.h();
    let terms = vec![(0..3).flat_map(|d| [Term { comp: d, shift: e(d, 1), coef: ih }, Term { comp: d, shift: [0; 3], coef: -ih }]).collect()];
    apply(grid, u, &terms, out);
}

/// 7-point Laplacian of `ncomp` stacked fields (any node kind).
pub fn laplacian(grid: &Grid, phi: &[f64], out: &mut [f64]) {
    let ih2 = 1.0 / (grid.h() * grid.h());
    let ncomp = phi.len() / grid.size();
    let terms: Vec<Vec<Term>> = (0..ncomp)
        .map(|c| {
            let mut t = vec![Term { comp: c, shift: [0; 3], coef: -6.0 * ih2 }];
            for d in 0..3 {
                t.push(Term { comp: c, shift: e(d, 1), coef: ih2 });
                t.push(Term { comp: c, shift: e(d, -1), coef: ih2 });
            }
            t
        })
        .collect();
    apply(grid, phi, &terms, out);
}

/// Velocity gradient `G_ab = ∂u_a/∂x_b` at cell centres from face velocities; `out` is
/// `9 n³` in row-major `(a, b)` order. The diagonal uses the cell's own two faces (so its
/// trace is the discrete divergence); off-diagonals average centred differences of the two faces.
pub fn velocity_gradient(grid: &Grid, u: &[f64], out: &mut [f64]) {
    let h = grid.h();
    let terms: Vec<Vec<Term>> = (0..9)
        .map(|ab| {
            let (a, b) = (ab / 3, ab % 3);
            if a == b {
                vec![Term { comp: a, shift: e(a, 1), coef: 1.0 / h }, Term { comp: a, shift: [0; 3], coef: -1.0 / h }]
            } else {
                let w = 1.0 / (4.0 * h);
                vec![
                    Term { comp: a, shift: e(b, 1), coef: w },
                    Term { comp: a, shift: e(b, -1), coef: -w },
                    Term { comp: a, shift: add(e(a, 1), e(b, 1)), coef: w },
                    Term { comp: a, shift: add(e(a, 1), e(b, -1)), coef: -w },
                ]
            }
        })
        .collect();
    apply(grid, u, &terms, out);
}

/// Index into [`SYM_COMPONENTS`] of the symmetric pair `(a, b)`.
#[inline]
pub fn sym_index(a: usize, b: usize) -> usize {
    let (a, b) = if a <= b { (a, b) } else { (b, a) };
    SYM_COMPONENTS.iter().position(|&p| p == (a, b)).expect("a, b < 3")
}

/// Divergence of a symmetric centre tensor field (`6 n³`) onto faces: `(∇·Q)_a` at the faces
/// normal to `a`; `out` is `3 n³`. Off-diagonal parts are averaged onto the face, then
/// differenced (centred) along `b`.
pub fn tensor_divergence(grid: &Grid, q: &[f64], out: &mut [f64]) {
    let h = grid.h();
    let terms: Vec<Vec<Term>> = (0..3)
        .map(|a| {
            let mut t = Vec::new();
            for b in 0..3 {
                let comp = sym_index(a, b);
                if a == b {
                    t.push(Term { comp, shift: [0; 3], coef: 1.0 / h });
                    t.push(Term { comp, shift: e(a, -1), coef: -1.0 / h });
                } else {
                    let w = 1.0 / (4.0 * h);
                    t.push(Term { comp, shift: e(b, 1), coef: w });
                    t.push(Term { comp, shift: add(e(a, -1), e(b, 1)), coef: w });
                    t.push(Term { comp, shift: e(b, -1), coef: -w });
                    t.push(Term { comp, shift: add(e(a, -1), e(b, -1)), coef: -w });
                }
            }
            t
        })
        .collect();
    apply(grid, q, &terms, out);
}

/// Advection `u·∇φ` at centres of `ncomp` stacked centre fields, with the face velocity
/// averaged to the centre and centred differences of `φ`.
pub fn advection(grid: &Grid, u: &[f64], phi: &[f64], out: &mut [f64]) {
    let n = grid.n();
    assert_eq!(out.len(), phi.len(), "output has the wrong length");
    let w = 0.5 / (2.0 * grid.h());
    out.par_chunks_mut(n * n).enumerate().for_each(|(plane, dst)| {
        let (c, i) = (plane / n, plane % n);
        for j in 0..n {
            let o = &mut dst[j * n..(j + 1) * n];
            o.fill(0.0);
            // x and y: neighbours are other rows, no shift along the row
            for d in 0..2 {
                let (up, dn) = (e(d, 1), e(d, -1));
                let u0 = row(u, n, d, i, j);
                let u1 = row(u, n, d, wrap(i, up[0], n), wrap(j, up[1], n));
                let pp = row(phi, n, c, wrap(i, up[0], n), wrap(j, up[1], n));
                let pm = row(phi, n, c, wrap(i, dn[0], n), wrap(j, dn[1], n));
                for k in 0..n {
                    o[k] += w * (u0[k] + u1[k]) * (pp[k] - pm[k]);
                }
            }
            // z: neighbours along the row itself
            let uz = row(u, n, 2, i, j);
            let p = row(phi, n, c, i, j);
            for k in 1..n - 1 {
                o[k] += w * (uz[k] + uz[k + 1]) * (p[k + 1] - p[k - 1]);
            }
            o[0] += w * (uz[0] + uz[1]) * (p[1] - p[n - 1]);
            o[n - 1] += w * (uz[n - 1] + uz[0]) * (p[0] - p[n - 2]);
        }
    });
}
