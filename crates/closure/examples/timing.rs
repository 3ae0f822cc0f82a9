//! Per-stage timing of the closure kernel: `cargo run --release -p activefiber-closure --example timing`.
//!
//! A synthetic table of the shipped size (27 x 27 patches, degree 9, terms i + j <= 8), or the
//! table in the raw little-endian f64 file `TABLEFILE` (`len(r_breaks), len(s_breaks), degree`,
//! then `r_breaks`, `s_breaks` and `coeffs`, as `benchmarks/closure_stages.py` writes the
//! shipped one), on synthetic Q (random eigenvalues, small random off-diagonals), or on a Q field
//! read from the raw little-endian f64 file `QFILE` (shape (6, m), e.g. a checkpoint's `q`
//! written with numpy's `tofile`). Prints the best of `REPS` (default 30) short batches (filters
//! out preemption on a shared machine), in ns per point: the scalar eigen-decomposition and
//! table, `contract` (one A field) on 1 and 2 threads, and `contract_tensors` on the same points
//! as full `(m, 3, 3)` tensors (the public `closure.contract`'s layout) on 1 and 2 threads.
//! `benchmarks/closure_instructions.py`
//! runs it under callgrind with `REPS=1` to count instructions per stage.
use activefiber_closure::{sym_eigen, BinghamClosure, MomentTable};
use std::time::Instant;

fn main() {
    let table = match std::env::var("TABLEFILE") {
        Ok(path) => {
            let v = read_f64(&path);
            let (nr, ns, degree) = (v[0] as usize, v[1] as usize, v[2] as usize);
            let (r, rest) = v[3..].split_at(nr);
            let (s, coeffs) = rest.split_at(ns);
            MomentTable::new(r, s, degree, coeffs).unwrap()
        }
        Err(_) => {
            let n = 10;
            let breaks: Vec<f64> = (0..=27).map(|i| i as f64 / 27.0).collect();
            let coeffs: Vec<f64> = (0..27 * 27 * 3 * n * n).map(|t| if (t / n) % n + t % n + 2 <= n { 1e-3 } else { 0.0 }).collect();
            MomentTable::new(&breaks, &breaks, n - 1, &coeffs).unwrap()
        }
    };
    eprintln!("table: degree {}, terms i + j <= {}", table.degree(), table.total_degree());
    let closure = BinghamClosure::new(table.clone(), 1e-10).unwrap();
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let q: Vec<f64> = match std::env::var("QFILE") {
        Ok(path) => read_f64(&path),
        Err(_) => {
            let m = 1 << 14;
            let mut q = vec![0.0; 6 * m];
            for p in 0..m {
                let off = [0.05 * (rnd() - 0.5), 0.05 * (rnd() - 0.5), 0.05 * (rnd() - 0.5)];
                let d0 = 0.2 + 0.5 * rnd();
                let d1 = (1.0 - d0) * rnd();
                let vals = [d0, off[0], off[1], d1, off[2], 1.0 - d0 - d1];
                for k in 0..6 {
                    q[k * m + p] = vals[k];
                }
            }
            q
        }
    };
    let m = q.len() / 6;
    let a: Vec<f64> = (0..6 * m).map(|_| rnd()).collect();
    let mut out = vec![0.0; 6 * m];
    let full = |x: &[f64]| -> Vec<f64> {
        (0..m).flat_map(|p| {
            let c = |i: usize, j: usize| x[activefiber_grid::SYM_COMPONENTS.iter().position(|&(a, b)| (a, b) == (i.min(j), i.max(j))).unwrap() * m + p];
            [c(0, 0), c(0, 1), c(0, 2), c(1, 0), c(1, 1), c(1, 2), c(2, 0), c(2, 1), c(2, 2)]
        })
        .collect()
    };
    let (q9, a9, mut out9) = (full(&q), full(&a), vec![0.0; 9 * m]);
    let reps: usize = std::env::var("REPS").map(|r| r.parse().expect("REPS: a positive integer")).unwrap_or(30);
    let best = |f: &mut dyn FnMut()| {
        let mut best = f64::INFINITY;
        for _ in 0..reps {
            let t = Instant::now();
            f();
            best = best.min(t.elapsed().as_secs_f64());
        }
        best * 1e9 / m as f64
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    pool.install(|| {
        let mut acc = 0.0;
        // The scalar loops compiled with FMA where the processor has it, as the single-point
        // functions are (elsewhere `f64::mul_add` is a library call).
        #[cfg_attr(target_arch = "x86_64", target_feature(enable = "fma"))]
        fn eigen_loop(q: &[f64], m: usize) -> f64 {
            (0..m).map(|p| sym_eigen(&[q[p], q[m + p], q[2 * m + p], q[3 * m + p], q[4 * m + p], q[5 * m + p]]).values[0]).sum()
        }
        #[cfg_attr(target_arch = "x86_64", target_feature(enable = "fma"))]
        fn table_loop(table: &MomentTable, m: usize) -> f64 {
            (0..m)
                .map(|p| {
                    let mu0 = 0.34 + 0.6 * (p as f64 / m as f64);
                    table.moments([mu0, (1.0 - mu0) * 0.6, (1.0 - mu0) * 0.4])[0][0]
                })
                .sum()
        }
        #[cfg(target_arch = "x86_64")]
        assert!(std::arch::is_x86_feature_detected!("fma"), "the timing example expects FMA");
        // SAFETY: the processor has FMA (checked above).
        let t_eig = best(&mut || acc += unsafe { eigen_loop(&q, m) });
        // SAFETY: as above.
        let t_tab = best(&mut || acc += unsafe { table_loop(&table, m) });
        let t_all = best(&mut || {
            closure.contract(&q, &a, &mut out).unwrap();
        });
        let t_tensors = best(&mut || {
            closure.contract_tensors(&q9, &a9, &mut out9).unwrap();
        });
        println!("ns/point, 1 thread: scalar eigen {t_eig:.1}, scalar table {t_tab:.1}, contract {t_all:.1}, contract_tensors {t_tensors:.1} ({acc:.1})");
    });
    let pool2 = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    pool2.install(|| {
        let t2 = best(&mut || {
            closure.contract(&q, &a, &mut out).unwrap();
        });
        let t2_tensors = best(&mut || {
            closure.contract_tensors(&q9, &a9, &mut out9).unwrap();
        });
        println!("ns/point, 2 threads: contract {t2:.1}, contract_tensors {t2_tensors:.1}");
    });
}

/// The little-endian f64 values of a raw file.
fn read_f64(path: &str) -> Vec<f64> {
    std::fs::read(path).unwrap().chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect()
}
