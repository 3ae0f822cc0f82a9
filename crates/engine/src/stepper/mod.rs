//! The stepper: the scene's components, their buffers, and the order of one step
//! (docs/model.md §2.5), in four parts:
//!
//! - this module: the composition ([`Stepper::new`] chooses the [`ForcePath`] once), the run
//!   loop and what the stepper reports;
//! - [`step`]: one step of Δt, in the order fiber forces → flow → Lagrangian points → Q;
//! - [`substeps`]: the adaptive step's loop of substeps, undone and retried one level down;
//! - [`carried`]: the state carried from one step to the next and the exact restore of a
//!   checkpoint;
//! - [`diagnostics`]: what a frame reports about the state.
//!
//! In a periodic active suspension with σ_b = 0 the Q solve of a step also forms the spectra of
//! the next step's active force `σ_a ∇·Q^{n+1}` (`docs/performance.md`), so the flow transforms
//! only the fiber force, if any ([`ForcePath::CarriedSpectra`]). With the constraint stress
//! (`σ_b ≠ 0`) the flow is the fixed point of [`crate::constraint`], started from the previous
//! step's u ([`ForcePath::FixedPoint`]); with `ζ ≠ 0` the steric tensor `W` is formed from `Q^n`
//! once per step, before the flow, for the stress and the Q right side. A scene with
//! `σ_b = ζ = 0` runs none of this.

mod carried;
mod diagnostics;
mod step;
mod substeps;

pub use carried::CARRIED_STATE;
pub use diagnostics::DIAGNOSTICS;

use crate::adaptive::{AdaptiveConfig, Controller};
use crate::domain::Flow;
use crate::lagrangian::{Fiber, Mover};
use crate::{EngineError, PhaseTimers, Suspension};
use activefiber_grid::Grid;

/// How a step forms the flow's right side: fixed when the stepper is composed, from the
/// components of the scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ForcePath {
    /// Nothing drives a flow: no flow solve.
    NoFlow,
    /// A periodic active suspension with σ_b = 0: the active force's spectra, formed by the last
    /// Q solve, are carried to the next step, which transforms only the fiber's force.
    CarriedSpectra,
    /// The constraint stress' fixed point around the flow solve (σ_b ≠ 0), started from the
    /// last u.
    FixedPoint,
    /// The force formed in real space each step (the active stress, masked by χ in the sphere,
    /// and the fiber's) and solved for.
    RealSpace,
}

impl ForcePath {
    fn choose(flow: Option<&Flow>, suspension: Option<&Suspension>) -> Self {
        match (flow, suspension) {
            (None, _) => ForcePath::NoFlow,
            (Some(_), Some(s)) if s.constraint.is_some() => ForcePath::FixedPoint,
            (Some(Flow::Periodic(_)), Some(s)) if s.params.sigma_a != 0.0 && s.inside().is_none() => ForcePath::CarriedSpectra,
            (Some(_), _) => ForcePath::RealSpace,
        }
    }
}

/// One scene's time stepper, built from the components the scene uses.
pub struct Stepper {
    grid: Grid,
    dt: f64,
    step: u64,
    time: f64,
    suspension: Option<Suspension>,
    flow: Option<Flow>,
    fiber: Option<Fiber>,
    tracers: Option<Mover>,
    force_path: ForcePath,
    force: Vec<f64>,
    u: Vec<f64>,
    timers: PhaseTimers,
    projected: u64,
    /// Stokes solves of the constraint stress' fixed point since the last take.
    flow_iterations: u64,
    /// The adaptive step's controller (`None`: every step is `dt`).
    adaptive: Option<Controller>,
}

/// What the adaptive step did since the last [`Stepper::take_adaptive`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveReport {
    /// The Δt the next substep will try.
    pub dt: f64,
    /// The smallest Δt of an accepted substep (`inf` when none was taken).
    pub dt_min: f64,
    pub accepted: u64,
    pub rejected: u64,
    /// Substeps accepted at the smallest step although a control exceeded its tolerance.
    pub forced: u64,
}

impl Stepper {
    /// Compose a stepper. `flow` may be `None` only when nothing drives a flow.
    pub fn new(grid: Grid, dt: f64, suspension: Option<Suspension>, flow: Option<Flow>, fiber: Option<Fiber>, tracers: Option<Mover>) -> Result<Self, EngineError> {
        check_dt(dt)?;
        let drives = fiber.is_some() || suspension.as_ref().is_some_and(|s| s.params.drives_flow());
        if drives && flow.is_none() {
            return Err(EngineError::Conflict("a scene with a fiber or an active suspension needs a flow solver"));
        }
        if fiber.is_some() && suspension.as_ref().is_some_and(|s| s.t_imposed) {
            return Err(EngineError::Conflict("an imposed tangent field replaces the fiber's: a scene has one or the other"));
        }
        let size = grid.size();
        let force_path = ForcePath::choose(flow.as_ref(), suspension.as_ref());
        let mut st = Stepper { grid, dt, step: 0, time: 0.0, suspension, flow, fiber, tracers, force_path, force: vec![0.0; 3 * size], u: vec![0.0; 3 * size], timers: PhaseTimers::default(), projected: 0, flow_iterations: 0, adaptive: None };
        st.form_active_force()?;
        st.refresh()?;
        Ok(st)
    }

