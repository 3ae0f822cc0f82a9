//! Timings for benchmarks/sphere.py that the Python API does not expose.
//!
//! `sphere_timing formation N LENGTH SPACING_H MARKERS`: seconds per column of the Stokes and
//! Helmholtz mobility by one full periodic solve per column (the baseline) and by the
//! closed-form point spectrum, each on the first MARKERS markers of the scene's lattice.
//!
//! `sphere_timing solve DIM`: seconds of one pair of triangular solves with a DIM × DIM
//! Cholesky factor against one dense mat-vec of the same size (the explicit-inverse option).

use activefiber_grid::Grid;
use activefiber_ib::kernel;
use activefiber_sphere::{form_mobility_with, Formation, Markers, Operator, SpdFactor};
use faer::Mat;
use std::time::Instant;

fn arg<T: std::str::FromStr>(args: &[String], i: usize) -> T {
    args.get(i).and_then(|s| s.parse().ok()).unwrap_or_else(|| panic!("argument {i} missing or malformed; see the file header"))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("formation") => {
            let (n, length, spacing_h, count): (usize, f64, f64, usize) = (arg(&args, 2), arg(&args, 3), arg(&args, 4), arg(&args, 5));
            let grid = Grid::new(n, length).unwrap();
            let k = kernel("bkp6").unwrap();
            let markers = Markers::with_spacing(1.0, spacing_h * grid.h()).unwrap();
            let pts = &markers.points[..3 * count.min(markers.len())];
            for (name, op) in [("stokes", Operator::Stokes), ("helmholtz", Operator::Helmholtz { kappa: 0.01 })] {
                for (mname, method) in [("solves", Formation::Solves), ("spectral", Formation::Spectral)] {
                    let t = Instant::now();
                    let m = form_mobility_with(grid, k, pts, op, method).unwrap();
                    let per = t.elapsed().as_secs_f64() / m.ncols() as f64;
                    println!("{{\"op\": \"{name}\", \"method\": \"{mname}\", \"seconds_per_column\": {per:e}, \"nb\": {}}}", markers.len());
                }
            }
        }
        Some("solve") => {
            let dim: usize = arg(&args, 2);
            let a = Mat::<f64>::from_fn(dim, dim, |i, j| if i == j { 2.0 } else { 1.0 / (1.0 + (i as f64 - j as f64).abs()).powi(2) });
            let dense = a.clone();
            let f = SpdFactor::new(a, 0.0).unwrap();
            let x = Mat::<f64>::from_fn(dim, 1, |i, _| (i as f64).sin());
            let reps = 5;
            let t = Instant::now();
            for _ in 0..reps {
                let mut y = x.clone();
                f.solve_in_place(y.as_mut());
            }
            let tri = t.elapsed().as_secs_f64() / reps as f64;
            let t = Instant::now();
            let mut acc = 0.0;
            for _ in 0..reps {
                let y = &dense * &x;
                acc += y[(0, 0)];
            }
            let mv = t.elapsed().as_secs_f64() / reps as f64;
            println!("{{\"dim\": {dim}, \"triangular_pair\": {tri:e}, \"dense_matvec\": {mv:e}, \"check\": {acc:e}}}");
        }
        _ => panic!("usage: sphere_timing formation N LENGTH SPACING_H MARKERS | solve DIM"),
    }
}
