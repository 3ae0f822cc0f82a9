//! Per-stage timing of the closure kernel on synthetic points: `cargo run --release --example timing`.
use activefiber_closure::{sym_eigen, BinghamClosure, MomentTable};
use std::time::Instant;

fn main() {
    let m = 1 << 14;
    let n = 10;
    let breaks: Vec<f64> = (0..=27).map(|i| i as f64 / 27.0).collect();
    let coeffs = vec![1e-3; 27 * 27 * 3 * n * n];
    let table = MomentTable::new(&breaks, &breaks, n - 1, &coeffs).unwrap();
    let closure = BinghamClosure::new(table.clone(), 1e-10).unwrap();
    let mut q = vec![0.0; 6 * m];
    let mut a = vec![0.0; 6 * m];
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for p in 0..m {
        let (x, y, z) = (rnd() - 0.5, rnd() - 0.5, rnd() - 0.5);
        let off = [0.05 * x, 0.05 * y, 0.05 * z];
        let d0 = 0.2 + 0.5 * rnd();
        let d1 = (1.0 - d0) * rnd();
        let diag = [d0, d1, 1.0 - d0 - d1];
        let vals = [diag[0], off[0], off[1], diag[1], off[2], diag[2]];
        for k in 0..6 {
            q[k * m + p] = vals[k];
            a[k * m + p] = rnd();
        }
    }
    let mut out = vec![0.0; 6 * m];
    // Minimum over many short batches, to filter out preemption on a shared machine.
    let best = |f: &mut dyn FnMut()| {
        let mut best = f64::INFINITY;
        for _ in 0..30 {
            let t = Instant::now();
            f();
            best = best.min(t.elapsed().as_secs_f64());
        }
        best * 1e9 / m as f64
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    pool.install(|| {
        let mut acc = 0.0;
        let t_eig = best(&mut || {
            for p in 0..m {
                let qp = [q[p], q[m + p], q[2 * m + p], q[3 * m + p], q[4 * m + p], q[5 * m + p]];
                acc += sym_eigen(&qp).values[0];
            }
        });
        let t_tab = best(&mut || {
            for p in 0..m {
                let mu0 = 0.34 + 0.6 * (p as f64 / m as f64);
                acc += table.moments([mu0, (1.0 - mu0) * 0.6, (1.0 - mu0) * 0.4])[0][0];
            }
        });
        let t_all = best(&mut || {
            closure.contract(&q, &a, &mut out).unwrap();
        });
        println!("ns/point, 1 thread: eigen {t_eig:.1}, table {t_tab:.1}, contract {t_all:.1} ({acc:.1})");
    });
    let pool2 = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    pool2.install(|| {
        let t2 = best(&mut || {
            closure.contract(&q, &a, &mut out).unwrap();
        });
        println!("ns/point, 2 threads: contract {t2:.1}");
    });
}
