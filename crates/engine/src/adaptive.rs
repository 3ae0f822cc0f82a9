//! The adaptive time step (`time.adaptive`): steps of Δt_max / 2^level, each accepted or
//! rejected by three controls.
//!
//! Δt takes the values of a ladder Δt_max, Δt_max/2, …, Δt_max/2^(L−1) because the sphere's
//! Q solve `(I − κΔ)` with κ = D_T Δt has one dense factor per κ (formed once per level, then
//! cached on disk); a continuous Δt would form a factor per step. The stepper's step index
//! counts steps of Δt_max ("macro steps"), each made of substeps on the ladder, so frames,
//! checkpoints and `t = step · Δt_max` stay where a fixed-step run of Δt_max has them.
//!
//! After each substep the controller measures, on the state it produced:
//! - `cfl`: max |u| Δt / h, the advective Courant number of the explicit Q advection;
//! - `dstretch`: max over segments of the change of the stretch |X_{i+1} − X_i|/ds − 1, which
//!   grows first when the fiber's stiff stretching modes are under-resolved.
//!
//! There is no control on the change of Q itself: the implicit diffusion relaxes Q's stiff
//! modes (the boundary layer the wall's anchoring forms in the first steps) almost completely
//! in one step whatever Δt, so the change per step does not fall with Δt there and a bound on
//! it would reject every step (max |ΔQ| = 0.105–0.113 in the first step of the paper scene at
//! n = 32 for Δt from 0.0038 to 0.28, `benchmarks/results/adaptive_controls.md`).
//!
//! A substep whose largest ratio value / tolerance exceeds 1, or that produced a non-finite
//! field, is undone (the state is restored from a snapshot taken before it) and retried one
//! level down. At the smallest step a substep over a tolerance is accepted and counted
//! ([`crate::AdaptiveReport::forced`]): the paper scene's first step relaxes the initial
//! fiber's residual stretch by more than a tight tolerance at any Δt (at `max_dstretch` 1e-4,
//! 13 of the first step's 16 substeps at the smallest step, `benchmarks/results/adaptive_controls.md`),
//! and such a transient should not stop a run; a non-finite substep there stops it, naming the field. After [`GROW_AFTER`] accepted substeps in a row with every ratio below
//! [`GROW_BELOW`] the step moves one level up, when the time is a multiple of the larger step
//! (so a macro step ends exactly at its time). Both thresholds follow from the first-order
//! scheme: each ratio scales like Δt, so after a doubling a ratio below 0.4 stays below 0.8.

use crate::EngineError;

/// Accepted substeps in a row, all ratios below [`GROW_BELOW`], before Δt doubles.
pub const GROW_AFTER: u32 = 8;
/// Largest control ratio that lets Δt double.
pub const GROW_BELOW: f64 = 0.4;
/// Largest number of levels of the Δt ladder.
pub const MAX_LEVELS: usize = 8;

/// Tolerances of the adaptive step, and how many levels its ladder has.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveConfig {
    /// Levels of the ladder Δt_max / 2^level, level < `levels` (1..=[`MAX_LEVELS`]).
    pub levels: usize,
    /// Largest advective Courant number max |u| Δt / h.
    pub cfl: f64,
    /// Largest change of any segment's stretch in one step.
    pub max_dstretch: f64,
}

impl AdaptiveConfig {
    pub fn validate(&self) -> Result<(), EngineError> {
        if !(1..=MAX_LEVELS).contains(&self.levels) {
            return Err(EngineError::Parameter { name: "adaptive_levels", value: self.levels.to_string(), allowed: "an integer from 1 to 8" });
        }
        for (name, v) in [("cfl", self.cfl), ("max_dstretch", self.max_dstretch)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(EngineError::Parameter { name, value: v.to_string(), allowed: "a finite number > 0" });
            }
        }
        Ok(())
    }

    /// Δt of `level`.
    pub fn dt(&self, dt_max: f64, level: usize) -> f64 {
        dt_max / (1u64 << level) as f64
    }

    /// Substeps of the smallest level in one substep of `level`.
    pub(crate) fn ticks(&self, level: usize) -> u64 {
        1u64 << (self.levels - 1 - level)
    }
}

/// The measured controls of one substep.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Controls {
    pub cfl: f64,
    pub dstretch: f64,
}

impl Controls {
    /// The largest ratio of a control to its tolerance (NaN counts as the largest).
    pub fn ratio(&self, cfg: &AdaptiveConfig) -> f64 {
        let r = (self.cfl / cfg.cfl).max(self.dstretch / cfg.max_dstretch);
        if self.cfl.is_nan() || self.dstretch.is_nan() {
            f64::INFINITY
        } else {
            r
        }
    }
}

/// The controller's state between substeps, and its snapshot buffers (allocated once).
pub(crate) struct Controller {
    pub cfg: AdaptiveConfig,
    pub dt_max: f64,
    /// Current level of the ladder.
    pub level: usize,
    /// Accepted substeps in a row with every ratio below [`GROW_BELOW`].
    pub calm: u32,
    pub q: Vec<f64>,
    pub x: Vec<f64>,
    pub tracers: Vec<f64>,
    pub carried: Vec<f64>,
    /// The fiber scheme's history ([`crate::Fiber::history_into`]; empty for one-step schemes).
    pub fiber_history: Vec<f64>,
    /// Substeps accepted, rejected, and accepted over a tolerance at the smallest step since
    /// the last take.
    pub accepted: u64,
    pub rejected: u64,
    pub forced: u64,
    /// Smallest Δt used since the last take.
    pub dt_min_used: f64,
}

