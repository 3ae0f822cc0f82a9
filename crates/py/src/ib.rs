//! `Spreader` and the kernel functions: the immersed-boundary layer (crate `activefiber-ib`).

use crate::arrays::{check_finite, check_shape, f64_array, f64_bytes, require_memory};
use crate::call::detached;
use crate::grid::PyPeriodicGrid;
use activefiber_ib::{IbError, Placement, Spreader, KERNELS};
use ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::sync::Mutex;

fn ib_err(e: IbError) -> PyErr {
    crate::errors::to_pyerr(e)
}

/// Spreading and interpolation for one point set on one grid, kind and kernel.
#[pyclass(name = "Spreader", module = "activefiber._engine", frozen)]
pub struct PySpreader {
    inner: Mutex<Spreader>,
    kind: String,
}

impl PySpreader {
    fn lock(&self) -> std::sync::MutexGuard<'_, Spreader> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[pymethods]
impl PySpreader {
    #[new]
    fn new(grid: PyRef<'_, PyPeriodicGrid>, kind: &str, kernel: &str) -> PyResult<Self> {
        let placement = Placement::from_name(kind).map_err(ib_err)?;
        let kernel = activefiber_ib::kernel(kernel).map_err(ib_err)?;
        // `Spreader::new` indexes its tiles' buckets: (tiles² n + 1) usize, tiles = 2 ⌊n / 2p⌋;
        // and a spreader is of use only with one field of the grid, which spreading allocates
        // (so `PeriodicGrid(4096, 1.0).spread(...)` is refused here, before the 15 GB index)
        let n = grid.grid.n();
        let tiles = (2 * (n / (2 * kernel.width()))).max(1) as f64;
        let index = 8.0 * (tiles * tiles * n as f64 + 1.0) + 4.0 * n as f64;
        require_memory(index + f64_bytes((n as f64).powi(3)), || format!("a spreader and one field on a {n}³ grid"))?;
        Ok(PySpreader { inner: Mutex::new(Spreader::new(grid.grid, kernel, placement)), kind: kind.to_string() })
    }

    #[getter]
    fn kind(&self) -> String {
        self.kind.clone()
    }
    #[getter]
    fn kernel(&self) -> &'static str {
        self.lock().kernel().name()
    }
    fn __len__(&self) -> usize {
        self.lock().len()
    }

    /// Set the points, shape `(M, 3)`; computes every weight once.
    fn set_points(&self, py: Python<'_>, points: &Bound<'_, PyAny>) -> PyResult<()> {
        let points = f64_array(points, "points")?;
        check_shape("points", points.shape(), &[None, Some(3)], "(M, 3)")?;
        let ps = points.as_slice().expect("checked contiguous");
        // per point: its bucket and order (u32 each) and 3 weights and 3 first nodes per offset set
        let (m, sets, p) = ((ps.len() / 3) as f64, if self.kind == "faces" { 2.0 } else { 1.0 }, self.lock().kernel().width() as f64);
        require_memory(m * (8.0 + sets * 3.0 * (8.0 * p + 4.0)), || format!("spreading weights of {m} points"))?;
        detached(py, || self.lock().set_points(ps))
    }

