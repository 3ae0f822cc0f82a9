//! Formation of the mobility matrices `M = B* L⁻¹ B` one column at a time.
//!
//! Column `j` spreads a unit value at one marker, applies `L⁻¹` with a periodic FFT solve and
//! interpolates the result at every marker. Columns are distributed over a fixed set of workers,
//! each with its own solver and buffers; every column is computed the same way whichever
//! worker computes it, so the matrix does not depend on the thread count.

use crate::SphereError;
use activefiber_grid::{Grid, HelmholtzSolver, NodeKind, StokesSolver};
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
}

struct Worker {
    solver: Solver,
    point: Spreader,
    rhs: Vec<f64>,
    sol: Vec<f64>,
    column: Vec<f64>,
}

/// Form `B* L⁻¹ B` for markers `points` (`3 Nb`, point-major). Rows and columns are ordered
/// `(marker, component)`: index `c·m + d`.
pub fn form(grid: Grid, kernel: &'static dyn Kernel, points: &[f64], op: Operator) -> Result<Mat<f64>, SphereError> {
    let c = op.components();
    let nb = points.len() / 3;
    let dim = c * nb;
    let placement = op.placement();
    let mut all = Spreader::new(grid, kernel, placement);
    all.set_points(points).map_err(|e| SphereError::Invalid { name: "markers", value: format!("{nb} points"), allowed: e.to_string() })?;
    let fields = c * grid.size();
    let workers: Vec<Mutex<Worker>> = (0..rayon::current_num_threads().max(1))
        .map(|_| {
            Mutex::new(Worker {
                solver: Solver::new(grid, op),
                point: Spreader::new(grid, kernel, placement),
                rhs: vec![0.0; fields],
                sol: vec![0.0; fields],
                column: vec![0.0; dim],
            })
        })
        .collect();
    let mut m = Mat::<f64>::zeros(dim, dim);
    // Column-major storage: column j is a contiguous slice of the matrix.
    let cols: Vec<(usize, &mut [f64])> = column_slices(&mut m);
    let nworkers = workers.len();
    let per = dim.div_ceil(nworkers);
    let mut chunks: Vec<Vec<(usize, &mut [f64])>> = (0..nworkers).map(|_| Vec::new()).collect();
    for (j, col) in cols {
        chunks[j / per].push((j, col));
    }
    chunks.into_par_iter().zip(workers.par_iter()).for_each(|(mine, worker)| {
        let mut w = worker.lock().unwrap();
        let Worker { solver, point, rhs, sol, column } = &mut *w;
        let mut unit = vec![0.0; c];
        for (j, dst) in mine {
            let (marker, comp) = (j / c, j % c);
            point.set_points(&points[3 * marker..3 * marker + 3]).expect("finite marker");
            unit.fill(0.0);
            unit[comp] = 1.0;
            point.spread(&unit, c, None, rhs).expect("sizes fixed");
            solver.solve(rhs, sol);
            all.interpolate(sol, c, column).expect("sizes fixed");
            dst.copy_from_slice(column);
        }
    });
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
