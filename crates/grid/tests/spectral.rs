//! The spectrum-level entry points against exact discrete answers, and the accumulated active
//! force against the real-space one.

use activefiber_grid::{operators, Complex, Fft3, Grid, HelmholtzSolver, NodeKind, StokesSolver};

/// A rough deterministic field: a multiplicative hash of the index, in [-0.5, 0.5).
fn field(len: usize, seed: u64) -> Vec<f64> {
    (0..len as u64).map(|i| ((i * 7919 + seed * 104729) % 1013) as f64 / 1013.0 - 0.5).collect()
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// The discrete Laplacian's symbol for wavenumber `k` on spacing `h`: `(4/h²) sin²(kh/2)`.
fn laplacian_symbol(k: f64, h: f64) -> f64 {
    4.0 / (h * h) * (0.5 * k * h).sin().powi(2)
}

/// The spectrum-level Stokes solve against the MAC grid's exact discrete answers: a
/// divergence-free shear force `f_x = sin(k y)` gives `u_x = f_x / λ(k)` and no pressure; a
/// discrete gradient force `f = G φ` gives no flow and the pressure `q = φ`.
#[test]
fn test_stokes_solve_spectral_gives_the_discrete_shear_and_gradient_responses() {
    let (n, length) = (12, 2.0);
    let grid = Grid::new(n, length).unwrap();
    let (size, h) = (grid.size(), grid.h());
    let (ky, kx) = (2.0 * std::f64::consts::PI * 3.0 / length, 2.0 * std::f64::consts::PI * 2.0 / length);
    let mut shear = vec![0.0; 3 * size];
    let mut gradient = vec![0.0; 3 * size];
    let (mut u_shear, mut phi) = (vec![0.0; 3 * size], vec![0.0; size]);
    let centre = |i: usize| (kx * grid.coord(NodeKind::Center, 0, i)).cos();
    for i in 0..n {
        for j in 0..n {
            for l in 0..n {
                let p = grid.idx(i, j, l);
                let y = grid.coord(NodeKind::Face(0), 1, j);
                shear[p] = (ky * y).sin();
                u_shear[p] = shear[p] / laplacian_symbol(ky, h);
                // face i of axis 0 lies between centres i - 1 and i
                gradient[p] = (centre(i) - centre((i + n - 1) % n)) / h;
                phi[p] = centre(i);
            }
        }
    }
    let mut s = StokesSolver::new(grid);
    let mut fft = Fft3::new(n);
    for (force, u_exact, q_exact) in [(&shear, u_shear.as_slice(), vec![0.0; size]), (&gradient, &vec![0.0; 3 * size][..], phi.clone())] {
        for d in 0..3 {
            fft.forward(&force[d * size..(d + 1) * size], &mut s.force_spectra_mut()[d]);
        }
        let (mut u, mut q) = (vec![0.0; 3 * size], vec![0.0; size]);
        s.solve_spectral(&mut u, Some(&mut q)).unwrap();
        assert!(max_diff(&u, u_exact) < 1e-12, "u differs by {}", max_diff(&u, u_exact));
        assert!(max_diff(&q, &q_exact) < 1e-12, "q differs by {}", max_diff(&q, &q_exact));
    }
    let mut short = vec![0.0; size];
    assert!(s.solve_spectral(&mut short, None).is_err());
}

/// The spectrum-level screened Poisson solve against its exact discrete answer:
/// `(I - κΔ_h) φ = cos(k x)` gives `φ = cos(k x) / (1 + κ λ(k))`.
#[test]
fn test_helmholtz_solve_spectral_gives_the_discrete_response_of_a_mode() {
    let (n, length, kappa) = (10, 1.5, 0.02);
    let grid = Grid::new(n, length).unwrap();
    let (size, h) = (grid.size(), grid.h());
    let k = 2.0 * std::f64::consts::PI * 2.0 / length;
    let mut g = vec![0.0; size];
    let mut exact = vec![0.0; size];
    for i in 0..n {
        for j in 0..n {
            for l in 0..n {
                let p = grid.idx(i, j, l);
                g[p] = (k * grid.coord(NodeKind::Center, 2, l)).cos();
                exact[p] = g[p] / (1.0 + kappa * laplacian_symbol(k, h));
            }
        }
    }
    let mut s = HelmholtzSolver::new(grid);
    let mut fft = Fft3::new(n);
    fft.forward(&g, s.spectrum_mut());
    let mut phi = vec![0.0; size];
    s.solve_spectral(kappa, &mut phi).unwrap();
    assert!(max_diff(&phi, &exact) < 1e-13, "differs by {}", max_diff(&phi, &exact));
    assert!(s.solve_spectral(-1.0, &mut phi).is_err());
}

/// The active force's spectrum accumulated component by component equals the transform of the
/// real-space tensor divergence: the two flows agree to round-off, with and without an extra
/// (fiber) force.
#[test]
fn test_accumulated_tensor_divergence_matches_the_real_space_force() {
    let n = 12;
    let grid = Grid::new(n, 2.0).unwrap();
    let size = grid.size();
    let q = field(6 * size, 5);
    let extra = field(3 * size, 11);
    let sigma = -1.7;
    let mut fft = Fft3::new(n);
    let mut spec = vec![Complex::default(); fft.spectrum_len()];
    let mut s = StokesSolver::new(grid);
    for with_extra in [false, true] {
        let mut force = vec![0.0; 3 * size];
        operators::tensor_divergence(&grid, &q, &mut force);
        for (f, e) in force.iter_mut().zip(&extra) {
            *f = sigma * *f + if with_extra { *e } else { 0.0 };
        }
        let mut u1 = vec![0.0; 3 * size];
        s.solve(&force, &mut u1, None).unwrap();
        s.clear_force_spectra();
        for c in 0..6 {
            fft.forward(&q[c * size..(c + 1) * size], &mut spec);
            s.add_tensor_divergence(c, &spec, sigma).unwrap();
        }
        let mut u2 = vec![0.0; 3 * size];
        if with_extra {
            s.solve_adding(&extra, &mut u2).unwrap();
        } else {
            s.solve_spectral(&mut u2, None).unwrap();
        }
        let scale = u1.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(scale > 1e-3);
        assert!(max_diff(&u1, &u2) < 1e-14 * scale.max(1.0), "extra {with_extra}: u differs by {}", max_diff(&u1, &u2));
    }
    assert!(s.add_tensor_divergence(6, &spec, 1.0).is_err());
    assert!(s.solve_adding(&extra[..size], &mut vec![0.0; 3 * size]).is_err());
}

/// `solve_visiting` returns the same solution as `solve` and shows each field's solution
/// spectrum divided by n³.
#[test]
fn test_helmholtz_visit_sees_the_solution_spectrum() {
    let n = 10;
    let grid = Grid::new(n, 1.5).unwrap();
    let size = grid.size();
    let g = field(2 * size, 9);
    let mut s = HelmholtzSolver::new(grid);
    let mut phi = vec![0.0; 2 * size];
    s.solve(&g, 0.03, &mut phi).unwrap();
    let mut seen = vec![Vec::new(); 2];
    let mut phi2 = vec![0.0; 2 * size];
    s.solve_visiting(&g, 0.03, &mut phi2, |c, spec| seen[c] = spec.to_vec()).unwrap();
    assert_eq!(phi, phi2);
    let mut fft = Fft3::new(n);
    let mut spec = vec![Complex::default(); fft.spectrum_len()];
    for c in 0..2 {
        fft.forward(&phi[c * size..(c + 1) * size], &mut spec);
        let err = spec.iter().zip(&seen[c]).map(|(a, b)| (a - b * size as f64).norm()).fold(0.0, f64::max);
        assert!(err < 1e-12, "field {c}: spectrum differs by {err}");
    }
}
