//! Formation of the mobility matrices `M = B* L⁻¹ B` one column at a time.
//!
//! Column `j` spreads a unit value at one marker, applies `L⁻¹` with a periodic FFT solve and
//! interpolates the result at every marker. Columns are distributed over a fixed set of workers,
//! each with its own solver and buffers; every column is computed the same way whichever
//! worker computes it, so the matrix does not depend on the thread count.

use crate::SphereError;
use activefiber_grid::{Complex, Grid, HelmholtzSolver, NodeKind, StokesSolver};
use activefiber_ib::{Kernel, Placement, Spreader};
use faer::Mat;
use rayon::prelude::*;
use std::sync::Mutex;

/// Which periodic operator `L` a mobility matrix is built from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Operator {
    /// Stokes on the MAC grid: 3 unknowns per marker (forces on the faces).
    Stokes,
    /// `I - κΔ` at cell centres: 1 unknown per marker (shared by all Q components).
    Helmholtz { kappa: f64 },
}

impl Operator {
    pub fn components(self) -> usize {
        match self {
            Operator::Stokes => 3,
            Operator::Helmholtz { .. } => 1,
        }
    }
    pub fn placement(self) -> Placement {
        match self {
            Operator::Stokes => Placement::Faces,
            Operator::Helmholtz { .. } => Placement::Nodes(NodeKind::Center),
        }
    }
}

/// How the columns of a mobility matrix are computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Formation {
    /// Spread a unit value, apply a full periodic solve (forward and inverse FFTs), interpolate.
    Solves,
    /// Write the spectrum of the spread point in closed form (the spread stencil is a tensor
    /// product, so its transform is a product of three 1-D DFTs of the kernel weights), apply
    /// the symbol and transform back: the inverse FFTs only. The default.
    Spectral,
}

enum Solver {
    Stokes(StokesSolver),
    Helmholtz(HelmholtzSolver, f64),
}

impl Solver {
    fn new(grid: Grid, op: Operator) -> Self {
        match op {
            Operator::Stokes => Solver::Stokes(StokesSolver::new(grid)),
            Operator::Helmholtz { kappa } => Solver::Helmholtz(HelmholtzSolver::new(grid), kappa),
        }
    }
    fn solve(&mut self, rhs: &[f64], out: &mut [f64]) {
        let r = match self {
            Solver::Stokes(s) => s.solve(rhs, out, None),
            Solver::Helmholtz(s, kappa) => s.solve(rhs, *kappa, out),
        };
        r.expect("buffers are sized for the grid");
    }
    /// Solve with the spectrum of component `comp` equal to `ŝ = w0 ⊗ w1 ⊗ w2` (axis DFTs of
    /// one spread point, `w2` on the half axis) and every other component zero.
    fn solve_point(&mut self, w: &[Vec<Complex>; 3], comp: usize, out: &mut [f64]) {
        let r = match self {
            Solver::Stokes(s) => {
                let spectra = s.force_spectra_mut();
                for (d, spec) in spectra.iter_mut().enumerate() {
                    if d == comp {
                        fill_product(spec, w);
                    } else {
                        spec.par_iter_mut().with_min_len(4096).for_each(|v| *v = Complex::default());
                    }
                }
                s.solve_spectral(out, None)
            }
            Solver::Helmholtz(s, kappa) => {
                fill_product(s.spectrum_mut(), w);
                s.solve_spectral(*kappa, out)
            }
        };
        r.expect("buffers are sized for the grid");
    }
}

/// `spec[i, j, k] = w0[i] w1[j] w2[k]` in the `Fft3` layout.
fn fill_product(spec: &mut [Complex], w: &[Vec<Complex>; 3]) {
    let (n, m) = (w[0].len(), w[2].len());
    spec.par_chunks_mut(n * m).enumerate().for_each(|(i, plane)| {
        for j in 0..n {
            let a = w[0][i] * w[1][j];
            for (dst, wk) in plane[j * m..(j + 1) * m].iter_mut().zip(&w[2]) {
                *dst = a * wk;
            }
        }
    });
}

/// The 1-D DFTs (`Fft3::forward` sign, unnormalized) of the weights with which `kernel` spreads
/// the point `x` onto nodes of `kind` along each axis, the `h⁻³` of `δ_h` folded into axis 0.
/// Axes 0 and 1 have `n` wavenumbers, axis 2 the half axis `n/2 + 1`.
pub(crate) fn point_dfts(grid: &Grid, kernel: &dyn Kernel, kind: NodeKind, x: &[f64], roots: &[Complex], out: &mut [Vec<Complex>; 3]) {
    let n = grid.n();
    let p = kernel.width();
    let s = p / 2;
    let (inv_h, half) = (1.0 / grid.h(), 0.5 * grid.length());
    let mut wts = [0.0; activefiber_ib::MAX_WIDTH];
    for a in 0..3 {
        // the same arithmetic as `Spreader::set_points`
        let u = (x[a] + half) * inv_h - kind.offset(a);
        let mut base = u.floor();
        let mut t = u - base;
        if t >= 1.0 {
            t -= 1.0;
            base += 1.0;
        }
        kernel.weights(t, &mut wts[..p]);
        let first = (base as i64 - (s as i64 - 1)).rem_euclid(n as i64) as usize;
        let len = if a == 2 { n / 2 + 1 } else { n };
        let scale = if a == 0 { inv_h * inv_h * inv_h } else { 1.0 };
        out[a].resize(len, Complex::default());
        for (kk, dst) in out[a].iter_mut().enumerate() {
            let mut acc = Complex::default();
            for (q, w) in wts[..p].iter().enumerate() {
                acc += roots[(kk * ((first + q) % n)) % n] * *w;
            }
            *dst = acc * scale;
        }
    }
}

