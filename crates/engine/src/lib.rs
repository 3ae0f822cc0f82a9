//! The time step of activefiber (DESIGN.md 2.5), composed from the components a scene uses.
//!
//! Owns: the order of operations of the first-order IMEX step, the pointwise right side of the
//! Q equation, per-phase timers and blow-up detection. Uses the grid, ib, fiber and closure
//! crates for everything numerical; must not know about Python, files or scenes' TOML.
//!
//! A scene's components are chosen once when the [`Stepper`] is built; an absent component
//! (no fiber, no tracers, no suspension) costs nothing in the step.

mod error;
mod qrhs;
mod stepper;
mod timers;

pub use error::EngineError;
pub use qrhs::{q_rhs, SuspensionParams};
pub use stepper::{Closure, FlowSolve, QSolve, Stepper};
pub use timers::{Phase, PhaseTimers};
