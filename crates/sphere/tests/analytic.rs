//! Constrained solves in the sphere against analytic interior solutions (docs/model.md §2.6,
//! docs/verification.md).

use activefiber_grid::{Grid, NodeKind};
use activefiber_ib::{kernel, Placement, Spreader};
use activefiber_sphere::{DomainOptions, SphereDomain};

/// The sphere of radius 1 with markers on it (no inset) at `spacing_h` grid spacings.
fn unit_sphere(grid: Grid, spacing_h: f64) -> SphereDomain {
    SphereDomain::new(grid, kernel("bkp6").unwrap(), DomainOptions { radius: 1.0, spacing_h, inset_h: 0.0, tikhonov: 0.0, cache_dir: None, ..Default::default() }).unwrap()
}

const OMEGA: [f64; 3] = [0.3, -0.5, 0.8];

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Max interior (r < 0.8) error of the no-slip rotating flow, and max slip at the markers.
fn rotating_flow(n: usize, length: f64, spacing_h: f64) -> (f64, f64, f64) {
    let grid = Grid::new(n, length).unwrap();
    let k = kernel("bkp6").unwrap();
    let sphere = unit_sphere(grid, spacing_h);
    let markers = sphere.markers();
    let (mut solver, _) = sphere.stokes_solver().unwrap();
    let size = grid.size();
    let mut f = vec![0.0; 3 * size];
    let mut exact = vec![0.0; 3 * size];
    let mut inside = vec![false; 3 * size];
    for d in 0..3 {
        let kind = NodeKind::Face(d);
        for i in 0..n {
            for j in 0..n {
                for l in 0..n {
                    let x = [grid.coord(kind, 0, i), grid.coord(kind, 1, j), grid.coord(kind, 2, l)];
                    let r2 = x.iter().map(|v| v * v).sum::<f64>();
                    let v = cross(OMEGA, x);
                    let p = d * size + grid.idx(i, j, l);
                    if r2 < 1.0 {
                        f[p] = 10.0 * v[d];
                        exact[p] = (1.0 - r2) * v[d];
                    }
                    inside[p] = r2 < 0.64;
                }
            }
        }
    }
    let mut u = vec![0.0; 3 * size];
    solver.solve(&f, &mut u);
    let umax = exact.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    let err = (0..3 * size).filter(|&p| inside[p]).map(|p| (u[p] - exact[p]).abs()).fold(0.0, f64::max) / umax;
    let mut sp = Spreader::new(grid, k, Placement::Faces);
    sp.set_points(&markers.points).unwrap();
    let mut at = vec![0.0; 3 * markers.len()];
    sp.interpolate(&u, 3, &mut at).unwrap();
    let slip = at.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    (err, slip, umax)
}

#[test]
fn test_no_slip_rotating_flow_interior_error_and_zero_slip_at_markers() {
    // Plain IB is first order near the wall: measured 15.5% at h = 0.0875 and 9.5% at h = 0.05
    // (r < 0.8, relative to max |u|), see benchmarks/results/sphere.md.
    let (e24, slip24, umax) = rotating_flow(24, 3.6, 1.5);
    let (e32, slip32, _) = rotating_flow(32, 2.8, 1.5);
    assert!(slip24 < 1e-10 * umax.max(1.0) && slip32 < 1e-10 * umax.max(1.0), "slip {slip24} {slip32}");
    assert!(e32 < 0.2, "interior error {e32}");
    let (h24, h32): (f64, f64) = (3.6 / 24.0, 2.8 / 32.0);
    let order = (e24 / e32).ln() / (h24 / h32).ln();
    assert!(order > 0.7, "error {e24} -> {e32}: observed order {order}");
}

fn phi(x: [f64; 3]) -> f64 {
    x[0].exp() * x[1].cos() + x[2] * x[2]
}

#[test]
fn test_dirichlet_helmholtz_interior_error_and_boundary_values() {
    let kappa = 0.01;
    let mut errs = Vec::new();
    for (n, length) in [(24usize, 3.6), (32, 2.8)] {
        let grid = Grid::new(n, length).unwrap();
        let k = kernel("bkp6").unwrap();
        let sphere = unit_sphere(grid, 1.5);
        let markers = sphere.markers();
        let (mut solver, info) = sphere.helmholtz_solver(kappa).unwrap();
        assert!(info.condition.is_finite());
        let size = grid.size();
        let mut g = vec![0.0; 2 * size];
        let mut exact = vec![f64::NAN; size];
        for i in 0..n {
            for j in 0..n {
                for l in 0..n {
                    let x = [grid.coord(NodeKind::Center, 0, i), grid.coord(NodeKind::Center, 1, j), grid.coord(NodeKind::Center, 2, l)];
                    let r2 = x.iter().map(|v| v * v).sum::<f64>();
                    let p = grid.idx(i, j, l);
                    // Δφ = 2 inside; outside, the boundary values extended radially (as the
                    // engine extends Q outside the sphere); the second field is -φ with -b.
                    g[p] = if r2 < 1.0 {
                        phi(x) - 2.0 * kappa
                    } else {
                        let r = r2.sqrt();
                        phi([x[0] / r, x[1] / r, x[2] / r])
                    };
                    g[size + p] = -g[p];
                    if r2 < 0.64 {
                        exact[p] = phi(x);
                    }
                }
            }
        }
        let mut b = vec![0.0; 2 * markers.len()];
        for m in 0..markers.len() {
            let x = [markers.points[3 * m], markers.points[3 * m + 1], markers.points[3 * m + 2]];
            b[2 * m] = phi(x);
            b[2 * m + 1] = -phi(x);
        }
        let mut out = vec![0.0; 2 * size];
        solver.solve(&g, &b, &mut out);
        let mut sp = Spreader::new(grid, k, Placement::Nodes(NodeKind::Center));
        sp.set_points(&markers.points).unwrap();
        let mut at = vec![0.0; 2 * markers.len()];
        sp.interpolate(&out, 2, &mut at).unwrap();
        let bc = at.iter().zip(&b).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(bc < 1e-10, "boundary values off by {bc}");
        let err = (0..size).filter(|&p| exact[p].is_finite()).map(|p| (out[p] - exact[p]).abs().max((out[size + p] + exact[p]).abs())).fold(0.0, f64::max);
        errs.push(err);
    }
    eprintln!("helmholtz interior errors {errs:?}");
    assert!(errs[1] < errs[0], "error should decrease with n: {errs:?}");
    assert!(errs[1] < 0.05, "interior error {errs:?}");
}
