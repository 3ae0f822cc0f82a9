//! `PeriodicGrid`: the periodic box and its FFT solvers.

use crate::arrays::{check_shape, f64_array, f64_bytes, require_memory, spectrum_bytes};
use crate::call::detached;
use activefiber_grid::{Grid, GridError, HelmholtzSolver, NodeKind, StokesSolver};
use ndarray::{Array3, Array4, ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArray3, PyArray4, PyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::sync::Mutex;

/// Parse a node-kind name, naming the argument on error.
pub fn node_kind(kind: &str) -> PyResult<NodeKind> {
    NodeKind::from_name(kind).ok_or_else(|| {
        PyValueError::new_err(format!(
            "kind = {kind:?} is not allowed; expected \"center\", \"face_x\", \"face_y\" or \"face_z\""
        ))
    })
}

/// A cubic periodic MAC grid with lazily built Stokes and Helmholtz solvers.
#[pyclass(name = "PeriodicGrid", module = "activefiber._engine", frozen)]
pub struct PyPeriodicGrid {
    pub grid: Grid,
    stokes: Mutex<Option<StokesSolver>>,
    helmholtz: Mutex<Option<HelmholtzSolver>>,
}

#[pymethods]
impl PyPeriodicGrid {
    #[new]
    fn new(n: i64, length: f64) -> PyResult<Self> {
        if n < 0 {
            return Err(PyValueError::new_err(format!(
                "n = {n} is not allowed: the grid needs at least 8 cells per side"
            )));
        }
        let grid = Grid::new(n as usize, length).map_err(crate::errors::to_pyerr)?;
        Ok(PyPeriodicGrid { grid, stokes: Mutex::new(None), helmholtz: Mutex::new(None) })
    }

    #[getter]
    fn n(&self) -> usize {
        self.grid.n()
    }
    #[getter]
    fn length(&self) -> f64 {
        self.grid.length()
    }
    #[getter]
    fn h(&self) -> f64 {
        self.grid.h()
    }

    /// Coordinates of the nodes of `kind`, shape `(n, n, n, 3)`.
    fn nodes<'py>(&self, py: Python<'py>, kind: &str) -> PyResult<Bound<'py, PyArray4<f64>>> {
        let kind = node_kind(kind)?;
        let n = self.grid.n();
        require_memory(f64_bytes(3.0 * (n as f64).powi(3)), || format!("nodes of a {n}³ grid"))?;
        let flat = self.grid.nodes(kind);
        let arr = Array4::from_shape_vec((n, n, n, 3), flat).expect("node array shape");
        Ok(arr.into_pyarray(py))
    }

    /// Periodic Stokes solve; `f` has shape `(3, n, n, n)` on faces. Returns `(u, q)`.
    fn solve_stokes<'py>(&self, py: Python<'py>, f: &Bound<'py, PyAny>) -> PyResult<(Bound<'py, PyArray4<f64>>, Bound<'py, PyArray3<f64>>)> {
        let n = self.grid.n();
        let f = f64_array(f, "f")?;
        check_shape("f", f.shape(), &[Some(3), Some(n), Some(n), Some(n)], &format!("(3, {n}, {n}, {n})"))?;
        let fs = f.as_slice().expect("checked contiguous");
        let grid = self.grid;
        // u and q, and a first solve's solver: three force spectra and the pressure's, and the
        // FFT's per-plane scratch (about one more spectrum)
        let solver = if self.stokes.lock().unwrap_or_else(|e| e.into_inner()).is_none() { 5.0 * spectrum_bytes(n) } else { 0.0 };
        require_memory(f64_bytes(4.0 * (n as f64).powi(3)) + solver, || format!("a Stokes solve on a {n}³ grid"))?;
        let (u, q) = detached(py, || {
            let mut guard = self.stokes.lock().unwrap_or_else(|e| e.into_inner());
            let solver = guard.get_or_insert_with(|| StokesSolver::new(grid));
            let mut u = Array4::<f64>::zeros((3, n, n, n));
            let mut q = Array3::<f64>::zeros((n, n, n));
            solver.solve(fs, u.as_slice_mut().unwrap(), Some(q.as_slice_mut().unwrap()))?;
            Ok::<_, GridError>((u, q))
        })?;
        Ok((u.into_pyarray(py), q.into_pyarray(py)))
    }

    /// `(I - κΔ) φ = g` for `g` of shape `(n, n, n)` or `(m, n, n, n)`.
    fn solve_helmholtz<'py>(&self, py: Python<'py>, g: &Bound<'py, PyAny>, kappa: f64) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let n = self.grid.n();
        let g = f64_array(g, "g")?;
        let shape = g.shape().to_vec();
        let ok = (shape.len() == 3 || shape.len() == 4) && shape[shape.len() - 3..] == [n, n, n];
        if !ok {
            return Err(PyValueError::new_err(format!(
                "g: shape {shape:?} is not allowed; expected ({n}, {n}, {n}) or (m, {n}, {n}, {n})"
            )));
        }
        let gs = g.as_slice().expect("checked contiguous");
        let grid = self.grid;
        // φ, and a first solve's solver: one spectrum and the FFT's scratch (about one more)
        let solver = if self.helmholtz.lock().unwrap_or_else(|e| e.into_inner()).is_none() { 2.0 * spectrum_bytes(n) } else { 0.0 };
        require_memory(f64_bytes(gs.len() as f64) + solver, || format!("a Helmholtz solve on a {n}³ grid"))?;
        let phi = detached(py, || {
            let mut guard = self.helmholtz.lock().unwrap_or_else(|e| e.into_inner());
            let solver = guard.get_or_insert_with(|| HelmholtzSolver::new(grid));
            let mut phi = ArrayD::<f64>::zeros(IxDyn(&shape));
            solver.solve(gs, kappa, phi.as_slice_mut().unwrap())?;
            Ok::<_, GridError>(phi)
        })?;
        Ok(phi.into_pyarray(py))
    }

    fn __repr__(&self) -> String {
        format!("PeriodicGrid(n={}, length={})", self.grid.n(), self.grid.length())
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPeriodicGrid>()?;
    Ok(())
}
