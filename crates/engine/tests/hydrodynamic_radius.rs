//! The hydrodynamic radius of one regularized point force on the MAC grid, as the engine measures
//! it (`activefiber_engine::hydrodynamic_radius`) from the grid's periodic Stokes solver and the
//! ib crate's spreading and interpolation, against the published values.
//!
//! A unit force F at X is spread onto the faces, `-Δu + ∇q = S[F]`, `∇·u = 0` is solved in the
//! periodic box of side L (viscosity 1, mean force dropped) and the velocity interpolated back,
//! `U = S*[u](X)`. For a sphere of radius a in a simple cubic periodic array of period L,
//! Hasimoto (J. Fluid Mech. 5, 317, 1959) gives the mobility
//! `F·U = (1 - 2.837297 a/L + (4π/3) (a/L)³ + O((a/L)⁶)) / (6π a)`; r_h is the `a` that solves
//! it for the measured `F·U` (the smallest root). The published MAC-grid radii are 1.4685 h for
//! the 6-point kernel of Bao, Kaiser & Peskin and 1.255 h for Peskin's 4-point kernel (the values
//! docs/ib.md quotes).

use activefiber_engine::{hasimoto_radius, hydrodynamic_radius, self_mobilities, HASIMOTO};
use activefiber_ib::kernel;
use std::f64::consts::PI;

#[test]
fn hydrodynamic_radius_from_the_periodic_point_force_mobility_matches_the_published_values() {
    for (name, published) in [("bkp6", 1.4685), ("peskin4", 1.255)] {
        let mut radii = Vec::new();
        for n in [32, 64] {
            let m = self_mobilities(kernel(name).unwrap(), n).unwrap();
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
        // the scene's value is the one measured on 32 cells
        assert_eq!(hydrodynamic_radius(kernel(name).unwrap()).unwrap(), radii[0]);
    }
}

#[test]
fn hasimoto_inversion_recovers_a_radius() {
    // The exact Hasimoto mobility of a = 1.3 in a box of 20, from its formula, inverts to 1.3.
    let (a, ell): (f64, f64) = (1.3, 20.0);
    let x = a / ell;
    let mobility = (1.0 - HASIMOTO[0] * x + HASIMOTO[1] * x.powi(3)) / (6.0 * PI * a);
    assert!((hasimoto_radius(mobility, ell) - a).abs() < 1e-13);
}
