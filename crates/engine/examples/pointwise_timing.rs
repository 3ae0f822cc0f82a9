//! Times the pointwise right side of the Q step at one grid size: `pointwise_timing N REPEATS`.
use activefiber_engine::{q_rhs, SuspensionParams};
use std::time::Instant;

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let (n, reps) = (args[0], args[1]);
    let size = n * n * n;
    let q: Vec<f64> = (0..6 * size).map(|i| (i as f64 * 0.11).cos()).collect();
    let g: Vec<f64> = (0..9 * size).map(|i| (i as f64 * 0.37).sin()).collect();
    let adv: Vec<f64> = (0..6 * size).map(|i| (i as f64 * 0.23).sin()).collect();
    let sa: Vec<f64> = (0..6 * size).map(|i| (i as f64 * 0.19).cos()).collect();
    let mut h = vec![0.0; 6 * size];
    let p = SuspensionParams { sigma_a: -1.0, d_t: 0.01, d_r: 0.001, beta: 0.0, sigma_b: 0.0, zeta: 0.0 };
    q_rhs(&p, 0.01, &q, &g, &adv, &sa, None, None, &mut h);
    let t = Instant::now();
    for _ in 0..reps {
        q_rhs(&p, 0.01, &q, &g, &adv, &sa, None, None, &mut h);
    }
    println!("q_rhs n = {n}: {:8.3} ms", 1e3 * t.elapsed().as_secs_f64() / reps as f64);
}
