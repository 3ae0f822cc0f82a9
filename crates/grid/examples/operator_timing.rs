//! Times the finite-difference operators at one grid size: `operator_timing N REPEATS`.

use activefiber_grid::{operators, Grid};
use std::time::Instant;

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let (n, reps) = (args[0], args[1]);
    let grid = Grid::new(n, 2.4).unwrap();
    let size = grid.size();
    let u: Vec<f64> = (0..3 * size).map(|i| (i as f64 * 0.37).sin()).collect();
    let q: Vec<f64> = (0..6 * size).map(|i| (i as f64 * 0.11).cos()).collect();
    let mut g = vec![0.0; 9 * size];
    let mut adv = vec![0.0; 6 * size];
    let mut f = vec![0.0; 3 * size];
    let time = |name: &str, f: &mut dyn FnMut()| {
        f();
        let t = Instant::now();
        for _ in 0..reps {
            f();
        }
        println!("{name:20} {:8.3} ms", 1e3 * t.elapsed().as_secs_f64() / reps as f64);
    };
    time("velocity_gradient", &mut || operators::velocity_gradient(&grid, &u, &mut g));
    time("advection(6)", &mut || operators::advection(&grid, &u, &q, &mut adv));
    time("tensor_divergence", &mut || operators::tensor_divergence(&grid, &q, &mut f));
}
