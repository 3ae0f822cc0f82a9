//! The adaptive step's loop ([`crate::adaptive`]): a step of Δt_max as substeps of the ladder,
//! each accepted, or undone exactly from a snapshot and retried one level down.

use super::Stepper;
use crate::adaptive::{Controller, Controls};
use crate::EngineError;
use rayon::prelude::*;

impl Stepper {
    /// One step of Δt_max as substeps of the ladder, each accepted or undone and retried one
    /// level down.
    pub(super) fn advance_adaptive(&mut self, ctl: &mut Controller) -> Result<(), EngineError> {
        let (total, tick_dt) = (ctl.cfg.ticks(0), ctl.cfg.dt(self.dt, ctl.cfg.levels - 1));
        let t0 = self.time;
        let mut tick = 0;
        while tick < total {
            let dt = ctl.dt();
            if let Some(s) = self.suspension.as_mut() {
                s.solver.set_level(ctl.level);
            }
            self.snapshot(ctl);
            let trial = self.advance(dt);
            let controls = match &trial {
                Ok(()) => self.controls(ctl, dt)?,
                Err(e) if e.is_numerical() => Controls { cfl: f64::INFINITY, dstretch: f64::INFINITY },
                Err(_) => return trial,
            };
            let accept = controls.ratio(&ctl.cfg) <= 1.0 || !ctl.can_reject();
            if accept {
                // at the smallest step a failed control is accepted (and counted), a failed
                // step is not: the run stops at its non-finite field
                trial?;
                tick += ctl.cfg.ticks(ctl.level);
                self.time = t0 + tick as f64 * tick_dt;
                ctl.accept(&controls, tick);
                continue;
            }
            ctl.reject();
            self.restore(ctl)?;
        }
        Ok(())
    }

    /// Copy the state a substep changes into the controller's buffers.
    fn snapshot(&self, ctl: &mut Controller) {
        if let Some(s) = &self.suspension {
            ctl.q.resize(s.q.len(), 0.0);
            parallel_copy(&mut ctl.q, &s.q);
        }
        if let Some(f) = &self.fiber {
            ctl.x.clone_from(&f.mover.x);
            ctl.fiber_history.clear();
            f.history_into(&mut ctl.fiber_history);
        }
        if let Some(t) = &self.tracers {
            ctl.tracers.clone_from(&t.x);
        }
        self.physics_carried_into(&mut ctl.carried);
    }

    /// Undo a substep: the state of the last [`Stepper::snapshot`].
    fn restore(&mut self, ctl: &Controller) -> Result<(), EngineError> {
        if let Some(s) = self.suspension.as_mut() {
            parallel_copy(&mut s.q, &ctl.q);
        }
        if let Some(f) = self.fiber.as_mut() {
            f.mover.x.copy_from_slice(&ctl.x);
            f.set_history(Some(&ctl.fiber_history))?;
        }
        if let Some(t) = self.tracers.as_mut() {
            t.x.copy_from_slice(&ctl.tracers);
        }
        self.restore_physics_carried(Some(&ctl.carried))
    }

    /// The adaptive controls of the substep of `dt` just taken from the snapshot's state.
    fn controls(&self, ctl: &Controller, dt: f64) -> Result<Controls, EngineError> {
        let mut c = Controls::default();
        if self.suspension.is_some() {
            let umax = self.u.par_chunks(1 << 14).map(|c| c.iter().fold(0.0f64, |a, v| a.max(v.abs()))).reduce(|| 0.0, f64::max);
            c.cfl = umax * dt / self.grid.h();
        }
        if let Some(f) = &self.fiber {
            c.dstretch = f.chains().max_stretch_change(&ctl.x, &f.mover.x, f.params.ds)?;
        }
        Ok(c)
    }
}

/// `dst = src` in chunks over the threads (Q is 6 n³ values: 12.6 MB at n = 64).
fn parallel_copy(dst: &mut [f64], src: &[f64]) {
    dst.par_chunks_mut(1 << 15).zip(src.par_chunks(1 << 15)).for_each(|(d, s)| d.copy_from_slice(s));
}
