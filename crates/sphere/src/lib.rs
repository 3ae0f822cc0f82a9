//! Spherical confinement (DESIGN.md 2.3): markers on the sphere, the mobility matrices
//! `B* L⁻¹ B` of the Stokes and screened-Poisson operators, their Cholesky factors (faer) and
//! an on-disk cache of them, and the constrained solves through the Schur complement.
//!
//! Owns: marker geometry, dense SPD factorizations, the cache file format. Uses `grid` for the
//! periodic solves and `ib` for boundary spreading and interpolation; must not know about the
//! fiber, the closure or the time step.
//!
//! A separate crate from `ib` (which DESIGN.md's sketch folds it into) because it is a
//! different concern with a heavy dependency (faer) that the kernels do not need.

mod cache;
mod constrained;
mod error;
mod markers;
mod mobility;
mod spd;

pub use cache::{default_dir, CacheKey, FactorCache, Lookup};
pub use constrained::{mobility_factor, ConstrainedHelmholtz, ConstrainedStokes, FactorInfo};
pub use error::SphereError;
pub use mobility::{form as form_mobility, Operator};
pub use markers::Markers;
pub use spd::SpdFactor;
