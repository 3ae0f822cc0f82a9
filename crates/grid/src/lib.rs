//! Periodic MAC grid for activefiber: the box, second-order finite-difference operators, and FFT
//! solvers (Stokes, screened Poisson) whose Fourier symbols are those of the same differences.
//!
//! Owns: cell/face geometry, the discrete operators of the model, and periodic linear solves.
//! Must not know about kernels, markers, fibers or closures (those live in `ib`, `fiber`,
//! `closure`), nor about Python.
//!
//! Layout: a scalar field is `n³` doubles in C order `[x][y][z]`; a face vector field is
//! `(3, n, n, n)` with component `d` on the faces normal to axis `d`; a symmetric tensor field is
//! `(6, n, n, n)` in the order of [`SYM_COMPONENTS`].

mod error;
mod fft;
mod helmholtz;
mod mesh;
pub mod operators;
mod stokes;
mod symbols;

pub use error::GridError;
pub use fft::Fft3;
pub use helmholtz::HelmholtzSolver;
pub use mesh::{Grid, NodeKind, SYM_COMPONENTS};
pub use stokes::StokesSolver;
pub use symbols::Symbols;

/// Complex type used for spectra.
pub type Complex = rustfft::num_complex::Complex<f64>;