impl Controller {
    pub fn new(cfg: AdaptiveConfig, dt_max: f64) -> Result<Self, EngineError> {
        cfg.validate()?;
        Ok(Controller { cfg, dt_max, level: 0, calm: 0, q: Vec::new(), x: Vec::new(), tracers: Vec::new(), carried: Vec::new(), fiber_history: Vec::new(), accepted: 0, rejected: 0, forced: 0, dt_min_used: f64::INFINITY })
    }

    pub fn dt(&self) -> f64 {
        self.cfg.dt(self.dt_max, self.level)
    }

    /// Record an accepted substep with these controls at `tick` (in smallest substeps into the
    /// macro step, after the substep), and move up a level when it is calm enough and aligned.
    pub fn accept(&mut self, controls: &Controls, tick: u64) {
        self.accepted += 1;
        self.dt_min_used = self.dt_min_used.min(self.dt());
        let ratio = controls.ratio(&self.cfg);
        self.forced += (ratio > 1.0) as u64;
        self.calm = if ratio < GROW_BELOW { self.calm + 1 } else { 0 };
        if self.calm >= GROW_AFTER && self.level > 0 && tick.is_multiple_of(self.cfg.ticks(self.level - 1)) {
            self.level -= 1;
            self.calm = 0;
        }
    }

    /// Whether a level below the current one exists.
    pub fn can_reject(&self) -> bool {
        self.level + 1 < self.cfg.levels
    }

    /// Record a rejected substep: one level down (there must be one, [`Controller::can_reject`]).
    pub fn reject(&mut self) {
        assert!(self.can_reject(), "no level below the smallest step");
        self.rejected += 1;
        self.calm = 0;
        self.level += 1;
    }

    /// The controller's state a checkpoint needs (level, calm count) as two numbers.
    pub fn state(&self) -> [f64; 2] {
        [self.level as f64, self.calm as f64]
    }

    pub fn set_state(&mut self, s: &[f64]) -> Result<(), EngineError> {
        let level = s[0];
        if !(level >= 0.0 && level < self.cfg.levels as f64 && level.fract() == 0.0 && s[1] >= 0.0 && s[1].fract() == 0.0) {
            return Err(EngineError::Parameter { name: "carried", value: format!("{s:?}"), allowed: "the adaptive step's level (below adaptive_levels) and calm count of a checkpoint of this scene" });
        }
        self.level = level as usize;
        self.calm = s[1] as u32;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> AdaptiveConfig {
        AdaptiveConfig { levels: 3, cfl: 0.5, max_dstretch: 1e-3 }
    }

    #[test]
    fn the_ratio_is_the_control_furthest_over_its_tolerance() {
        assert_eq!(Controls { cfl: 0.25, dstretch: 2e-3 }.ratio(&cfg()), 2.0);
        assert_eq!(Controls { cfl: 0.75, dstretch: 1e-4 }.ratio(&cfg()), 1.5);
        assert_eq!(Controls { cfl: 0.1, dstretch: f64::NAN }.ratio(&cfg()), f64::INFINITY);
    }

    #[test]
    fn the_step_halves_on_rejection_and_doubles_only_when_calm_and_aligned() {
        let mut c = Controller::new(cfg(), 0.4).unwrap();
        c.reject();
        c.reject();
        assert_eq!(c.dt(), 0.1);
        assert!(!c.can_reject(), "no level below the last");
        c.accept(&Controls { cfl: 0.6, dstretch: 0.0 }, 0); // over the tolerance at the floor
        assert_eq!((c.forced, c.calm), (1, 0));
        let calm = Controls { cfl: 0.1, dstretch: 0.0 };
        // level 2 substeps are 1 tick; level 1 needs an even tick to start
        for tick in 2..GROW_AFTER as u64 + 1 {
            c.accept(&calm, tick);
            assert_eq!(c.level, 2);
        }
        c.accept(&calm, 11); // calm enough, but t is not a multiple of 2 ticks
        assert_eq!(c.level, 2);
        c.accept(&calm, 12);
        assert_eq!(c.level, 1);
        let busy = Controls { cfl: 0.3, dstretch: 0.0 }; // ratio 0.6: no growth
        for tick in 0..20 {
            c.accept(&busy, 2 * tick);
        }
        assert_eq!(c.level, 1);
        assert_eq!((c.accepted, c.forced), (30, 1));
    }

    #[test]
    fn tolerances_and_levels_are_validated() {
        assert!(AdaptiveConfig { levels: 0, ..cfg() }.validate().is_err());
        assert!(AdaptiveConfig { levels: 9, ..cfg() }.validate().is_err());
        assert!(AdaptiveConfig { cfl: 0.0, ..cfg() }.validate().is_err());
        assert!(AdaptiveConfig { max_dstretch: f64::NAN, ..cfg() }.validate().is_err());
        let mut c = Controller::new(cfg(), 1.0).unwrap();
        assert!(c.set_state(&[3.0, 0.0]).is_err());
        assert!(c.set_state(&[1.5, 0.0]).is_err());
        c.set_state(&[2.0, 5.0]).unwrap();
        assert_eq!((c.level, c.calm), (2, 5));
    }
}
