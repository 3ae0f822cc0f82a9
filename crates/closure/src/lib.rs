//! Bingham closure for activefiber: `S_B(Q):A` per grid point from fitted eigenframe moments.
//!
//! Owns: the robust 3x3 symmetric eigen-decomposition ([`eigen`]), the evaluator of the fitted
//! eigenframe fourth moments `S_iijj(μ1, μ2)` ([`table`], coefficients handed in by the caller,
//! normally read from `activefiber/data/bingham_closure.npz` by Python), projection of infeasible
//! Q onto the feasible set (counted), and the contraction in the eigenframe rotated back
//! ([`closure`]); the full 81-component tensor is formed only on request, never in the hot loop.
//! Must not know about solvers, fibers or Python; it takes only the grid's storage order of the
//! six components; it does not fit anything (the fit and its ground truth live in Python,
//! `activefiber.closure.fit`).
//!
//! Layouts ([`layout`]): the engine's fields are structure-of-arrays `(6, m)` (component-major,
//! e.g. `(6, n, n, n)` grid fields with `m = n³`, components in `activefiber_grid::SYM_COMPONENTS`
//! order); users' tensors are full `(m, 3, 3)`, copied a chunk at a time into a thread's
//! structure-of-arrays scratch and back ([`BinghamClosure::contract_tensors`]).

mod closure;
mod eigen;
mod error;
mod layout;
mod simd;
mod table;

pub use closure::BinghamClosure;
pub use eigen::{sym_eigen, Eigen};
pub use error::ClosureError;
pub use layout::SYMMETRY_TOLERANCE;
pub use table::MomentTable;
