//! The spectrum-level entry points finish the same solve as the field-level ones.

use activefiber_grid::{Fft3, Grid, HelmholtzSolver, StokesSolver};

/// A rough deterministic field: a multiplicative hash of the index, in [-0.5, 0.5).
fn field(len: usize, seed: u64) -> Vec<f64> {
    (0..len as u64).map(|i| ((i * 7919 + seed * 104729) % 1013) as f64 / 1013.0 - 0.5).collect()
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn test_stokes_solve_spectral_matches_solve() {
    let grid = Grid::new(12, 2.0).unwrap();
    let size = grid.size();
    let f = field(3 * size, 7);
    let mut s = StokesSolver::new(grid);
    let (mut u, mut q) = (vec![0.0; 3 * size], vec![0.0; size]);
    s.solve(&f, &mut u, Some(&mut q)).unwrap();
    let mut fft = Fft3::new(12);
    for d in 0..3 {
        fft.forward(&f[d * size..(d + 1) * size], &mut s.force_spectra_mut()[d]);
    }
    let (mut u2, mut q2) = (vec![0.0; 3 * size], vec![0.0; size]);
    s.solve_spectral(&mut u2, Some(&mut q2)).unwrap();
    let scale = u.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    assert!(scale > 1e-3);
    assert!(max_diff(&u, &u2) < 1e-14 * scale.max(1.0), "u differs by {}", max_diff(&u, &u2));
    assert!(max_diff(&q, &q2) < 1e-13, "q differs by {}", max_diff(&q, &q2));
    assert!(s.solve_spectral(&mut u2[..size], None).is_err());
}

#[test]
fn test_helmholtz_solve_spectral_matches_solve() {
    let grid = Grid::new(10, 1.5).unwrap();
    let size = grid.size();
    let g = field(size, 3);
    let mut s = HelmholtzSolver::new(grid);
    let mut phi = vec![0.0; size];
    s.solve(&g, 0.02, &mut phi).unwrap();
    let mut fft = Fft3::new(10);
    fft.forward(&g, s.spectrum_mut());
    let mut phi2 = vec![0.0; size];
    s.solve_spectral(0.02, &mut phi2).unwrap();
    assert!(max_diff(&phi, &phi2) < 1e-15, "differs by {}", max_diff(&phi, &phi2));
    assert!(s.solve_spectral(-1.0, &mut phi2).is_err());
}
