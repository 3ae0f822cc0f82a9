//! Block factors on the reflection-symmetric marker set against the dense factor of the same
//! matrix (docs/sphere.md, "Symmetric markers and block factors").

use activefiber_grid::Grid;
use activefiber_ib::kernel;
use activefiber_sphere::{form_mobility_with, BlockFactor, BoundaryFactor, DomainOptions, Formation, MarkerSet, Markers, Operator, SpdFactor, SphereDomain};
use faer::Mat;

/// The symmetric markers of the default scene (1.75h, inset -0.45) in a 24³ box of side 3.
fn scene() -> (Grid, Markers) {
    let grid = Grid::new(24, 3.0).unwrap();
    let d = SphereDomain::new(grid, kernel("bkp6").unwrap(), DomainOptions { markers: MarkerSet::Symmetric, ..Default::default() }).unwrap();
    assert_eq!(d.markers().octant.map(|n0| 8 * n0), Some(d.markers().len()));
    (grid, d.markers().clone())
}

/// A deterministic right side with no symmetry (every parity class present).
fn rhs(rows: usize, cols: usize) -> Mat<f64> {
    Mat::from_fn(rows, cols, |i, j| ((i * 7919 + j * 104_729) % 1009) as f64 / 1009.0 - 0.4 + 0.3 * (0.37 * i as f64).sin())
}

fn max_abs(m: &Mat<f64>) -> f64 {
    (0..m.ncols()).flat_map(|j| m.col(j).iter().copied().collect::<Vec<_>>()).fold(0.0, |a, v| a.max(v.abs()))
}

/// Block and dense solves of `cols` right sides of the mobility of `op`: their largest
/// difference relative to the solution, the block solution's residual against the dense matrix
/// relative to the right side, and the two factors' bytes.
fn compare(op: Operator, tikhonov: f64, cols: usize) -> (f64, f64, u64, u64) {
    let (grid, markers) = scene();
    let k = kernel("bkp6").unwrap();
    let m = form_mobility_with(grid, k, &markers.points, op, Formation::Spectral).unwrap();
    let dense = SpdFactor::new(m.clone(), tikhonov).unwrap();
    let mut blocks = BoundaryFactor::Blocks(BlockFactor::form(grid, k, &markers, op, tikhonov).unwrap());
    assert_eq!(blocks.dim(), dense.dim());
    assert!((blocks.shift() - dense.shift).abs() <= 1e-12 * dense.shift.abs().max(1e-300));
    let b = rhs(dense.dim(), cols);
    let (mut xd, mut xb) = (b.clone(), b.clone());
    dense.solve_in_place(xd.as_mut());
    blocks.solve_in_place(xb.as_mut());
    let diff = max_abs(&(&xb - &xd)) / max_abs(&xd);
    // residual with the symmetrized, shifted dense matrix
    let n = m.nrows();
    let a = Mat::<f64>::from_fn(n, n, |i, j| 0.5 * (m[(i, j)] + m[(j, i)]) + if i == j { dense.shift } else { 0.0 });
    let residual = max_abs(&(&a * &xb - &b)) / max_abs(&b);
    (diff, residual, blocks.bytes(), dense.bytes())
}

#[test]
fn test_block_solve_equals_dense_solve_for_stokes_with_and_without_a_shift() {
    for tikhonov in [0.0, 1e-3] {
        let (diff, residual, bb, db) = compare(Operator::Stokes, tikhonov, 1);
        eprintln!("stokes tikhonov {tikhonov}: block - dense {diff:.2e}, residual {residual:.2e}");
        assert!(diff < 1e-10, "block and dense Stokes solves differ by {diff:e} (tikhonov {tikhonov})");
        assert!(residual < 1e-10, "block Stokes residual {residual:e}");
        assert_eq!(8 * bb, db, "block bytes {bb} against dense {db}");
    }
}

#[test]
fn test_block_solve_equals_dense_solve_for_six_helmholtz_fields() {
    let (diff, residual, bb, db) = compare(Operator::Helmholtz { kappa: 0.01 }, 0.0, 6);
    eprintln!("helmholtz: block - dense {diff:.2e}, residual {residual:.2e}");
    assert!(diff < 1e-10, "block and dense Helmholtz solves differ by {diff:e}");
    assert!(residual < 1e-10, "block Helmholtz residual {residual:e}");
    assert_eq!(8 * bb, db);
}

#[test]
fn test_cache_keeps_the_marker_sets_apart_and_rebuilds_a_file_of_the_other_set() {
    let dir = std::env::temp_dir().join(format!("afcache-blocks-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let grid = Grid::new(24, 3.0).unwrap();
    let k = kernel("bkp6").unwrap();
    let kappa = 0.01;
    let domain = |markers| SphereDomain::new(grid, k, DomainOptions { markers, cache_dir: Some(dir.clone()), ..Default::default() }).unwrap();
    let info = |d: &mut SphereDomain| {
        d.prepare_helmholtz(kappa).unwrap();
        d.factor_infos().1[0].1.clone()
    };
    let files = || {
        let mut v: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
        v.sort();
        v
    };
    let first = info(&mut domain(MarkerSet::Symmetric));
    assert!(!first.from_cache && first.cache_note.is_none());
    let sym_file = files()[0].clone();
    let again = info(&mut domain(MarkerSet::Symmetric));
    assert!(again.from_cache, "the symmetric factor is loaded the second time");
    assert_eq!((again.bytes, again.dim), (first.bytes, first.dim));
    assert_eq!(again.condition, first.condition);
    // the Fibonacci lattice has a key of its own: formed, not loaded from the symmetric file
    let fib = info(&mut domain(MarkerSet::Fibonacci));
    assert!(!fib.from_cache);
    assert_eq!(8 * first.bytes * (fib.dim as u64).pow(2), fib.bytes * (first.dim as u64).pow(2));
    let fib_file = files().into_iter().find(|p| *p != sym_file).unwrap();
    // a dense file where the symmetric factor belongs (as an older version wrote it) is
    // rejected and rebuilt, never read as blocks
    std::fs::copy(&fib_file, &sym_file).unwrap();
    let rebuilt = info(&mut domain(MarkerSet::Symmetric));
    assert!(!rebuilt.from_cache, "a dense file must not be read as blocks");
    assert!(rebuilt.cache_note.as_deref().is_some_and(|n| n.contains("key mismatch")), "note {:?}", rebuilt.cache_note);
    assert_eq!(rebuilt.condition, first.condition);
    assert!(info(&mut domain(MarkerSet::Symmetric)).from_cache, "the rebuilt file is used");
    std::fs::remove_dir_all(&dir).unwrap();
}
