//! The closed-form point spectrum gives the same mobility matrices as one full periodic solve
//! per column, and scene arguments are checked before any matrix is formed.

use activefiber_grid::Grid;
use activefiber_ib::kernel;
use activefiber_sphere::{form_mobility_with, DomainOptions, Formation, Markers, Operator, SphereDomain, SphereError};

#[test]
fn test_spectral_formation_matches_one_solve_per_column() {
    let grid = Grid::new(16, 2.8).unwrap();
    let k = kernel("bkp6").unwrap();
    let markers = Markers::with_spacing(1.0, 2.5 * grid.h()).unwrap();
    for op in [Operator::Stokes, Operator::Helmholtz { kappa: 0.01 }] {
        let a = form_mobility_with(grid, k, &markers.points, op, Formation::Solves).unwrap();
        let b = form_mobility_with(grid, k, &markers.points, op, Formation::Spectral).unwrap();
        let scale = (0..a.nrows()).map(|i| a[(i, i)]).fold(0.0, f64::max);
        let mut diff = 0.0f64;
        for j in 0..a.ncols() {
            for i in 0..a.nrows() {
                diff = diff.max((a[(i, j)] - b[(i, j)]).abs());
            }
        }
        assert!(scale > 0.0 && diff < 1e-12 * scale, "{op:?}: max difference {diff} of scale {scale}");
    }
}

fn domain(n: usize, length: f64, opts: DomainOptions) -> Result<SphereDomain, SphereError> {
    SphereDomain::new(Grid::new(n, length).unwrap(), kernel("bkp6").unwrap(), opts)
}

#[test]
fn test_bad_scenes_are_refused_before_formation() {
    let bad_spacing = |s: f64| domain(24, 3.0, DomainOptions { spacing_h: s, ..Default::default() });
    for s in [0.0, -1.0, 4.01, f64::NAN] {
        let e = bad_spacing(s).err().expect("refused").to_string();
        assert!(e.contains("marker_spacing") && e.contains("(0, 4] grid spacings"), "{e}");
    }
    assert!(bad_spacing(4.0).is_ok());
    // radius 1 + 3h (bkp6 support) must stay inside the half box 1.1
    let e = domain(16, 2.2, DomainOptions::default()).err().expect("refused").to_string();
    assert!(e.contains("radius") && e.contains("kernel support"), "{e}");
    // 3 Nb x 3 Nb doubles for n = 512 with spacing 0.5 h: ~ 4e6 markers, 1e15 bytes
    match domain(512, 2.4, DomainOptions { spacing_h: 0.5, ..Default::default() }) {
        Err(SphereError::TooLarge { needed, available }) => {
            assert!(needed > available && needed > 100_000_000_000_000, "{needed} {available}");
        }
        other => panic!("expected TooLarge, got {:?}", other.err()),
    }
    // a spacing so fine that the markers alone would not fit (1e-4 h: ~1e10 markers, 240 GB of
    // points) is refused from the count, before any marker is placed (it used to abort)
    for s in [1e-4, 1e-9, f64::MIN_POSITIVE] {
        match domain(16, 4.0, DomainOptions { spacing_h: s, ..Default::default() }) {
            Err(SphereError::TooLarge { needed, .. }) => assert!(needed > 1 << 40, "{s}: {needed}"),
            Err(SphereError::Invalid { name, .. }) => assert_eq!(name, "marker_spacing"),
            other => panic!("{s}: expected a refusal, got {:?}", other.err()),
        }
    }
}