/// `e^{-2πi j/n}` for `j` in `0..n`.
fn roots_of_unity(n: usize) -> Vec<Complex> {
    (0..n).map(|j| Complex::from_polar(1.0, -2.0 * std::f64::consts::PI * j as f64 / n as f64)).collect()
}

/// Node kind of component `comp` for an operator.
fn node_kind(op: Operator, comp: usize) -> NodeKind {
    match op {
        Operator::Stokes => NodeKind::Face(comp),
        Operator::Helmholtz { .. } => NodeKind::Center,
    }
}

struct Worker {
    solver: Solver,
    point: Spreader,
    rhs: Vec<f64>,
    sol: Vec<f64>,
    column: Vec<f64>,
    dfts: [Vec<Complex>; 3],
}

/// Form `B* L⁻¹ B` for markers `points` (`3 Nb`, point-major) by the default
/// [`Formation::Spectral`]. Rows and columns are ordered `(marker, component)`: index `c·m + d`.
pub fn form(grid: Grid, kernel: &'static dyn Kernel, points: &[f64], op: Operator) -> Result<Mat<f64>, SphereError> {
    form_with(grid, kernel, points, op, Formation::Spectral)
}

/// Form `B* L⁻¹ B` by the chosen method (both give the same matrix to round-off).
pub fn form_with(grid: Grid, kernel: &'static dyn Kernel, points: &[f64], op: Operator, method: Formation) -> Result<Mat<f64>, SphereError> {
    form_columns(grid, kernel, points, op, method, op.components() * points.len() / 3)
}

/// The first `ncols` columns of `B* L⁻¹ B` (`dim × ncols`): the block factors of a symmetric
/// marker set need only the columns of the octant markers, which come first.
pub(crate) fn form_columns(grid: Grid, kernel: &'static dyn Kernel, points: &[f64], op: Operator, method: Formation, ncols: usize) -> Result<Mat<f64>, SphereError> {
    let c = op.components();
    let nb = points.len() / 3;
    let dim = c * nb;
    assert!(ncols <= dim, "{ncols} columns of a {dim} x {dim} matrix");
    let placement = op.placement();
    let mut all = Spreader::new(grid, kernel, placement);
    all.set_points(points).map_err(|e| SphereError::Invalid { name: "markers", value: format!("{nb} points"), allowed: e.to_string() })?;
    let fields = c * grid.size();
    let roots = roots_of_unity(grid.n());
    let workers: Vec<Mutex<Worker>> = (0..rayon::current_num_threads().max(1))
        .map(|_| {
            Mutex::new(Worker {
                solver: Solver::new(grid, op),
                point: Spreader::new(grid, kernel, placement),
                rhs: if method == Formation::Solves { vec![0.0; fields] } else { Vec::new() },
                sol: vec![0.0; fields],
                column: vec![0.0; dim],
                dfts: std::array::from_fn(|_| Vec::new()),
            })
        })
        .collect();
    let mut m = Mat::<f64>::zeros(dim, ncols);
    // Column-major storage: column j is a contiguous slice of the matrix.
    let cols: Vec<(usize, &mut [f64])> = column_slices(&mut m);
    let nworkers = workers.len();
    let per = ncols.div_ceil(nworkers).max(1);
    let mut chunks: Vec<Vec<(usize, &mut [f64])>> = (0..nworkers).map(|_| Vec::new()).collect();
    for (j, col) in cols {
        chunks[j / per].push((j, col));
    }
    chunks.into_par_iter().zip(workers.par_iter()).for_each(|(mine, worker)| {
        let mut w = worker.lock().unwrap();
        let Worker { solver, point, rhs, sol, column, dfts } = &mut *w;
        let mut unit = vec![0.0; c];
        for (j, dst) in mine {
            if crate::interrupt::requested() {
                return; // the caller reports it; the matrix is dropped
            }
            let (marker, comp) = (j / c, j % c);
            let x = &points[3 * marker..3 * marker + 3];
            match method {
                Formation::Solves => {
                    point.set_points(x).expect("finite marker");
                    unit.fill(0.0);
                    unit[comp] = 1.0;
                    point.spread(&unit, c, None, rhs).expect("sizes fixed");
                    solver.solve(rhs, sol);
                }
                Formation::Spectral => {
                    point_dfts(&grid, kernel, node_kind(op, comp), x, &roots, dfts);
                    solver.solve_point(dfts, comp, sol);
                }
            }
            all.interpolate(sol, c, column).expect("sizes fixed");
            dst.copy_from_slice(column);
        }
    });
    if crate::interrupt::requested() {
        return Err(SphereError::Interrupted);
    }
    Ok(m)
}

/// Disjoint mutable column slices of a column-major matrix.
fn column_slices(m: &mut Mat<f64>) -> Vec<(usize, &mut [f64])> {
    let (rows, cols) = (m.nrows(), m.ncols());
    let stride = m.col_stride() as usize;
    assert!(m.row_stride() == 1, "faer matrices are column major");
    let ptr = m.as_ptr_mut();
    (0..cols)
        // SAFETY: columns start `stride >= rows` apart, so the slices are disjoint and in bounds.
        .map(|j| (j, unsafe { std::slice::from_raw_parts_mut(ptr.add(j * stride), rows) }))
        .collect()
}
