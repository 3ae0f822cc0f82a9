//! The hydrodynamic radius of one regularized point force on the MAC grid, measured here from the
//! grid's periodic Stokes solver and this crate's spreading and interpolation, with the periodic
//! correction written out in this file (not `activefiber.ib.hydrodynamic_radius`).
//!
//! A unit force F at X is spread onto the faces, `-Δu + ∇q = S[F]`, `∇·u = 0` is solved in the
//! periodic box of side L (viscosity 1, mean force dropped) and the velocity interpolated back,
//! `U = S*[u](X)`. For a sphere of radius a in a simple cubic periodic array of period L,
//! Hasimoto (J. Fluid Mech. 5, 317, 1959) gives the mobility
//! `F·U = (1 - 2.837297 a/L + (4π/3) (a/L)³ + O((a/L)⁶)) / (6π a)`; r_h is the `a` that solves
//! it for the measured `F·U` (the smallest root). The published MAC-grid radii are 1.4685 h for
//! the 6-point kernel of Bao, Kaiser & Peskin and 1.255 h for Peskin's 4-point kernel (the values
//! docs/ib.md and `activefiber.fiber.BKP6_HYDRODYNAMIC_RADIUS` use).

use activefiber_grid::{Grid, StokesSolver};
use activefiber_ib::{kernel, Placement, Spreader};
use std::f64::consts::PI;

/// Hasimoto's coefficients for the simple cubic array (the second is 4π/3).
const HASIMOTO_1: f64 = 2.837297;
const HASIMOTO_3: f64 = 4.0 * PI / 3.0;

/// `a` with `(1 - c1 a/L + c3 (a/L)³) / (6π a) = mobility`, by Newton from the free-space radius
/// (the periodic terms are small at a/L < 0.05, so the iteration stays on the smallest root).
fn hasimoto_radius(mobility: f64, length: f64) -> f64 {
    // In x = a/L: f(x) = 6π μ L x - 1 + c1 x - c3 x³ = 0.
    let k = 6.0 * PI * mobility * length;
    let mut x = 1.0 / k;
    for _ in 0..50 {
        let f = k * x - 1.0 + HASIMOTO_1 * x - HASIMOTO_3 * x.powi(3);
        let df = k + HASIMOTO_1 - 3.0 * HASIMOTO_3 * x * x;
        let dx = f / df;
        x -= dx;
        if dx.abs() < 1e-16 * x {
            break;
        }
    }
    x * length
}

/// Self-mobilities `F·U` of a unit force at `samples` sub-cell positions (a fixed pseudo-random
/// set), each with the force along x, y and z in turn, on an n³ grid with h = 1.
fn self_mobilities(kernel_name: &str, n: usize, samples: usize) -> Vec<f64> {
    let grid = Grid::new(n, n as f64).unwrap();
    let k = kernel(kernel_name).unwrap();
    let mut spreader = Spreader::new(grid, k, Placement::Faces);
    let mut stokes = StokesSolver::new(grid);
    let (mut f, mut u, mut v) = (vec![0.0; 3 * grid.size()], vec![0.0; 3 * grid.size()], [0.0; 3]);
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut rnd = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut out = Vec::new();
    for s in 0..samples {
        // The first position is a cell corner (a node of every face grid in two of its axes).
        let offset: [f64; 3] = if s == 0 { [0.0; 3] } else { [rnd(), rnd(), rnd()] };
        let x = offset.map(|o| (o + 3.0) * grid.h() - 0.5 * grid.length());
        spreader.set_points(&x).unwrap();
        for d in 0..3 {
            let mut force = [0.0; 3];
            force[d] = 1.0;
            spreader.spread(&force, 3, None, &mut f).unwrap();
            stokes.solve(&f, &mut u, None).unwrap();
            spreader.interpolate(&u, 3, &mut v).unwrap();
            out.push(v[d]);
        }
    }
    out
}

#[test]
fn hydrodynamic_radius_from_the_periodic_point_force_mobility_matches_the_published_values() {
    for (name, published) in [("bkp6", 1.4685), ("peskin4", 1.255)] {
        let mut radii = Vec::new();
        for n in [32, 64] {
            let m = self_mobilities(name, n, 8);
            let mean = m.iter().sum::<f64>() / m.len() as f64;
            let spread = m.iter().fold(0.0f64, |a, v| a.max((v - mean).abs())) / mean;
            let a = hasimoto_radius(mean, n as f64);
            eprintln!("{name}, n = {n}: r_h/h = {a:.5} (published {published}, rel. diff {:+.2e}); self-mobility varies by {spread:.1e} over {} samples", a / published - 1.0, m.len());
            // Published value (see the module doc), to 1e-3. Measured here: bkp6 1.46852 (n = 32)
            // and 1.46854 (n = 64), peskin4 1.25480 and 1.25482, at most 1.6e-4 off (the
            // published values have 4-5 digits; the 24-sample mean of peskin4's self-mobility,
            // which varies by 5e-3 with position, is uncertain to ~1e-3). An error of 1% in the
            // periodic correction (2.84 a/L is 13% of the mobility at n = 32) moves r_h by 1.3e-3.
            assert!((a / published - 1.0).abs() < 1e-3, "{name}, n = {n}: r_h/h = {a}, published {published}");
            // The translational variance of one sample is small (published: ~2e-4 of the
            // self-mobility for bkp6 and ~6e-3 for peskin4 in the pair mobility).
            assert!(spread < if name == "bkp6" { 1e-3 } else { 2e-2 }, "{name}, n = {n}: self-mobility varies by {spread}");
            radii.push(a);
        }
        // The Hasimoto-corrected radius does not depend on the box: the 1/L term moves the
        // mobility by 6.5% between n = 32 and n = 64, yet the radii agree to 2e-5 (measured:
        // the sample positions are the same in both boxes). A 1% error in the 1/L coefficient
        // would separate them by 6.5e-4.
        assert!((radii[0] / radii[1] - 1.0).abs() < 2e-4, "{name}: r_h/h = {} at n = 32, {} at n = 64", radii[0], radii[1]);
    }
}

#[test]
fn hasimoto_inversion_recovers_a_radius() {
    // The exact Hasimoto mobility of a = 1.3 in a box of 20, from its formula, inverts to 1.3.
    let (a, ell): (f64, f64) = (1.3, 20.0);
    let x = a / ell;
    let mobility = (1.0 - HASIMOTO_1 * x + HASIMOTO_3 * x.powi(3)) / (6.0 * PI * a);
    assert!((hasimoto_radius(mobility, ell) - a).abs() < 1e-13);
}