    /// Spread `values` of shape `(M,)` or `(M, c)` (times `weights`, shape `(M,)`).
    #[pyo3(signature = (values, weights=None))]
    fn spread<'py>(&self, py: Python<'py>, values: &Bound<'py, PyAny>, weights: Option<&Bound<'py, PyAny>>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let values = f64_array(values, "values")?;
        let weights = weights.map(|w| f64_array(w, "weights")).transpose()?;
        let m = self.lock().len();
        let n = self.lock().grid().n();
        let shape = values.shape().to_vec();
        let c = match shape.as_slice() {
            [mm] if *mm == m => 1,
            [mm, c] if *mm == m => *c,
            _ => return Err(PyValueError::new_err(format!("values: shape {shape:?} is not allowed; expected ({m},) or ({m}, c) for the {m} points set"))),
        };
        if let Some(w) = &weights {
            check_shape("weights", w.shape(), &[Some(m)], &format!("({m},)"))?;
        }
        let out_shape: Vec<usize> = if shape.len() == 1 { vec![n, n, n] } else { vec![c, n, n, n] };
        require_memory(f64_bytes(c as f64 * (n as f64).powi(3)), || format!("a spread field of {c} component(s) on a {n}³ grid"))?;
        let vs = values.as_slice().expect("checked contiguous");
        let ws = weights.as_ref().map(|w| w.as_slice().expect("checked contiguous"));
        let field = detached(py, || {
            // A fresh zero array: accumulate into it rather than zeroing it a second time.
            let mut field = ArrayD::<f64>::zeros(IxDyn(&out_shape));
            self.lock().spread_add(vs, c, ws, field.as_slice_mut().expect("fresh array"))?;
            Ok::<_, IbError>(field)
        })?;
        Ok(field.into_pyarray(py))
    }

    /// Interpolate `field` of shape `(n, n, n)` or `(c, n, n, n)` to the points.
    fn interpolate<'py>(&self, py: Python<'py>, field: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let field = f64_array(field, "field")?;
        let m = self.lock().len();
        let n = self.lock().grid().n();
        let shape = field.shape().to_vec();
        let c = match shape.as_slice() {
            [a, b, d] if [*a, *b, *d] == [n, n, n] => 1,
            [c, a, b, d] if [*a, *b, *d] == [n, n, n] => *c,
            _ => return Err(PyValueError::new_err(format!("field: shape {shape:?} is not allowed; expected ({n}, {n}, {n}) or (c, {n}, {n}, {n})"))),
        };
        let out_shape: Vec<usize> = if shape.len() == 3 { vec![m] } else { vec![m, c] };
        require_memory(f64_bytes(m as f64 * c as f64), || format!("{c} interpolated component(s) at {m} points"))?;
        let fs = field.as_slice().expect("checked contiguous");
        let out = detached(py, || {
            let mut out = ArrayD::<f64>::zeros(IxDyn(&out_shape));
            self.lock().interpolate(fs, c, out.as_slice_mut().expect("fresh array"))?;
            Ok::<_, IbError>(out)
        })?;
        Ok(out.into_pyarray(py))
    }

    fn __repr__(&self) -> String {
        let s = self.lock();
        format!("Spreader(kind={:?}, kernel={:?}, points={})", self.kind, s.kernel().name(), s.len())
    }
}

/// φ(r) of kernel `name`, elementwise over an array of any shape (r in grid spacings).
#[pyfunction]
fn kernel_phi<'py>(py: Python<'py>, name: &str, r: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let k = activefiber_ib::kernel(name).map_err(ib_err)?;
    let r = f64_array(r, "r")?;
    check_finite("r", r.shape(), r.as_slice().expect("checked contiguous"), None)?;
    let out = r.as_array().mapv(|x| k.phi(x));
    Ok(out.into_pyarray(py))
}

/// Width (nodes per axis) of kernel `name`.
#[pyfunction]
fn kernel_width(name: &str) -> PyResult<usize> {
    Ok(activefiber_ib::kernel(name).map_err(ib_err)?.width())
}

/// The hydrodynamic radius `r_h / h` of kernel `name`, measured on `n³` cells of the MAC
/// grid's periodic Stokes solver (GIL released); `n = 32` is the value every scene uses.
#[pyfunction]
#[pyo3(signature = (name, n=32))]
fn hydrodynamic_radius(py: Python<'_>, name: &str, n: usize) -> PyResult<f64> {
    let k = activefiber_ib::kernel(name).map_err(ib_err)?;
    if !(8..=256).contains(&n) {
        return Err(PyValueError::new_err(format!("n = {n} is not allowed; expected a number of cells in [8, 256]")));
    }
    detached(py, || activefiber_engine::hydrodynamic_radius_on(k, n))
}

/// Names of the registered kernels, the default first.
#[pyfunction]
fn kernel_names() -> Vec<&'static str> {
    KERNELS.iter().map(|k| k.name()).collect()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySpreader>()?;
    m.add_function(wrap_pyfunction!(kernel_phi, m)?)?;
    m.add_function(wrap_pyfunction!(kernel_width, m)?)?;
    m.add_function(wrap_pyfunction!(kernel_names, m)?)?;
    m.add_function(wrap_pyfunction!(hydrodynamic_radius, m)?)?;
    Ok(())
}
