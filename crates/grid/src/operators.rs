//! Second-order finite differences on the periodic MAC grid.
//!
//! Fields are flat C-order slices (see the crate docs for the layouts). Every operator writes
//! into a caller-provided output so the time step allocates nothing; each is parallel over
//! x-planes, so results do not depend on the thread count.

use crate::{Grid, SYM_COMPONENTS};
use rayon::prelude::*;

/// Periodic neighbour offsets of one node: index of `i ± 1` along each axis.
#[derive(Clone, Copy)]
struct Stencil {
    n: usize,
}

impl Stencil {
    #[inline]
    fn up(&self, i: usize) -> usize {
        if i + 1 == self.n { 0 } else { i + 1 }
    }
    #[inline]
    fn down(&self, i: usize) -> usize {
        if i == 0 { self.n - 1 } else { i - 1 }
    }
    /// Flat index of `(i, j, k)` shifted by `s ∈ {-1, 0, 1}` along `axis`.
    #[inline]
    fn at(&self, ijk: [usize; 3], axis: usize, s: i32) -> usize {
        let mut p = ijk;
        p[axis] = match s {
            1 => self.up(p[axis]),
            -1 => self.down(p[axis]),
            _ => p[axis],
        };
        (p[0] * self.n + p[1]) * self.n + p[2]
    }
    /// Flat index shifted along two axes.
    #[inline]
    fn at2(&self, ijk: [usize; 3], a: usize, sa: i32, b: usize, sb: i32) -> usize {
        let mut p = ijk;
        for (axis, s) in [(a, sa), (b, sb)] {
            p[axis] = match s {
                1 => self.up(p[axis]),
                -1 => self.down(p[axis]),
                _ => p[axis],
            };
        }
        (p[0] * self.n + p[1]) * self.n + p[2]
    }
}

/// Run `f(ijk, flat)` for every node of an output block of `ncomp` fields, in parallel over
/// x-planes of every component; `f` returns the value of component `c` at that node.
fn for_each_node(grid: &Grid, out: &mut [f64], ncomp: usize, f: impl Fn(usize, [usize; 3]) -> f64 + Sync) {
    let n = grid.n();
    let size = grid.size();
    assert_eq!(out.len(), ncomp * size, "output has the wrong length");
    out.par_chunks_mut(n * n).enumerate().for_each(|(plane, dst)| {
        let c = plane / n;
        let i = plane % n;
        for j in 0..n {
            for k in 0..n {
                dst[j * n + k] = f(c, [i, j, k]);
            }
        }
    });
}

/// Gradient of a centre field onto faces: `(p[i] - p[i - e_d]) / h`; `out` is `3 n³`.
pub fn gradient(grid: &Grid, p: &[f64], out: &mut [f64]) {
    let st = Stencil { n: grid.n() };
    let ih = 1.0 / grid.h();
    for_each_node(grid, out, 3, |d, ijk| (p[st.at(ijk, d, 0)] - p[st.at(ijk, d, -1)]) * ih);
}

/// Divergence of a face field at centres: `Σ_d (u_d[i + e_d] - u_d[i]) / h`.
pub fn divergence(grid: &Grid, u: &[f64], out: &mut [f64]) {
    let st = Stencil { n: grid.n() };
    let size = grid.size();
    let ih = 1.0 / grid.h();
    for_each_node(grid, out, 1, |_, ijk| {
        (0..3)
            .map(|d| u[d * size + st.at(ijk, d, 1)] - u[d * size + st.at(ijk, d, 0)])
            .sum::<f64>()
            * ih
    });
}

/// 7-point Laplacian of `ncomp` stacked fields (any node kind).
pub fn laplacian(grid: &Grid, phi: &[f64], out: &mut [f64]) {
    let st = Stencil { n: grid.n() };
    let size = grid.size();
    let ih2 = 1.0 / (grid.h() * grid.h());
    let ncomp = phi.len() / size;
    for_each_node(grid, out, ncomp, |c, ijk| {
        let f = &phi[c * size..(c + 1) * size];
        let centre = f[st.at(ijk, 0, 0)];
        (0..3)
            .map(|d| f[st.at(ijk, d, 1)] + f[st.at(ijk, d, -1)] - 2.0 * centre)
            .sum::<f64>()
            * ih2
    });
}

/// Velocity gradient `G_ab = ∂u_a/∂x_b` at cell centres from face velocities; `out` is
/// `9 n³` in row-major `(a, b)` order. The diagonal uses the cell's own two faces (so its
/// trace is the discrete divergence); off-diagonals average centred differences of the two faces.
pub fn velocity_gradient(grid: &Grid, u: &[f64], out: &mut [f64]) {
    let st = Stencil { n: grid.n() };
    let size = grid.size();
    let h = grid.h();
    for_each_node(grid, out, 9, |ab, ijk| {
        let (a, b) = (ab / 3, ab % 3);
        let ua = &u[a * size..(a + 1) * size];
        if a == b {
            (ua[st.at(ijk, a, 1)] - ua[st.at(ijk, a, 0)]) / h
        } else {
            let left = ua[st.at(ijk, b, 1)] - ua[st.at(ijk, b, -1)];
            let right = ua[st.at2(ijk, a, 1, b, 1)] - ua[st.at2(ijk, a, 1, b, -1)];
            (left + right) / (4.0 * h)
        }
    });
}

/// Index into [`SYM_COMPONENTS`] of the symmetric pair `(a, b)`.
#[inline]
pub fn sym_index(a: usize, b: usize) -> usize {
    let (a, b) = if a <= b { (a, b) } else { (b, a) };
    SYM_COMPONENTS.iter().position(|&p| p == (a, b)).expect("a, b < 3")
}

/// Divergence of a symmetric centre tensor field (`6 n³`) onto faces: `(∇·Q)_a` at the faces
/// normal to `a`; `out` is `3 n³`.
pub fn tensor_divergence(grid: &Grid, q: &[f64], out: &mut [f64]) {
    let st = Stencil { n: grid.n() };
    let size = grid.size();
    let h = grid.h();
    for_each_node(grid, out, 3, |a, ijk| {
        let mut acc = 0.0;
        for b in 0..3 {
            let qab = &q[sym_index(a, b) * size..(sym_index(a, b) + 1) * size];
            if a == b {
                acc += (qab[st.at(ijk, a, 0)] - qab[st.at(ijk, a, -1)]) / h;
            } else {
                // Q_ab averaged onto the face, then a centred difference along b.
                let plus = qab[st.at(ijk, b, 1)] + qab[st.at2(ijk, a, -1, b, 1)];
                let minus = qab[st.at(ijk, b, -1)] + qab[st.at2(ijk, a, -1, b, -1)];
                acc += (plus - minus) / (4.0 * h);
            }
        }
        acc
    });
}

/// Advection `u·∇φ` at centres of `ncomp` stacked centre fields, with the face velocity
/// averaged to the centre and centred differences of `φ`.
pub fn advection(grid: &Grid, u: &[f64], phi: &[f64], out: &mut [f64]) {
    let st = Stencil { n: grid.n() };
    let size = grid.size();
    let h = grid.h();
    let ncomp = phi.len() / size;
    for_each_node(grid, out, ncomp, |c, ijk| {
        let f = &phi[c * size..(c + 1) * size];
        (0..3)
            .map(|d| {
                let ud = &u[d * size..(d + 1) * size];
                let ubar = 0.5 * (ud[st.at(ijk, d, 0)] + ud[st.at(ijk, d, 1)]);
                ubar * (f[st.at(ijk, d, 1)] - f[st.at(ijk, d, -1)]) / (2.0 * h)
            })
            .sum()
    });
}
