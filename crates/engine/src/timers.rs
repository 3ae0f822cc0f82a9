//! Wall-clock time per phase of the step, accumulated until read.

use std::time::Instant;

/// The phases reported in every output frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    Transforms,
    Closure,
    Spreading,
    Constrained,
    Fiber,
    Pointwise,
}

impl Phase {
    pub const ALL: [Phase; 6] = [Phase::Transforms, Phase::Closure, Phase::Spreading, Phase::Constrained, Phase::Fiber, Phase::Pointwise];

    pub fn name(self) -> &'static str {
        match self {
            Phase::Transforms => "transforms",
            Phase::Closure => "closure",
            Phase::Spreading => "spreading",
            Phase::Constrained => "constrained",
            Phase::Fiber => "fiber",
            Phase::Pointwise => "pointwise",
        }
    }
}

#[derive(Clone, Debug, Default)]
pub struct PhaseTimers {
    seconds: [f64; 6],
}

impl PhaseTimers {
    /// Run `f`, charging its wall time to `phase`.
    #[inline]
    pub fn time<T>(&mut self, phase: Phase, f: impl FnOnce() -> T) -> T {
        let t = Instant::now();
        let out = f();
        self.seconds[phase as usize] += t.elapsed().as_secs_f64();
        out
    }

    /// Seconds per phase since the last call, and reset.
    pub fn take(&mut self) -> Vec<(&'static str, f64)> {
        let out = Phase::ALL.iter().map(|p| (p.name(), self.seconds[*p as usize])).collect();
        self.seconds = [0.0; 6];
        out
    }
}
