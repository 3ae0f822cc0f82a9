//! The sphere's boundary treatment in the step: the anchoring value and the inert exterior.

mod common;

use activefiber_engine::{anchoring, Flow, QSolver, SphereData, Stepper, Suspension, SuspensionParams};
use activefiber_grid::{Grid, SYM_COMPONENTS};
use activefiber_ib::kernel;
use activefiber_sphere::{DomainOptions, SphereDomain};
use common::IsotropicClosure;

fn apply(q: &[f64; 6], v: [f64; 3]) -> [f64; 3] {
    let full = |i: usize, j: usize| q[SYM_COMPONENTS.iter().position(|&p| p == (i.min(j), i.max(j))).unwrap()];
    std::array::from_fn(|i| (0..3).map(|j| full(i, j) * v[j]).sum())
}

#[test]
fn anchoring_has_trace_one_eigenvalue_nu_along_the_normal_and_half_one_minus_nu_across() {
    for nu in [0.0, 0.1, 1.0 / 3.0, 0.8] {
        let n = [0.36, -0.48, 0.8];
        let t = [0.8, 0.6, 0.0]; // ⊥ n
        let q = anchoring(nu, n);
        assert!((q[0] + q[3] + q[5] - 1.0).abs() < 1e-15);
        let (qn, qt) = (apply(&q, n), apply(&q, t));
        for i in 0..3 {
            assert!((qn[i] - nu * n[i]).abs() < 1e-15, "Q_b n = ν n fails at ν = {nu}");
            assert!((qt[i] - 0.5 * (1.0 - nu) * t[i]).abs() < 1e-15, "Q_b t = (1 - ν)/2 t fails at ν = {nu}");
        }
    }
}

#[test]
fn isotropic_suspension_inside_drives_no_flow_whatever_the_anchored_exterior_holds() {
    // σ_a ∇·(χ Q) with Q = I/3 inside is a pure gradient (absorbed by the pressure), although the
    // exterior holds the anisotropic anchoring extended radially
    let grid = Grid::new(16, 4.0).unwrap();
    let k = kernel("bkp6").unwrap();
    let opts = DomainOptions { radius: 1.0, spacing_h: 1.75, inset_h: -0.45, tikhonov: 0.0, cache_dir: None, ..Default::default() };
    let sphere = SphereDomain::new(grid, k, opts).unwrap();
    let (stokes, _) = sphere.stokes_solver().unwrap();
    let kappa = 1e-3;
    let (helm, _) = sphere.helmholtz_solver(kappa).unwrap();
    let data = SphereData::new(&grid, 1.0, 0.1, &sphere.markers().normals);
    let size = grid.size();
    let mut q = data.exterior_q.clone();
    for p in 0..size {
        if data.inside[p] {
            for (c, &(i, j)) in SYM_COMPONENTS.iter().enumerate() {
                q[c * size + p] = if i == j { 1.0 / 3.0 } else { 0.0 };
            }
        }
    }
    let anisotropy = (0..size).filter(|&p| !data.inside[p]).map(|p| (q[p] - 1.0 / 3.0).abs()).fold(0.0, f64::max);
    assert!(anisotropy > 0.1);
    let solver = QSolver::sphere(vec![helm], data);
    let params = SuspensionParams { sigma_a: -1.0, d_t: kappa / 0.01, d_r: 1e-3, beta: 0.0, sigma_b: 0.0, zeta: 0.0 };
    let suspension = Suspension::new(&grid, params, Box::new(IsotropicClosure), solver, q).unwrap();
    let flow = Flow::Sphere(Box::new(stokes));
    let mut st = Stepper::new(grid, 0.01, Some(suspension), Some(flow), None, None).unwrap();
    st.run(1).unwrap();
    let umax = st.velocity().iter().fold(0.0f64, |a, b| a.max(b.abs()));
    assert!(umax < 1e-13, "max |u| = {umax}");
}
