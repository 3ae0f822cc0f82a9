//! `SphereDomain`: no-slip Stokes and Dirichlet Helmholtz solves in a sphere (crate
//! `activefiber-sphere`).

use crate::arrays::{check_shape, f64_array};
use crate::call::{detached, detached_interruptible};
use crate::grid::PyPeriodicGrid;
use activefiber_sphere::{DomainOptions, FactorInfo, MarkerSet, SphereDomain, SphereError};
use ndarray::{Array2, Array3, Array4, ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArray2, PyArray3, PyArray4, PyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::Mutex;

/// A sphere in a periodic box with its constrained solvers (factors built on first use).
#[pyclass(name = "SphereDomain", module = "activefiber._engine", frozen)]
pub struct PySphereDomain {
    inner: Mutex<SphereDomain>,
}

impl PySphereDomain {
    fn lock(&self) -> std::sync::MutexGuard<'_, SphereDomain> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A factor's formation details as a dict (shared with `Stepper.info`).
pub(crate) fn info_dict<'py>(py: Python<'py>, info: &FactorInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("dim", info.dim)?;
    d.set_item("condition", info.condition)?;
    d.set_item("shift", info.shift)?;
    d.set_item("seconds", info.seconds)?;
    d.set_item("bytes", info.bytes)?;
    d.set_item("from_cache", info.from_cache)?;
    d.set_item("cache_note", info.cache_note.clone())?;
    Ok(d)
}

fn point_array<'py>(py: Python<'py>, flat: &[f64]) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_vec((flat.len() / 3, 3), flat.to_vec()).expect("3 per point").into_pyarray(py)
}

#[pymethods]
impl PySphereDomain {
    #[new]
    #[pyo3(signature = (grid, radius, marker_spacing, inset, kernel, tikhonov, cache_dir, markers))]
    #[allow(clippy::too_many_arguments)]
    fn new(py: Python<'_>, grid: PyRef<'_, PyPeriodicGrid>, radius: f64, marker_spacing: f64, inset: f64, kernel: &str, tikhonov: f64, cache_dir: Option<PathBuf>, markers: &str) -> PyResult<Self> {
        let k = activefiber_ib::kernel(kernel).map_err(|e| PyValueError::new_err(format!("kernel: {e}")))?;
        let g = grid.grid;
        let markers = MarkerSet::parse(markers).map_err(crate::errors::to_pyerr)?;
        let opts = DomainOptions { radius, spacing_h: marker_spacing, inset_h: inset, tikhonov, cache_dir, markers };
        let d = detached(py, || SphereDomain::new(g, k, opts))?;
        Ok(PySphereDomain { inner: Mutex::new(d) })
    }

    /// Marker positions, shape `(Nb, 3)`.
    #[getter]
    fn markers<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        point_array(py, &self.lock().markers().points)
    }
    /// Outward unit normals at the markers, shape `(Nb, 3)`.
    #[getter]
    fn normals<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        point_array(py, &self.lock().markers().normals)
    }
    /// Radius the markers sit on (`radius - inset h`).
    #[getter]
    fn marker_radius(&self) -> f64 {
        self.lock().markers().radius
    }

    /// Build (or load) the Stokes factor now.
    fn prepare_stokes(&self, py: Python<'_>) -> PyResult<()> {
        detached_interruptible(py, || self.lock().prepare_stokes().map(|_| ()))
    }

    /// Build (or load) the Helmholtz factor for `kappa` now.
    fn prepare_helmholtz(&self, py: Python<'_>, kappa: f64) -> PyResult<()> {
        detached_interruptible(py, || self.lock().prepare_helmholtz(kappa).map(|_| ()))
    }

    /// `{"nb", "stokes": {...} | None, "helmholtz": {kappa: {...}}}`.
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = self.lock();
        let out = PyDict::new(py);
        out.set_item("nb", d.markers().len())?;
        out.set_item("markers", d.markers().set().name())?;
        out.set_item("marker_spacing", d.options().spacing_h * d.grid().h())?;
        out.set_item("marker_radius", d.markers().radius)?;
        let (stokes, helmholtz) = d.factor_infos();
        match stokes {
            Some(i) => out.set_item("stokes", info_dict(py, i)?)?,
            None => out.set_item("stokes", py.None())?,
        }
        let h = PyDict::new(py);
        for (kappa, i) in helmholtz {
            h.set_item(kappa, info_dict(py, i)?)?;
        }
        out.set_item("helmholtz", h)?;
        Ok(out)
    }

    /// No-slip Stokes; `f` `(3, n, n, n)` on faces. Returns `(u, q)`.
    fn solve_stokes<'py>(&self, py: Python<'py>, f: &Bound<'py, PyAny>) -> PyResult<(Bound<'py, PyArray4<f64>>, Bound<'py, PyArray3<f64>>)> {
        let n = self.lock().grid().n();
        let f = f64_array(f, "f")?;
        check_shape("f", f.shape(), &[Some(3), Some(n), Some(n), Some(n)], &format!("(3, {n}, {n}, {n})"))?;
        let fs = f.as_slice().expect("checked contiguous");
        let (u, q) = detached_interruptible(py, || {
            let mut u = Array4::<f64>::zeros((3, n, n, n));
            let mut q = Array3::<f64>::zeros((n, n, n));
            self.lock().solve_stokes(fs, u.as_slice_mut().unwrap(), Some(q.as_slice_mut().unwrap()))?;
            Ok::<_, SphereError>((u, q))
        })?;
        Ok((u.into_pyarray(py), q.into_pyarray(py)))
    }

    /// Dirichlet `(I - κΔ)φ = g`; `g` `(n, n, n)` or `(c, n, n, n)`, `boundary_values` `(Nb,)` or
    /// `(Nb, c)`.
    fn solve_helmholtz<'py>(&self, py: Python<'py>, g: &Bound<'py, PyAny>, kappa: f64, boundary_values: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (n, nb) = {
            let d = self.lock();
            (d.grid().n(), d.markers().len())
        };
        let g = f64_array(g, "g")?;
        let shape = g.shape().to_vec();
        if !((shape.len() == 3 || shape.len() == 4) && shape[shape.len() - 3..] == [n, n, n]) {
            return Err(PyValueError::new_err(format!("g: shape {shape:?} is not allowed; expected ({n}, {n}, {n}) or (c, {n}, {n}, {n})")));
        }
        let c = if shape.len() == 4 { shape[0] } else { 1 };
        let b = f64_array(boundary_values, "boundary_values")?;
        let want: Vec<Option<usize>> = if shape.len() == 4 { vec![Some(nb), Some(c)] } else { vec![Some(nb)] };
        let what = if shape.len() == 4 { format!("({nb}, {c}): one column per field") } else { format!("({nb},)") };
        check_shape("boundary_values", b.shape(), &want, &what)?;
        let (gs, bs) = (g.as_slice().expect("checked contiguous"), b.as_slice().expect("checked contiguous"));
        let phi = detached_interruptible(py, || {
            let mut phi = ArrayD::<f64>::zeros(IxDyn(&shape));
            self.lock().solve_helmholtz(gs, kappa, bs, phi.as_slice_mut().unwrap())?;
            Ok::<_, SphereError>(phi)
        })?;
        Ok(phi.into_pyarray(py))
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySphereDomain>()?;
    Ok(())
}
