use activefiber_grid::{Grid, NodeKind};
use activefiber_ib::{kernel, Placement, Spreader};
use std::time::Instant;
fn cpu() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap();
    let f: Vec<&str> = s.rsplit(')').next().unwrap().split_whitespace().collect();
    (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
}
fn main() {
    let m: usize = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(100_000);
    let grid = Grid::new(64, 1.0).unwrap();
    let mut s: u64 = 1;
    let pts: Vec<f64> = (0..3 * m).map(|_| { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5 }).collect();
    let vals = pts.clone();
    for th in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(th).build().unwrap();
        pool.install(|| {
            for pl in [Placement::Nodes(NodeKind::Center), Placement::Faces] {
                let mut sp = Spreader::new(grid, kernel("bkp6").unwrap(), pl);
                sp.set_points(&pts).unwrap();
                let mut f = vec![0.0; 3 * grid.size()];
                let mut o = vec![0.0; 3 * m];
                let reps = 20;
                let (c0, t0) = (cpu(), Instant::now());
                for _ in 0..reps { sp.spread(&vals, 3, None, &mut f).unwrap(); }
                let (cs, ws) = (cpu() - c0, t0.elapsed().as_secs_f64());
                let (c0, t0) = (cpu(), Instant::now());
                for _ in 0..reps { sp.interpolate(&f, 3, &mut o).unwrap(); }
                let (ci, wi) = (cpu() - c0, t0.elapsed().as_secs_f64());
                let r = (reps * m) as f64 / 1e6;
                println!("{th}T {pl:?} spread cpu {:.2} wall {:.2} Mpt/s | interp cpu {:.2} wall {:.2} Mpt/s", r / cs, r / ws, r / ci, r / wi);
            }
        });
    }
}
