//! Times the periodic solvers against their FFT floor, for `benchmarks/periodic_solvers.py`.
//!
//! Usage: `solver_timing N THREADS REPEATS`; prints one line
//! `n threads fft_pair_seconds stokes_seconds helmholtz_seconds` (medians).

use activefiber_grid::{Complex, Fft3, Grid, HelmholtzSolver, StokesSolver};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn time(repeats: usize, mut f: impl FnMut()) -> f64 {
    f();
    median((0..repeats).map(|_| {
        let t = Instant::now();
        f();
        t.elapsed().as_secs_f64()
    }).collect())
}

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).map(|a| a.parse().expect("integer argument")).collect();
    let (n, threads, repeats) = (args[0], args[1], args[2]);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let grid = Grid::new(n, 2.4).unwrap();
        let size = grid.size();
        let field: Vec<f64> = (0..3 * size).map(|i| ((i * 7919) % 1009) as f64 / 1009.0 - 0.5).collect();
        let mut fft = Fft3::new(n);
        let mut spec = vec![Complex::default(); fft.spectrum_len()];
        let mut out = vec![0.0; size];
        let pair = time(repeats, || {
            fft.forward(&field[..size], &mut spec);
            fft.inverse(&mut spec, &mut out);
        });
        let mut stokes = StokesSolver::new(grid);
        let mut u = vec![0.0; 3 * size];
        let mut q = vec![0.0; size];
        let ts = time(repeats, || stokes.solve(&field, &mut u, Some(&mut q)).unwrap());
        let mut helm = HelmholtzSolver::new(grid);
        let th = time(repeats, || helm.solve(&field[..size], 0.01, &mut out).unwrap());
        println!("{n} {threads} {pair:.6e} {ts:.6e} {th:.6e}");
    });
}
