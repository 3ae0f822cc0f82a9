//! Spreading/interpolation properties: adjointness, conservation, periodic wrap, determinism.

use activefiber_grid::{Grid, NodeKind};
use activefiber_ib::{interpolate, kernel, spread, IbError, Placement, Spreader, KERNELS};

fn lcg(seed: u64, count: usize) -> Vec<f64> {
    let mut s = seed;
    (0..count)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        })
        .collect()
}

const PLACEMENTS: [Placement; 5] = [
    Placement::Nodes(NodeKind::Center),
    Placement::Nodes(NodeKind::Face(0)),
    Placement::Nodes(NodeKind::Face(1)),
    Placement::Nodes(NodeKind::Face(2)),
    Placement::Faces,
];

#[test]
fn spread_interp_adjoint_on_every_placement() {
    let grid = Grid::new(16, 1.3).unwrap();
    // Points reach well outside the box, so the wrap is exercised too, plus points on and a
    // rounding error away from the box faces and from cell faces.
    let mut points: Vec<f64> = lcg(1, 3 * 36).iter().map(|v| 3.0 * v).collect();
    let (half, h) = (0.65, 1.3 / 16.0);
    points.extend([-half, -half - 1e-17, half - 1e-17, half, 3.0 * h - 1e-17, -2.0 * h]);
    points.extend([-half + 1e-17, 5.0 * h, 5.5 * h - 1e-17, -half - 2e-16, h * 1e-16, 0.0]);
    let m = points.len() / 3;
    for k in KERNELS {
        for placement in PLACEMENTS {
            let c = 3;
            let f = lcg(2, m * c);
            let u = lcg(3, c * grid.size());
            let sf = spread(grid, *k, placement, &points, &f, c, None).unwrap();
            let su = interpolate(grid, *k, placement, &u, c, &points).unwrap();
            let lhs: f64 = sf.iter().zip(&u).map(|(a, b)| a * b).sum::<f64>() * grid.h().powi(3);
            let rhs: f64 = f.iter().zip(&su).map(|(a, b)| a * b).sum();
            assert!((lhs - rhs).abs() < 1e-13 * rhs.abs().max(1.0), "{} {placement:?}: {lhs} vs {rhs}", k.name());
        }
    }
}

#[test]
fn spreading_conserves_the_total_and_wraps_periodically() {
    let grid = Grid::new(12, 2.0).unwrap();
    let k = kernel("bkp6").unwrap();
    let points = [0.93, -0.97, 0.1, 0.0, 0.2, -0.4];
    let shifted = [0.93 - 2.0, -0.97 + 4.0, 0.1, 0.0, 0.2 - 6.0, -0.4];
    let values = [1.5, -0.25];
    let weights = [0.5, 2.0];
    let a = spread(grid, k, Placement::Nodes(NodeKind::Center), &points, &values, 1, Some(&weights)).unwrap();
    let b = spread(grid, k, Placement::Nodes(NodeKind::Center), &shifted, &values, 1, Some(&weights)).unwrap();
    let total: f64 = a.iter().sum::<f64>() * grid.h().powi(3);
    assert!((total - (0.75 - 0.5)).abs() < 1e-14);
    assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12));
}

#[test]
fn spread_fields_identical_with_one_and_two_threads() {
    let grid = Grid::new(32, 1.0).unwrap();
    let m = 3000;
    let points = lcg(7, 3 * m);
    let values = lcg(8, 3 * m);
    let run = |threads: usize, placement: Placement| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| spread(grid, kernel("bkp6").unwrap(), placement, &points, &values, 3, None).unwrap())
    };
    for placement in [Placement::Nodes(NodeKind::Center), Placement::Faces] {
        assert_eq!(run(1, placement), run(2, placement), "{placement:?}");
    }
}

#[test]
fn spreader_reuse_matches_one_shot_calls() {
    let grid = Grid::new(16, 1.0).unwrap();
    let k = kernel("peskin4").unwrap();
    let mut sp = Spreader::new(grid, k, Placement::Faces);
    let mut field = vec![0.0; 3 * grid.size()];
    for seed in 0..3 {
        let points = lcg(10 + seed, 30);
        let values = lcg(20 + seed, 30);
        sp.set_points(&points).unwrap();
        sp.spread(&values, 3, None, &mut field).unwrap();
        assert_eq!(field, spread(grid, k, Placement::Faces, &points, &values, 3, None).unwrap());
    }
}

#[test]
fn non_finite_points_and_bad_lengths_are_rejected() {
    let grid = Grid::new(8, 1.0).unwrap();
    let mut sp = Spreader::new(grid, kernel("bkp6").unwrap(), Placement::Faces);
    let err = sp.set_points(&[0.0, 0.0, 0.0, 0.1, f64::NAN, 0.0, f64::INFINITY, 0.0, 0.0]).unwrap_err();
    assert!(matches!(err, IbError::NonFinitePoint { index: 1, .. }), "{err}");
    assert!(err.to_string().contains("point 1"));
    sp.set_points(&[0.0; 6]).unwrap();
    let mut field = vec![0.0; 2 * grid.size()];
    assert_eq!(sp.spread(&[0.0; 4], 2, None, &mut field), Err(IbError::StaggeredComponents(2)));
}

#[test]
fn spread_add_accumulates_two_point_sets() {
    let grid = Grid::new(16, 1.0).unwrap();
    let k = kernel("bkp6").unwrap();
    let (pa, pb) = (lcg(30, 15), lcg(31, 9));
    let (va, vb) = (lcg(32, 15), lcg(33, 9));
    let both: Vec<f64> = pa.iter().chain(&pb).copied().collect();
    let vboth: Vec<f64> = va.iter().chain(&vb).copied().collect();
    let joint = spread(grid, k, Placement::Faces, &both, &vboth, 3, None).unwrap();
    let mut field = spread(grid, k, Placement::Faces, &pa, &va, 3, None).unwrap();
    let mut sp = Spreader::new(grid, k, Placement::Faces);
    sp.set_points(&pb).unwrap();
    sp.spread_add(&vb, 3, None, &mut field).unwrap();
    assert!(field.iter().zip(&joint).all(|(a, b)| (a - b).abs() < 1e-12));
}
