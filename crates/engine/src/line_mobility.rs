//! What a kernel's regularized point force does in the grid's periodic Stokes solver, measured
//! once per kernel with the code's own solver: its hydrodynamic radius `r_h` (which sets the
//! fiber length from the volume fraction and the tangent field's prefactor `π r_h²`), and the
//! local self-mobility of the implicit fiber step, fitted to the line mobility (docs/fiber.md,
//! "Time schemes").
//!
//! `r_h`: a unit force at X is spread onto the faces, `-Δu + ∇q = S[F]`, `∇·u = 0` is solved in
//! a periodic box of 32 cells (h = 1) and the velocity interpolated back, `U = S*[u](X)`; the
//! self-mobility `F·U`, averaged over 8 sub-cell positions and 3 directions, is inverted for `a`
//! through Hasimoto's mobility of a sphere in a simple cubic array of period L (J. Fluid Mech. 5,
//! 317, 1959), `F·U = (1 - 2.837297 a/L + (4π/3)(a/L)³)/(6π a)`. The result is in grid
//! spacings: the box size drops out to 2e-4 (`crates/engine/tests/hydrodynamic_radius.rs`), so
//! one value serves every grid and both uses.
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
use std::sync::Mutex;

/// Cells per side of the measurement box, and the box modes the fit goes through.
const BOX: usize = 32;
const MODES: [usize; 2] = [1, 3];

/// Factor on the straight line's mobility: the implicit step is stable while the true mobility
/// of a mode stays below twice the model's, so 2 covers strands packed up to about four times
/// the line's mobility (docs/fiber.md gives the measured thresholds).
pub const PACKING_MARGIN: f64 = 2.0;

/// Hasimoto's coefficients for the simple cubic array (the second is 4π/3).
pub const HASIMOTO: [f64; 2] = [2.837297, 4.0 * std::f64::consts::PI / 3.0];

/// `a` with `(1 - c1 a/L + c3 (a/L)³) / (6π a) = mobility` ([`HASIMOTO`]), by Newton from the
/// free-space radius (the periodic terms are small at a/L < 0.05, so the iteration stays on
/// the smallest root).
pub fn hasimoto_radius(mobility: f64, length: f64) -> f64 {
    let [c1, c3] = HASIMOTO;
    // in x = a/L: f(x) = 6π μ L x - 1 + c1 x - c3 x³ = 0
    let k = 6.0 * std::f64::consts::PI * mobility * length;
    let mut x = 1.0 / k;
    for _ in 0..50 {
        let dx = (k * x - 1.0 + c1 * x - c3 * x.powi(3)) / (k + c1 - 3.0 * c3 * x * x);
        x -= dx;
        if dx.abs() < 1e-16 * x {
            break;
        }
    }
    x * length
}

/// Sub-cell positions (in cells) of the self-mobility samples: a cell corner, then seven fixed
/// pseudo-random offsets.
const RADIUS_SAMPLES: usize = 8;

/// The self-mobilities `F·U` of a unit force at [`RADIUS_SAMPLES`] positions, each with the
/// force along x, y and z in turn, on an `n³` grid with h = 1.
pub fn self_mobilities(kernel: &'static dyn Kernel, n: usize) -> Result<Vec<f64>, EngineError> {
    let grid = Grid::new(n, n as f64)?;
    let mut spreader = Spreader::new(grid, kernel, Placement::Faces);
    let mut stokes = StokesSolver::new(grid);
    let (mut f, mut u, mut v) = (vec![0.0; 3 * grid.size()], vec![0.0; 3 * grid.size()], [0.0; 3]);
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut rnd = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut out = Vec::with_capacity(3 * RADIUS_SAMPLES);
    for s in 0..RADIUS_SAMPLES {
        let offset: [f64; 3] = if s == 0 { [0.0; 3] } else { [rnd(), rnd(), rnd()] };
        let x = offset.map(|o| (o + 3.0) * grid.h() - 0.5 * grid.length());
        spreader.set_points(&x)?;
        for d in 0..3 {
            let mut force = [0.0; 3];
            force[d] = 1.0;
            f.fill(0.0);
            spreader.spread(&force, 3, None, &mut f)?;
            stokes.solve(&f, &mut u, None)?;
            spreader.interpolate(&u, 3, &mut v)?;
            out.push(v[d]);
        }
    }
    Ok(out)
}

/// The kernel's hydrodynamic radius in grid spacings, measured on `n³` cells (32 for the
/// scene's value).
pub fn hydrodynamic_radius_on(kernel: &'static dyn Kernel, n: usize) -> Result<f64, EngineError> {
    let m = self_mobilities(kernel, n)?;
    Ok(hasimoto_radius(m.iter().sum::<f64>() / m.len() as f64, n as f64))
}

/// The kernel's hydrodynamic radius `r_h / h`, measured once per kernel on 32³ cells and
/// kept: the one value the fiber length and the tangent field use.
pub fn hydrodynamic_radius(kernel: &'static dyn Kernel) -> Result<f64, EngineError> {
    static MEASURED: Mutex<Vec<(&'static str, f64)>> = Mutex::new(Vec::new());
    let mut known = MEASURED.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(&(_, r)) = known.iter().find(|(name, _)| *name == kernel.name()) {
        return Ok(r);
    }
    let r = hydrodynamic_radius_on(kernel, BOX)?;
    known.push((kernel.name(), r));
    Ok(r)
}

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