    /// Step adaptively from now on ([`crate::adaptive`]): `dt` becomes the largest step Δt_max
    /// of the ladder. The sphere's Q solver must hold one solver per level.
    pub fn use_adaptive(&mut self, cfg: AdaptiveConfig) -> Result<(), EngineError> {
        let ctl = Controller::new(cfg, self.dt)?;
        if let Some(s) = self.suspension.as_mut() {
            let ladder: Vec<f64> = (0..cfg.levels).map(|l| s.params.d_t * cfg.dt(self.dt, l)).collect();
            s.solver.use_ladder(&ladder)?;
        }
        self.adaptive = Some(ctl);
        Ok(())
    }

    /// What the adaptive step did since the last call, and reset; `None` for a fixed step.
    pub fn take_adaptive(&mut self) -> Option<AdaptiveReport> {
        self.adaptive.as_mut().map(|c| {
            let report = AdaptiveReport { dt: c.dt(), dt_min: c.dt_min_used, accepted: c.accepted, rejected: c.rejected, forced: c.forced };
            (c.accepted, c.rejected, c.forced, c.dt_min_used) = (0, 0, 0, f64::INFINITY);
            report
        })
    }

    /// Recompute what diagnostics report about the current state (the fiber's energy).
    pub fn refresh(&mut self) -> Result<(), EngineError> {
        if let Some(f) = self.fiber.as_mut() {
            let q = self.suspension.as_ref().map(|s| s.q.as_slice());
            f.evaluate(q).map_err(|e| self.at_step(e, self.step))?;
        }
        Ok(())
    }

    /// A fiber segment collapsing is the fiber blowing up: report it as such, at `step`; a flow
    /// fixed point that did not converge is reported at `step`.
    fn at_step(&self, e: EngineError, step: u64) -> EngineError {
        match e {
            EngineError::Fiber(f) if f.is_numerical() => EngineError::Blowup { step, time: step as f64 * self.dt, field: "fiber" },
            EngineError::NotConverged { iterations, change, .. } => EngineError::NotConverged { step, iterations, change },
            other => other,
        }
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }
    pub fn step_index(&self) -> u64 {
        self.step
    }
    pub fn time(&self) -> f64 {
        self.time
    }
    /// The time step; with an adaptive step the largest, Δt_max, of which `step` counts.
    pub fn dt(&self) -> f64 {
        self.dt
    }
    pub fn suspension(&self) -> Option<&Suspension> {
        self.suspension.as_ref()
    }
    pub fn q(&self) -> Option<&[f64]> {
        self.suspension.as_ref().map(|s| s.q.as_slice())
    }
    pub fn fiber(&self) -> Option<&Fiber> {
        self.fiber.as_ref()
    }
    pub fn fiber_points(&self) -> Option<&[f64]> {
        self.fiber.as_ref().map(|f| f.mover.x.as_slice())
    }
    pub fn tracer_points(&self) -> Option<&[f64]> {
        self.tracers.as_ref().map(|t| t.x.as_slice())
    }
    /// Cells whose centre is inside the fluid, or `None` in a periodic box.
    pub fn inside(&self) -> Option<&[bool]> {
        self.suspension.as_ref().and_then(Suspension::inside)
    }
    /// The face velocity of the last step (3 n³).
    pub fn velocity(&self) -> &[f64] {
        &self.u
    }
    /// Closure projections since the last call, and reset.
    pub fn take_projected(&mut self) -> u64 {
        std::mem::take(&mut self.projected)
    }
    /// Stokes solves of the constraint stress' fixed point since the last call, and reset;
    /// `None` in a scene without the constraint stress (σ_b = 0).
    pub fn take_flow_iterations(&mut self) -> Option<u64> {
        let used = self.suspension.as_ref().is_some_and(|s| s.constraint.is_some());
        let n = std::mem::take(&mut self.flow_iterations);
        used.then_some(n)
    }
    pub fn take_timings(&mut self) -> Vec<(&'static str, f64)> {
        self.timers.take()
    }

    /// Advance `steps` steps (of Δt_max with an adaptive step); stops at the first non-finite
    /// field, naming it.
    pub fn run(&mut self, steps: u64) -> Result<(), EngineError> {
        for _ in 0..steps {
            let next = self.step + 1;
            match self.adaptive.take() {
                None => self.advance(self.dt).map_err(|e| self.at_step(e, next))?,
                Some(mut ctl) => {
                    let done = self.advance_adaptive(&mut ctl);
                    self.adaptive = Some(ctl);
                    done.map_err(|e| self.at_step(e, next))?;
                }
            }
            self.step = next;
            self.time = next as f64 * self.dt;
        }
        Ok(())
    }
}

/// The time step must be positive and finite.
pub(crate) fn check_dt(dt: f64) -> Result<(), EngineError> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(EngineError::Parameter { name: "dt", value: dt.to_string(), allowed: "a positive finite time step" })
    }
}
