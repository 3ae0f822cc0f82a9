//! Timings for benchmarks/sphere.py that the Python API does not expose.
//!
//! `sphere_timing formation N LENGTH SPACING_H MARKERS`: seconds per column of the Stokes and
//! Helmholtz mobility by one full periodic solve per column (the baseline) and by the
//! closed-form point spectrum, each on the first MARKERS markers of the scene's lattice.
//!
//! `sphere_timing solve DIM`: seconds of one pair of triangular solves with a DIM × DIM
//! Cholesky factor against one dense mat-vec of the same size (the explicit-inverse option).
//!
//! `sphere_timing sets N LENGTH REPEATS`: for the Fibonacci and the symmetric marker set at the
//! default spacing and inset, the bytes and formation seconds of the Stokes and one Helmholtz
//! (κ = 0.01) factor, then REPEATS rounds of one constrained Stokes solve plus one six-field
//! Helmholtz solve per set, the sets interleaved within each round (one JSON line per set).

use activefiber_grid::Grid;
use activefiber_ib::kernel;
use activefiber_sphere::{form_mobility_with, DomainOptions, Formation, MarkerSet, Markers, Operator, SpdFactor, SphereDomain};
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
        Some("sets") => {
            let (n, length, repeats): (usize, f64, usize) = (arg(&args, 2), arg(&args, 3), arg(&args, 4));
            let grid = Grid::new(n, length).unwrap();
            let kappa = 0.01;
            let size = grid.size();
            let mut doms = Vec::new();
            for set in [MarkerSet::Fibonacci, MarkerSet::Symmetric] {
                let mut d = SphereDomain::new(grid, kernel("bkp6").unwrap(), DomainOptions { markers: set, ..Default::default() }).unwrap();
                let st = d.prepare_stokes().unwrap().clone();
                d.prepare_helmholtz(kappa).unwrap();
                let hm = d.factor_infos().1[0].1.clone();
                doms.push((set, d, st, hm, Vec::new()));
            }
            let f: Vec<f64> = (0..3 * size).map(|p| ((p % size) as f64 * 0.013 + (p / size) as f64).sin()).collect();
            let g: Vec<f64> = (0..6 * size).map(|p| ((p % size) as f64 * 0.007).cos() + (p / size) as f64).collect();
            let (mut u, mut phi) = (vec![0.0; 3 * size], vec![0.0; 6 * size]);
            for _ in 0..repeats {
                for (_, d, _, _, times) in doms.iter_mut() {
                    let b: Vec<f64> = (0..6 * d.markers().len()).map(|i| (i as f64 * 0.11).sin()).collect();
                    let t = Instant::now();
                    d.solve_stokes(&f, &mut u, None).unwrap();
                    d.solve_helmholtz(&g, kappa, &b, &mut phi).unwrap();
                    times.push(t.elapsed().as_secs_f64());
                }
            }
            for (set, d, st, hm, times) in &doms {
                let ts: Vec<String> = times.iter().map(|t| format!("{t:e}")).collect();
                println!(
                    "{{\"n\": {n}, \"markers\": \"{}\", \"nb\": {}, \"bytes\": {}, \"form_stokes_s\": {:e}, \"form_helmholtz_s\": {:e}, \"cond_stokes\": {:e}, \"cond_helmholtz\": {:e}, \"solve_s\": [{}]}}",
                    set.name(), d.markers().len(), st.bytes + hm.bytes, st.seconds, hm.seconds, st.condition, hm.condition, ts.join(", ")
                );
            }
        }
        _ => panic!("usage: sphere_timing formation N LENGTH SPACING_H MARKERS | solve DIM | sets N LENGTH REPEATS"),
    }
}
