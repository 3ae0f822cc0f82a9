//! The local self-mobility of the implicit fiber step, fitted to the kernel's measured line
//! mobility (docs/fiber.md, "Time schemes").
//!
//! A straight line of points along x through a periodic box of side 32 h carries the point
//! forces `F_p = cos(k x_p) e_x`; the Stokes response interpolated back and projected on the
//! same mode is the mobility `M_k` of that Fourier mode, and `μ(k) = Δs M_k` the line mobility
//! (independent of `Δs` for `Δs ≤ h`: measured at h/2 and h). For bkp6 it falls from 0.173 at
//! `kh = 0.2` to 0.0229 at 0.79 and 0.0015 at 1.57 (the kernel filters short modes). The
//! Lorentzian `a/(1 + ℓ²k²)` through the modes `kh = 2π/32` and `6π/32` (the two ends of the
//! band where `k² μ(k)`, the stretching stiffness times mobility, peaks) is within 16% of
//! `μ(k)` on `0.2 ≤ kh ≤ 0.8` and above it at shorter waves, so those relax over a few steps
//! instead of one, which is stable.
//!
//! Strands of a packed fiber within a kernel width of each other move together, which raises
//! the mobility of the stiff modes above the straight line's; [`PACKING_MARGIN`] scales the
//! model so that the step stays stable there.

use crate::EngineError;
use activefiber_fiber::LocalMobility;
use activefiber_grid::{Grid, StokesSolver};
use activefiber_ib::{Kernel, Placement, Spreader};

/// Cells per side of the measurement box, and the box modes the fit goes through.
const BOX: usize = 32;
const MODES: [usize; 2] = [1, 3];

/// Factor on the straight line's mobility: the implicit step is stable while the true mobility
/// of a mode stays below twice the model's, so 2 covers strands packed up to about four times
/// the line's mobility (docs/fiber.md gives the measured thresholds).
pub const PACKING_MARGIN: f64 = 2.0;

/// The line mobility `μ(k)` of the kernel at the two fit modes, in a box with `h = 1`.
pub fn line_mobility(kernel: &'static dyn Kernel) -> Result<[(f64, f64); 2], EngineError> {
    let grid = Grid::new(BOX, BOX as f64)?;
    let ds = 0.5;
    let count = (BOX as f64 / ds) as usize;
    // an off-lattice line, so no symmetry of the grid helps the fit
    let x: Vec<f64> = (0..count).flat_map(|p| [p as f64 * ds + 0.3 - 0.5 * BOX as f64, 0.37, -0.21]).collect();
    let mut spreader = Spreader::new(grid, kernel, Placement::Faces);
    spreader.set_points(&x)?;
    let mut stokes = StokesSolver::new(grid);
    let (mut force, mut u) = (vec![0.0; 3 * grid.size()], vec![0.0; 3 * grid.size()]);
    let mut v = vec![0.0; x.len()];
    let mut out = [(0.0, 0.0); 2];
    for (slot, &j) in out.iter_mut().zip(&MODES) {
        let k = std::f64::consts::TAU * j as f64 / BOX as f64;
        let f: Vec<f64> = x.chunks_exact(3).flat_map(|p| [(k * p[0]).cos(), 0.0, 0.0]).collect();
        force.fill(0.0);
        spreader.spread(&f, 3, None, &mut force)?;
        stokes.solve(&force, &mut u, None)?;
        spreader.interpolate(&u, 3, &mut v)?;
        let (vf, ff): (f64, f64) = f.iter().zip(&v).step_by(3).fold((0.0, 0.0), |(a, b), (fi, vi)| (a + fi * vi, b + fi * fi));
        *slot = (k, ds * vf / ff);
    }
    Ok(out)
}

/// The implicit step's local mobility for grid spacing `h`: the Lorentzian through the two
/// measured modes, times [`PACKING_MARGIN`].
pub fn local_mobility(kernel: &'static dyn Kernel, h: f64) -> Result<LocalMobility, EngineError> {
    let [(k1, mu1), (k2, mu2)] = line_mobility(kernel)?;
    let r = mu1 / mu2;
    let denominator = k2 * k2 - r * k1 * k1;
    if !(r > 1.0 && denominator > 0.0) {
        return Err(EngineError::Parameter { name: "kernel", value: kernel.name().to_string(), allowed: "a kernel whose line mobility decays no faster than a Lorentzian between kh = 0.2 and 0.6" });
    }
    let ell2 = (r - 1.0) / denominator;
    let a = mu1 * (1.0 + k1 * k1 * ell2);
    Ok(LocalMobility { a: PACKING_MARGIN * a, ell: ell2.sqrt() * h })
}
