//! The state a step carries besides Q, the fibers and the tracers, and the exact restore of a
//! checkpoint: a resumed run is bitwise equal to an uninterrupted one.
//!
//! What is carried follows from the force path chosen when the stepper is composed
//! ([`ForcePath`]): the periodic active force spectra (formed by the last Q solve), or with the
//! constraint stress the last face velocity (the fixed point's start); with a multistep fiber
//! scheme (`sbdf2`) its history; with an adaptive step also the controller's level and calm
//! count. Each piece has a name of [`CARRIED_STATE`], and a
//! checkpoint stores each as its own dataset.

use super::{ForcePath, Stepper};
use crate::domain::Flow;
use crate::EngineError;
use activefiber_grid::Complex;

/// The names of the pieces of state a step may carry, in the order
/// [`Stepper::carried_state`] lists them.
pub const CARRIED_STATE: [&str; 4] = [ACTIVE_FORCE_SPECTRA, VELOCITY, FIBER_HISTORY, ADAPTIVE_STEP];
const ACTIVE_FORCE_SPECTRA: &str = "active_force_spectra";
const VELOCITY: &str = "velocity";
const FIBER_HISTORY: &str = "fiber_history";
const ADAPTIVE_STEP: &str = "adaptive_step";

impl Stepper {
    /// The name of the physics' carried piece, if the force path carries one.
    fn physics_carried_name(&self) -> Option<&'static str> {
        match self.force_path {
            ForcePath::CarriedSpectra => Some(ACTIVE_FORCE_SPECTRA),
            ForcePath::FixedPoint => Some(VELOCITY),
            ForcePath::NoFlow | ForcePath::RealSpace => None,
        }
    }

    /// The name of the fiber scheme's history piece, if the scheme carries one.
    fn fiber_history_name(&self) -> Option<&'static str> {
        self.fiber.as_ref().filter(|f| f.history_len() > 0).map(|_| FIBER_HISTORY)
    }

    /// The pieces of carried state this scene has, by name ([`CARRIED_STATE`]): the active force
    /// spectra as `(re, im)` pairs of the three components in turn, or the last face velocity;
    /// the fiber scheme's history ([`crate::Fiber::history_into`]); then, with an adaptive step,
    /// the controller's `[level, calm]`. Empty when the scene carries nothing.
    pub fn carried_state(&self) -> Vec<(&'static str, Vec<f64>)> {
        let mut out = Vec::new();
        if let Some(name) = self.physics_carried_name() {
            let mut values = Vec::new();
            self.physics_carried_into(&mut values);
            out.push((name, values));
        }
        if let (Some(name), Some(f)) = (self.fiber_history_name(), &self.fiber) {
            let mut values = Vec::new();
            f.history_into(&mut values);
            out.push((name, values));
        }
        if let Some(c) = &self.adaptive {
            out.push((ADAPTIVE_STEP, c.state().to_vec()));
        }
        out
    }

    /// The physics' carried piece into `out`, replacing its values (no allocation once `out`
    /// has the capacity).
    pub(super) fn physics_carried_into(&self, out: &mut Vec<f64>) {
        out.clear();
        match (&self.flow, self.force_path) {
            (Some(Flow::Periodic(s)), ForcePath::CarriedSpectra) => out.extend(s.force_spectra().iter().flat_map(|c| c.iter().flat_map(|z| [z.re, z.im]))),
            (_, ForcePath::FixedPoint) => out.extend_from_slice(&self.u),
            _ => {}
        }
    }

    /// Restore the physics' carried piece from `c` ([`Stepper::physics_carried_into`] of the same
    /// moment), or form it from Q when `None`.
    pub(super) fn restore_physics_carried(&mut self, c: Option<&[f64]>) -> Result<(), EngineError> {
        let Some(c) = c else { return self.form_active_force() };
        match (self.flow.as_mut(), self.force_path) {
            (_, ForcePath::FixedPoint) => self.u.copy_from_slice(c),
            (Some(Flow::Periodic(stokes)), ForcePath::CarriedSpectra) => {
                let mut values = c.chunks_exact(2);
                for comp in stokes.force_spectra_mut() {
                    for (z, v) in comp.iter_mut().zip(&mut values) {
                        *z = Complex::new(v[0], v[1]);
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// Length of the physics' carried piece.
    fn physics_carried_len(&self) -> usize {
        match (&self.flow, self.force_path) {
            (Some(Flow::Periodic(s)), ForcePath::CarriedSpectra) => 2 * s.force_spectra().iter().map(Vec::len).sum::<usize>(),
            (_, ForcePath::FixedPoint) => self.u.len(),
            _ => 0,
        }
    }

    /// Form the active force spectra from the current Q, in a scene that carries them.
    pub(super) fn form_active_force(&mut self) -> Result<(), EngineError> {
        if self.force_path != ForcePath::CarriedSpectra {
            return Ok(());
        }
        let (Some(s), Some(Flow::Periodic(stokes))) = (self.suspension.as_ref(), self.flow.as_mut()) else { return Ok(()) };
        super::step::active_force(&self.grid, &s.q, s.params.sigma_a, &mut self.force);
        stokes.transform_force(&self.force)?;
        Ok(())
    }

    /// Restore an exact state (from a checkpoint): arrays must match the scene's sizes.
    /// `carried` is [`Stepper::carried_state`] of the same moment, every piece by its name;
    /// without it (a checkpoint of a version that carried nothing) the physics' piece is formed
    /// from Q, equal to round-off, and an adaptive step restarts at its largest step.
    pub fn set_state(&mut self, step: u64, time: f64, q: Option<&[f64]>, fiber: Option<&[f64]>, tracers: Option<&[f64]>, carried: Option<&[(&str, &[f64])]>) -> Result<(), EngineError> {
        fn check(name: &'static str, dst: &[f64], src: Option<&[f64]>) -> Result<(), EngineError> {
            match src {
                Some(src) if src.len() != dst.len() => Err(EngineError::Length { name, got: src.len(), expected: dst.len(), what: "the size of this scene's state" }),
                _ => Ok(()),
            }
        }
        // every check before anything is changed
        let history_len = self.fiber.as_ref().map_or(0, |f| f.history_len());
        let (physics, history, control) = match carried {
            None => (None, None, None),
            Some(pieces) => (
                self.carried_piece(pieces, self.physics_carried_name(), self.physics_carried_len())?,
                self.carried_piece(pieces, self.fiber_history_name(), history_len)?,
                self.carried_piece(pieces, self.adaptive.as_ref().map(|_| ADAPTIVE_STEP), 2)?,
            ),
        };
        let carried_here = [self.physics_carried_name(), self.fiber_history_name(), self.adaptive.as_ref().map(|_| ADAPTIVE_STEP)];
        if let Some((name, _)) = carried.into_iter().flatten().find(|(name, _)| !carried_here.contains(&Some(*name))) {
            return Err(EngineError::Parameter { name: "carried", value: format!("a piece named {name:?}"), allowed: "only the pieces this scene carries (Stepper::carried_state)" });
        }
        if let Some(s) = &self.suspension {
            check("Q", &s.q, q)?;
        }
        if let Some(f) = &self.fiber {
            check("fiber", &f.mover.x, fiber)?;
        }
        if let Some(t) = &self.tracers {
            check("tracers", &t.x, tracers)?;
        }
        if let Some(ctl) = self.adaptive.as_mut() {
            match control {
                Some(c) => ctl.set_state(c)?,
                None => (ctl.level, ctl.calm) = (0, 0),
            }
        }
        if let (Some(s), Some(q)) = (self.suspension.as_mut(), q) {
            s.q.copy_from_slice(q);
        }
        if let (Some(f), Some(x)) = (self.fiber.as_mut(), fiber) {
            f.mover.x.copy_from_slice(x);
        }
        if let (Some(t), Some(x)) = (self.tracers.as_mut(), tracers) {
            t.x.copy_from_slice(x);
        }
        self.step = step;
        self.time = time;
        if let Some(f) = self.fiber.as_mut() {
            // without a history the scheme restarts with its first-order step
            f.set_history(history)?;
        }
        self.restore_physics_carried(physics)?;
        self.refresh()
    }

    /// The piece `name` of `pieces` with `len` values, when this scene carries it (`name` is
    /// `Some`); an error when it is missing or of another length.
    fn carried_piece<'a>(&self, pieces: &[(&str, &'a [f64])], name: Option<&'static str>, len: usize) -> Result<Option<&'a [f64]>, EngineError> {
        let Some(name) = name else { return Ok(None) };
        let found = pieces.iter().find(|(n, _)| *n == name).map(|(_, v)| *v);
        match found {
            Some(v) if v.len() == len => Ok(Some(v)),
            Some(v) => Err(EngineError::Length { name, got: v.len(), expected: len, what: "this scene's carried state" }),
            None => Err(EngineError::Parameter { name: "carried", value: format!("no piece named {name:?}"), allowed: "every piece this scene carries (Stepper::carried_state)" }),
        }
    }
}
