//! What a frame reports about the step's state: one record of named values, computed here from
//! the state the stepper holds (the suspension's order from the closure crate's eigen-solver, so
//! no copy of Q crosses to Python for it), with every name listed once in [`DIAGNOSTICS`].

use super::Stepper;
use crate::EngineError;
use activefiber_closure::sym_eigen;
use rayon::prelude::*;

/// The per-frame diagnostics by group, as `(group, names)`: `always` in every scene, `fiber`
/// with fibers, `suspension` with a suspension, `constraint` with the constraint stress
/// (σ_b ≠ 0), `adaptive` with an adaptive step. A run file holds the groups its scene has, and
/// [`Stepper::diagnostics`] gives exactly those names.
pub const DIAGNOSTICS: [(&str, &[&str]); 5] = [
    ("always", &["max_u", "closure_projections"]),
    ("fiber", &["fiber_energy", "fiber_bending", "fiber_stretching", "fiber_alignment", "stretch_max", "stretch_mean", "stretch_min"]),
    ("suspension", &["order_mean", "order_max"]),
    ("constraint", &["flow_iterations"]),
    ("adaptive", &["dt", "dt_min", "substeps", "rejected_steps", "forced_steps"]),
];

/// Cells per task of the order statistics: a fixed partition, so the mean is the same sum in
/// the same order on any number of threads.
const ORDER_CHUNK: usize = 1 << 12;

impl Stepper {
    /// The frame's diagnostics, group by group in the order of [`DIAGNOSTICS`]: the fiber's
    /// energy parts and stretch of the current state, max |u| of the last step, the
    /// suspension's mean and largest scalar order `s = (3 λ_max(Q) - 1)/2` over the fluid's
    /// cells, and the counts since the last call (closure projections, the constraint stress'
    /// Stokes solves, the adaptive step's substeps), which are reset.
    pub fn diagnostics(&mut self) -> Result<Vec<(&'static str, f64)>, EngineError> {
        self.refresh()?;
        let mut out = Vec::with_capacity(20);
        let max_u = self.u.par_chunks(1 << 14).map(|c| c.iter().fold(0.0f64, |a, v| a.max(v.abs()))).reduce(|| 0.0, f64::max);
        out.extend([("max_u", max_u), ("closure_projections", self.take_projected() as f64)]);
        if let Some(f) = &self.fiber {
            let (e, s) = (f.energy(), f.stretch()?);
            out.extend([("fiber_energy", e.total()), ("fiber_bending", e.bending), ("fiber_stretching", e.stretching), ("fiber_alignment", e.alignment)]);
            out.extend([("stretch_max", s.max), ("stretch_mean", s.mean), ("stretch_min", s.min)]);
        }
        if let Some(s) = &self.suspension {
            let (mean, max) = order_statistics(&s.q, s.inside());
            out.extend([("order_mean", mean), ("order_max", max)]);
        }
        if let Some(n) = self.take_flow_iterations() {
            out.push(("flow_iterations", n as f64));
        }
        if let Some(a) = self.take_adaptive() {
            let dt_min = if a.dt_min.is_finite() { a.dt_min } else { a.dt };
            out.extend([("dt", a.dt), ("dt_min", dt_min), ("substeps", a.accepted as f64), ("rejected_steps", a.rejected as f64), ("forced_steps", a.forced as f64)]);
        }
        Ok(out)
    }
}

/// Mean and largest scalar order `(3 λ_max - 1)/2` of the 6-component field `q` over the cells
/// where `inside` holds (every cell without it).
fn order_statistics(q: &[f64], inside: Option<&[bool]>) -> (f64, f64) {
    let size = q.len() / 6;
    let partial: Vec<(f64, f64, usize)> = (0..size.div_ceil(ORDER_CHUNK))
        .into_par_iter()
        .map(|chunk| {
            let (mut sum, mut max, mut count) = (0.0, f64::NEG_INFINITY, 0);
            for p in chunk * ORDER_CHUNK..((chunk + 1) * ORDER_CHUNK).min(size) {
                if inside.is_some_and(|m| !m[p]) {
                    continue;
                }
                let s = 0.5 * (3.0 * sym_eigen(&std::array::from_fn(|c| q[c * size + p])).values[0] - 1.0);
                (sum, max, count) = (sum + s, f64::max(max, s), count + 1);
            }
            (sum, max, count)
        })
        .collect();
    let (sum, max, count) = partial.iter().fold((0.0, f64::NEG_INFINITY, 0), |(s, m, c), &(ps, pm, pc)| (s + ps, m.max(pm), c + pc));
    (sum / count as f64, max)
}
