//! `Stepper`: the engine's time step for one scene. The binding reads the validated `Scene`
//! into the engine's typed [`StepConfig`] and makes one detached call that assembles it.

use crate::arrays::f64_array;
use crate::call::{detached, detached_interruptible};
use crate::closure::PyBinghamClosure;
use activefiber_engine::{AdaptiveConfig, DomainConfig, FiberConfig, StepConfig, Stepper, SuspensionConfig, SuspensionParams, TangentField};
use activefiber_fiber::{Chains, FiberParams};
use activefiber_grid::Grid;
use activefiber_ib::kernel;
use activefiber_sphere::{DomainOptions, MarkerSet};
use ndarray::{Array2, Array3, Array4};
use numpy::{IntoPyArray, PyArray2, PyArray3, PyArray4};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Mutex;

/// `scene.<section>.<name>`, naming the field when it is missing or of the wrong type.
fn field<'py, T: pyo3::conversion::FromPyObjectOwned<'py>>(scene: &Bound<'py, PyAny>, section: &str, name: &str) -> PyResult<T> {
    let v = scene.getattr(section)?.getattr(name)?;
    v.extract::<T>().map_err(|_| PyValueError::new_err(format!("{section}.{name} = {v} has the wrong type")))
}

/// An optional float64 array argument as a flat vector.
fn flat(a: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<Vec<f64>>> {
    match a {
        Some(a) if !a.is_none() => Ok(Some(f64_array(a, name)?.as_slice().expect("checked contiguous").to_vec())),
        _ => Ok(None),
    }
}

/// The adaptive step's tolerances of `scene.time`, or `None` when `time.adaptive` is false.
fn adaptive_config(scene: &Bound<'_, PyAny>) -> PyResult<Option<AdaptiveConfig>> {
    if !field::<bool>(scene, "time", "adaptive")? {
        return Ok(None);
    }
    Ok(Some(AdaptiveConfig {
        levels: field(scene, "time", "adaptive_levels")?,
        cfl: field(scene, "time", "cfl")?,
        max_dstretch: field(scene, "time", "max_dstretch")?,
    }))
}

/// The engine's configuration of a validated `Scene` with its initial state.
#[allow(clippy::too_many_arguments)]
fn step_config(scene: &Bound<'_, PyAny>, q0: Option<Vec<f64>>, fiber: Option<Vec<f64>>, fiber_offsets: Option<Vec<usize>>, tracers: Option<Vec<f64>>, closure: Option<&Bound<'_, PyBinghamClosure>>, cache_dir: Option<String>, imposed_tangent: Option<[f64; 3]>) -> PyResult<StepConfig> {
    let (n, length): (usize, f64) = (field(scene, "domain", "n")?, field(scene, "domain", "length")?);
    let grid = Grid::new(n, length).map_err(crate::errors::to_pyerr)?;
    let kern = kernel(&field::<String>(scene, "domain", "kernel")?).map_err(crate::errors::to_pyerr)?;
    let domain = match field::<String>(scene, "domain", "kind")?.as_str() {
        "periodic" => DomainConfig::Periodic,
        "sphere" => DomainConfig::Sphere {
            options: DomainOptions {
                radius: field(scene, "domain", "radius")?,
                spacing_h: field(scene, "domain", "marker_spacing")?,
                inset_h: field(scene, "domain", "marker_inset")?,
                tikhonov: field(scene, "domain", "tikhonov")?,
                cache_dir: cache_dir.map(Into::into),
                markers: MarkerSet::parse(&field::<String>(scene, "domain", "markers")?).map_err(|e| PyValueError::new_err(format!("domain.{e}")))?,
            },
            nu: field(scene, "suspension", "nu")?,
        },
        other => return Err(PyValueError::new_err(format!("domain.kind = {other:?} is not allowed; expected \"periodic\" or \"sphere\""))),
    };
    let suspension = match (q0, closure) {
        (None, _) => None,
        (Some(_), None) => return Err(PyValueError::new_err("closure: a suspension (q0 given) needs the Bingham closure")),
        (Some(q0), Some(c)) => Some(SuspensionConfig {
            params: SuspensionParams { sigma_a: field(scene, "suspension", "sigma_a")?, d_t: field(scene, "suspension", "D_T")?, d_r: field(scene, "suspension", "D_R")?, beta: field(scene, "suspension", "beta")?, sigma_b: field(scene, "suspension", "sigma_b")?, zeta: field(scene, "suspension", "zeta")? },
            closure: Box::new(c.get().core.clone()),
            q0,
            imposed_tangent,
        }),
    };
    if imposed_tangent.is_some() && suspension.is_none() {
        return Err(PyValueError::new_err("imposed_tangent: it aligns a suspension, and this stepper has none (q0 is None)"));
    }
    let fiber = match fiber {
        None => None,
        Some(points) => {
            let tangent_field = match field::<String>(scene, "suspension", "tangent_field")?.as_str() {
                "vector" => TangentField::Vector,
                "tensor" => TangentField::Tensor,
                other => return Err(PyValueError::new_err(format!("suspension.tangent_field = {other:?} is not allowed; expected \"vector\" or \"tensor\""))),
            };
            let ds = field::<f64>(scene, "fiber", "ds_over_h")? * grid.h();
            let scheme = crate::fiber::fiber_scheme(&field::<String>(scene, "time", "fiber_scheme")?)?;
            let chains = fiber_offsets.map(Chains::from_offsets).transpose().map_err(crate::errors::to_pyerr)?;
            Some(FiberConfig { params: FiberParams { e: field(scene, "fiber", "E")?, k: field(scene, "fiber", "K")?, beta: 0.0, ds }, points, chains, tangent_field, scheme })
        }
    };
    Ok(StepConfig { grid, dt: field(scene, "time", "dt")?, kernel: kern, domain, suspension, fiber, tracers, adaptive: adaptive_config(scene)? })
}

/// The named pieces of a `carried` dict, each a float64 array.
fn carried_pieces(d: &Bound<'_, PyDict>) -> PyResult<Vec<(String, Vec<f64>)>> {
    d.iter()
        .map(|(k, v)| {
            let name: String = k.extract().map_err(|_| PyValueError::new_err(format!("carried: the key {k} is not a str; expected the names of Stepper.carried()")))?;
            let values = flat(Some(&v), "carried")?.expect("not None");
            Ok((name, values))
        })
        .collect()
}

/// The scene's time stepper. Build once; `run(k)` advances k steps without the GIL.
#[pyclass(name = "Stepper", module = "activefiber._engine", frozen)]
pub struct PyStepper {
    inner: Mutex<Stepper>,
    n: usize,
    info: Py<PyDict>,
}

#[pymethods]
impl PyStepper {
    /// Parameters: a validated `Scene`; the initial Q (`(6, n, n, n)`, or None without a
    /// suspension; outside a sphere it is replaced by the wall's anchoring), fiber points
    /// (`(N, 3)` or None; several fibers one after the other, fiber c at points
    /// `fiber_offsets[c] .. fiber_offsets[c + 1]`, one fiber when `fiber_offsets` is None), tracer points (`(T, 3)` or None), the closure (None without a
    /// suspension), the sphere factor cache folder, and
    /// `imposed_tangent`, a 3-vector τ whose uniform `T = ττ` aligns the suspension in place of
    /// a fiber's (the frozen space-filling fiber of the linear stability analysis' base state
    /// when |τ| = 1).
    #[new]
    #[pyo3(signature = (scene, q0=None, fiber=None, tracers=None, closure=None, *, cache_dir=None, imposed_tangent=None, fiber_offsets=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(py: Python<'_>, scene: &Bound<'_, PyAny>, q0: Option<&Bound<'_, PyAny>>, fiber: Option<&Bound<'_, PyAny>>, tracers: Option<&Bound<'_, PyAny>>, closure: Option<&Bound<'_, PyBinghamClosure>>, cache_dir: Option<String>, imposed_tangent: Option<[f64; 3]>, fiber_offsets: Option<Vec<usize>>) -> PyResult<Self> {
        let config = step_config(scene, flat(q0, "q0")?, flat(fiber, "fiber")?, fiber_offsets, flat(tracers, "tracers")?, closure, cache_dir, imposed_tangent)?;
        let n = config.grid.n();
        let radius = match &config.domain {
            DomainConfig::Sphere { options, .. } => Some(options.radius),
            DomainConfig::Periodic => None,
        };
        let (stepper, factors) = detached_interruptible(py, move || config.build())?;
        let info = PyDict::new(py);
        if let Some(r) = radius {
            info.set_item("radius", r)?;
        }
        for f in &factors {
            info.set_item(f.operator, crate::sphere::info_dict(py, &f.info)?)?;
        }
        Ok(PyStepper { inner: Mutex::new(stepper), n, info: info.unbind() })
    }

    /// Advance `steps` steps (GIL released). Raises NumericalError naming the step, time and
    /// field at the first non-finite value; the state is then that of the failed step.
    fn run(&self, py: Python<'_>, steps: u64) -> PyResult<()> {
        detached(py, || self.inner.lock().unwrap_or_else(|e| e.into_inner()).run(steps))
    }

    #[getter]
    fn step(&self) -> u64 {
        self.inner.lock().unwrap().step_index()
    }
    #[getter]
    fn time(&self) -> f64 {
        self.inner.lock().unwrap().time()
    }
    /// Formation details of the sphere's matrices (empty for a periodic scene).
    #[getter]
    fn info<'py>(&self, py: Python<'py>) -> Bound<'py, PyDict> {
        self.info.bind(py).clone()
    }

    /// Copy of Q, `(6, n, n, n)` (components xx, xy, xz, yy, yz, zz), or None.
    fn q<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray4<f64>>> {
        let n = self.n;
        let st = self.inner.lock().unwrap();
        st.q().map(|q| Array4::from_shape_vec((6, n, n, n), q.to_vec()).expect("shape").into_pyarray(py))
    }
    /// Copy of the face velocity of the last step, `(3, n, n, n)`.
    fn velocity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray4<f64>> {
        let n = self.n;
        let st = self.inner.lock().unwrap();
        Array4::from_shape_vec((3, n, n, n), st.velocity().to_vec()).expect("shape").into_pyarray(py)
    }
    /// Copy of the fiber points `(M+1, 3)`, or None.
    fn fiber<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<f64>>> {
        let st = self.inner.lock().unwrap();
        st.fiber_points().map(|x| Array2::from_shape_vec((x.len() / 3, 3), x.to_vec()).expect("shape").into_pyarray(py))
    }
    /// Copy of the tracer points `(T, 3)`, or None.
    fn tracers<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<f64>>> {
        let st = self.inner.lock().unwrap();
        st.tracer_points().map(|x| Array2::from_shape_vec((x.len() / 3, 3), x.to_vec()).expect("shape").into_pyarray(py))
    }

    /// Restore an exact state (checkpoint); `carried` is `carried()` of the same moment, a dict
    /// of its named pieces (every piece this scene carries, no other).
    #[pyo3(signature = (step, time, q=None, fiber=None, tracers=None, carried=None))]
    fn set_state(&self, step: u64, time: f64, q: Option<&Bound<'_, PyAny>>, fiber: Option<&Bound<'_, PyAny>>, tracers: Option<&Bound<'_, PyAny>>, carried: Option<&Bound<'_, PyDict>>) -> PyResult<()> {
        let (q, f, t) = (flat(q, "q")?, flat(fiber, "fiber")?, flat(tracers, "tracers")?);
        let carried = carried.map(carried_pieces).transpose()?;
        let views: Option<Vec<(&str, &[f64])>> = carried.as_ref().map(|c| c.iter().map(|(name, v)| (name.as_str(), v.as_slice())).collect());
        let mut st = self.inner.lock().unwrap();
        st.set_state(step, time, q.as_deref(), f.as_deref(), t.as_deref(), views.as_deref()).map_err(crate::errors::to_pyerr)
    }

    /// The state the next step needs besides Q, fiber and tracers, as a dict of named float64
    /// arrays (names from `CARRIED_STATE`: the periodic active force spectra, or with the
    /// constraint stress the last face velocity; the adaptive step's level and calm count);
    /// empty when the scene carries nothing.
    fn carried<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (name, values) in self.inner.lock().unwrap().carried_state() {
            d.set_item(name, values.into_pyarray(py))?;
        }
        Ok(d)
    }

    /// Cells whose centre is inside the sphere (`(n, n, n)` bool); None in a periodic box or
    /// without a suspension.
    fn inside<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray3<bool>>> {
        let n = self.n;
        let st = self.inner.lock().unwrap();
        st.inside().map(|m| Array3::from_shape_vec((n, n, n), m.to_vec()).expect("shape").into_pyarray(py))
    }

    /// Per-frame diagnostics, a dict with exactly the names of the scene's groups of
    /// `DIAGNOSTICS` (the fiber's energy parts and stretch of the current state, max |u| of the
    /// last step, the suspension's mean and largest scalar order over the fluid, closure
    /// projections, the constraint stress' Stokes solves, the adaptive step's dt and substep
    /// counts), and `timings`, seconds per phase; counts and timings since the last call (reset).
    fn diagnostics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (values, timings) = detached(py, || {
            let mut st = self.inner.lock().unwrap_or_else(|e| e.into_inner());
            Ok::<_, activefiber_engine::EngineError>((st.diagnostics()?, st.take_timings()))
        })?;
        let d = PyDict::new(py);
        for (name, value) in values {
            d.set_item(name, value)?;
        }
        let t = PyDict::new(py);
        for (name, secs) in timings {
            t.set_item(name, secs)?;
        }
        d.set_item("timings", t)?;
        Ok(d)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyStepper>()?;
    m.add("CARRIED_STATE", activefiber_engine::CARRIED_STATE.to_vec())?;
    let groups = PyDict::new(m.py());
    for (group, names) in activefiber_engine::DIAGNOSTICS {
        groups.set_item(group, names.to_vec())?;
    }
    m.add("DIAGNOSTICS", groups)?;
    Ok(())
}
