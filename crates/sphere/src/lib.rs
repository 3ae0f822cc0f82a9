//! Spherical confinement (docs/model.md §2.6): markers on the sphere, the mobility matrices
//! `B* L⁻¹ B` of the Stokes and screened-Poisson operators, their Cholesky factors (faer) and
//! an on-disk cache of them, and the constrained solves through the Schur complement.
//!
//! Owns: marker geometry, dense SPD factorizations, the cache file format. Uses `grid` for the
//! periodic solves and `ib` for boundary spreading and interpolation; must not know about the
//! fiber, the closure or the time step.
//!
//! A separate crate from `ib` because it is a different concern with a heavy dependency (faer)
//! that the kernels do not need.

mod blocks;
mod cache;
mod constrained;
mod domain;
mod error;
pub mod interrupt;
mod markers;
mod mobility;
mod spd;
mod symmetric;

pub use blocks::{BlockFactor, BoundaryFactor};
pub use cache::{CacheKey, FactorCache};
use cache::Lookup;
use constrained::mobility_factor;
pub use constrained::{ConstrainedHelmholtz, ConstrainedStokes, FactorInfo};
pub use domain::{available_memory, DomainOptions, SphereDomain, DEFAULT_INSET_H, DEFAULT_SPACING_H, MAX_SPACING_H};
pub use error::SphereError;
pub use mobility::{form_with as form_mobility_with, Formation, Operator};
pub use markers::{MarkerSet, Markers};
pub use spd::SpdFactor;
