//! The time step of activefiber (docs/model.md §2.5), composed from the components a scene uses.
//!
//! Owns: the order of operations of the first-order IMEX step, the pointwise right side of the
//! Q equation, the inert exterior of the sphere, per-phase timers and blow-up detection. Uses
//! the grid, ib, fiber, sphere and closure crates for everything numerical; must not know
//! about Python, files or scene TOML.
//!
//! A scene's components are chosen once when the [`Stepper`] is built; an absent component
//! (no fiber, no tracers, no suspension, no flow) costs nothing in the step.

mod adaptive;
mod assemble;
mod bingham;
mod constraint;
mod domain;
mod error;
mod lagrangian;
mod line_mobility;
mod qrhs;
mod stepper;
mod suspension;
mod timers;

pub use adaptive::{AdaptiveConfig, Controls, GROW_AFTER, GROW_BELOW, MAX_LEVELS};
pub use assemble::{BuiltFactor, DomainConfig, FiberConfig, StepConfig, SuspensionConfig};
pub use constraint::{FLOW_TOLERANCE, MAX_FLOW_ITERATIONS};
pub use domain::{anchoring, Flow, QSolver, SphereData};
pub use error::EngineError;
pub use activefiber_fiber::{Chains, FiberScheme};
pub use lagrangian::{Fiber, Mover, TangentField};
pub use line_mobility::{hasimoto_radius, hydrodynamic_radius, hydrodynamic_radius_on, line_mobility, local_mobility, self_mobilities, HASIMOTO, PACKING_MARGIN};
pub use qrhs::{q_rhs, SuspensionParams};
pub use stepper::{AdaptiveReport, Stepper, CARRIED_STATE, DIAGNOSTICS};
pub use suspension::{Closure, Suspension};
pub use timers::{Phase, PhaseTimers};
