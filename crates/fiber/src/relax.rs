//! Relaxation of an initial conformation: gradient flow `∂X/∂t = F - ∂(ℰ_ev + ℰ_wall)/∂X`.
//!
//! **Excluded volume.** `ℰ_ev = ε Σ_{i≠j, |i-j|≥2} φ(|X_i - X_j|)` (ordered pairs, as the paper's
//! `Σ_{i≠j} 1/|X_i - X_j|²`; chain neighbours are left to the stretching energy), with the
//! force-shifted cut-off form of `1/r²`,
//! `φ(r) = 1/r² - 1/r_c² + 2(r - r_c)/r_c³` for `r < r_c` and 0 beyond, so energy and force are
//! continuous at `r_c`. Pairs are found with a cell list of cells no smaller than `r_c`
//! (O(M) per evaluation). Cut-off error: an omitted pair at `r ≥ r_c` would push with at most
//! `2ε·2/r_c³`, a fraction `(d/r_c)³` of the contact force of a pair at distance `d`; within the
//! cut-off the shift changes the pair force by `4ε/r_c³`, the same bound. The potential only
//! serves to separate strands before the simulation (the paper drops it afterwards), so the
//! truncation changes which smooth non-intersecting conformation is reached, not its validity.
//!
//! **Wall.** A soft wall `ℰ_wall = ε Σ_i φ(R - |X_i|)` with the same `φ` and cut-off, infinite on
//! the sphere; any trial state with a point at `|X| ≥ R` has infinite energy and is rejected.
//!
//! **Steps.** Forward Euler with backtracking: a trial `X + Δt G` is accepted only if the total
//! energy `ℰ_h + ℰ_ev + ℰ_wall` does not increase; otherwise `Δt` is halved and the step retried.
//! After an accepted step `Δt` grows by 1.25 up to the initial value. So the energy decreases
//! monotonically and every point stays strictly inside the sphere.

use crate::{n_points, Chains, FiberError, FiberMechanics, FiberParams, CHUNK};
use rayon::prelude::*;

/// Options of [`Relaxer::relax`]; [`RelaxOptions::for_fiber`] gives the documented defaults.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelaxOptions {
    /// Radius `R` of the confining sphere centred at the origin.
    pub radius: f64,
    /// Strength `ε` of the excluded-volume and wall potentials.
    pub ev_strength: f64,
    /// Cut-off `r_c` of both potentials.
    pub cutoff: f64,
    /// Initial (and largest) step `Δt`.
    pub dt: f64,
    /// Maximum number of accepted steps.
    pub max_steps: usize,
    /// Stop when the largest point force `max_m |G_m|` falls below this.
    pub force_tol: f64,
}

impl RelaxOptions {
    /// Defaults: `ε = 0.01 K Δs³` (a pair at distance `Δs` pushes with `3.5e-2 K`, i.e. the force
    /// of a 3.5% stretch), `r_c = 2Δs`, `Δt = 0.9 min(Δs/(2K), Δs³/(8E))` (forward-Euler limit of
    /// the discrete stretching and bending operators), 5000 steps, `force_tol = 1e-4 K`.
    pub fn for_fiber(p: &FiberParams, radius: f64) -> Self {
        let ds = p.ds;
        let stretch = if p.k > 0.0 { ds / (2.0 * p.k) } else { f64::INFINITY };
        let bend = if p.e > 0.0 { ds * ds * ds / (8.0 * p.e) } else { f64::INFINITY };
        let dt = 0.9 * stretch.min(bend);
        RelaxOptions {
            radius,
            ev_strength: 0.01 * p.k * ds * ds * ds,
            cutoff: 2.0 * ds,
            dt: if dt.is_finite() { dt } else { ds },
            max_steps: 5000,
            force_tol: 1e-4 * p.k,
        }
    }

    fn validate(&self) -> Result<(), FiberError> {
        let bad = |name, value, allowed| Err(FiberError::Parameter { name, value, allowed });
        if !(self.radius > 0.0 && self.radius.is_finite()) {
            return bad("radius", self.radius, "a finite radius > 0");
        }
        if !(self.ev_strength >= 0.0 && self.ev_strength.is_finite()) {
            return bad("ev_strength", self.ev_strength, "a finite strength >= 0");
        }
        if !(self.cutoff > 0.0 && self.cutoff.is_finite()) {
            return bad("cutoff", self.cutoff, "a finite cut-off > 0");
        }
        if !(self.dt > 0.0 && self.dt.is_finite()) {
            return bad("dt", self.dt, "a finite step > 0");
        }
        if self.force_tol.is_nan() || self.force_tol < 0.0 {
            return bad("force_tol", self.force_tol, "a tolerance >= 0");
        }
        Ok(())
    }
}

/// What a relaxation did.
#[derive(Clone, Debug, PartialEq)]
pub struct RelaxReport {
    /// Accepted steps.
    pub steps: usize,
    /// Rejected (halved) trial steps.
    pub rejected: usize,
    /// Total energy `ℰ_h + ℰ_ev + ℰ_wall` before the first and after every accepted step.
    pub energies: Vec<f64>,
    /// Largest point force at the end.
    pub max_force: f64,
    /// Whether `max_force < force_tol` was reached (else the step budget ran out or `Δt` stalled).
    pub converged: bool,
    /// Smallest distance between non-neighbour points (`|i-j| ≥ 2`) within the cut-off at the
    /// end, or the cut-off if no pair is that close.
    pub min_distance: f64,
}

/// Force-shifted cut-off `1/r²`: `(φ(r), φ'(r))` for `r < r_c`.
#[inline]
fn shifted(r: f64, rc: f64) -> (f64, f64) {
    let (ir, irc) = (1.0 / r, 1.0 / rc);
    (ir * ir - irc * irc + 2.0 * (r - rc) * irc * irc * irc, -2.0 * ir * ir * ir + 2.0 * irc * irc * irc)
}

/// A cell list over the bounding box of the points, cells no smaller than the cut-off.
#[derive(Debug, Default)]
struct CellList {
    nc: [usize; 3],
    lo: [f64; 3],
    cs: [f64; 3],
    start: Vec<usize>,
    idx: Vec<usize>,
    cell: Vec<usize>,
    cursor: Vec<usize>,
}

/// At most this many cells per side (memory bound; larger cells stay correct).
const MAX_CELLS_PER_SIDE: usize = 128;
/// At most this many cells per point (bounds the cost of clearing and scanning empty cells).
const CELLS_PER_POINT: f64 = 32.0;

impl CellList {
    fn build(&mut self, x: &[f64], cutoff: f64) {
        let n = x.len() / 3;
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in x.chunks_exact(3) {
            for i in 0..3 {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        }
        // Cells no smaller than the cut-off, nor so small that there are more cells than points.
        let spans: Vec<f64> = (0..3).map(|i| (hi[i] - lo[i]).max(cutoff)).collect();
        let side = cutoff.max((spans[0] * spans[1] * spans[2] / (CELLS_PER_POINT * n as f64)).cbrt());
        for i in 0..3 {
            let span = spans[i];
            self.nc[i] = ((span / side).floor() as usize).clamp(1, MAX_CELLS_PER_SIDE);
            self.cs[i] = span / self.nc[i] as f64;
        }
        self.lo = lo;
        let ncell = self.nc[0] * self.nc[1] * self.nc[2];
        self.start.clear();
        self.start.resize(ncell + 1, 0);
        self.cell.resize(n, 0);
        self.idx.resize(n, 0);
        for (j, p) in x.chunks_exact(3).enumerate() {
            let c = self.cell_index(self.coords(p));
            self.cell[j] = c;
            self.start[c + 1] += 1;
        }
        for c in 0..ncell {
            self.start[c + 1] += self.start[c];
        }
        // Fill in point order (stable): `cursor[c]` is the next free slot of cell c.
        self.cursor.clear();
        self.cursor.extend_from_slice(&self.start[..ncell]);
        for j in 0..n {
            let c = self.cell[j];
            self.idx[self.cursor[c]] = j;
            self.cursor[c] += 1;
        }
    }

    fn coords(&self, p: &[f64]) -> [usize; 3] {
        let mut c = [0; 3];
        for i in 0..3 {
            c[i] = (((p[i] - self.lo[i]) / self.cs[i]).floor().max(0.0) as usize).min(self.nc[i] - 1);
        }
        c
    }

    fn cell_index(&self, c: [usize; 3]) -> usize {
        (c[0] * self.nc[1] + c[1]) * self.nc[2] + c[2]
    }

    /// Call `visit(j, X_i - X_j, r²)` for every `j` with `r² < rc²` that is not `i` or its
    /// neighbour along the same fiber (`fiber_of[i]` numbers the fibers).
    fn neighbours(&self, x: &[f64], fiber_of: &[u32], i: usize, rc2: f64, mut visit: impl FnMut(usize, [f64; 3], f64)) {
        let p = &x[3 * i..3 * i + 3];
        let c = self.coords(p);
        let range = |axis: usize| c[axis].saturating_sub(1)..(c[axis] + 2).min(self.nc[axis]);
        for a in range(0) {
            for b in range(1) {
                for d in range(2) {
                    let cell = self.cell_index([a, b, d]);
                    for &j in &self.idx[self.start[cell]..self.start[cell + 1]] {
                        if i.abs_diff(j) < 2 && fiber_of[i] == fiber_of[j] {
                            continue;
                        }
                        let dx = [p[0] - x[3 * j], p[1] - x[3 * j + 1], p[2] - x[3 * j + 2]];
                        let r2 = dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2];
                        if r2 < rc2 {
                            visit(j, dx, r2);
                        }
                    }
                }
            }
        }
    }
}

/// The relaxation driver with its buffers (no allocation per step after the first).
#[derive(Debug, Default)]
pub struct Relaxer {
    mech: FiberMechanics,
    cells: CellList,
    /// The fiber of each point of the current relaxation.
    fiber_of: Vec<u32>,
    force: Vec<f64>,
    trial: Vec<f64>,
    trial_force: Vec<f64>,
    partial: Vec<[f64; 2]>,
}

impl Relaxer {
    pub fn new() -> Self {
        Self::default()
    }

    /// Add `-∂(ℰ_ev + ℰ_wall)/∂X` into `out`; return `(ℰ_ev + ℰ_wall, min non-neighbour distance)`
    /// (`+∞` energy if a point is not strictly inside the sphere).
    fn excluded_volume(&mut self, x: &[f64], o: &RelaxOptions, out: &mut [f64]) -> (f64, f64) {
        let (rc, eps, radius) = (o.cutoff, o.ev_strength, o.radius);
        if x.chunks_exact(3).any(|p| p[0] * p[0] + p[1] * p[1] + p[2] * p[2] >= radius * radius) {
            return (f64::INFINITY, 0.0);
        }
        self.cells.build(x, rc);
        let (cells, fiber_of) = (&self.cells, self.fiber_of.as_slice());
        let chunks = out.len().div_ceil(3 * CHUNK);
        self.partial.resize(chunks, [0.0; 2]);
        out.par_chunks_mut(3 * CHUNK).zip(self.partial.par_iter_mut()).enumerate().for_each(|(chunk, (f, part))| {
            let (mut energy, mut dmin) = (0.0, rc);
            for local in 0..f.len() / 3 {
                let i = chunk * CHUNK + local;
                let mut g = [0.0; 3];
                cells.neighbours(x, fiber_of, i, rc * rc, |_, dx, r2| {
                    let r = r2.sqrt();
                    let (phi, dphi) = shifted(r, rc);
                    energy += eps * phi;
                    dmin = dmin.min(r);
                    let w = -2.0 * eps * dphi / r;
                    for k in 0..3 {
                        g[k] += w * dx[k];
                    }
                });
                let p = &x[3 * i..3 * i + 3];
                let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                let d = radius - r;
                if d < rc {
                    let (phi, dphi) = shifted(d, rc);
                    energy += eps * phi;
                    if r > 0.0 {
                        // (at the centre the wall force is zero by symmetry)
                        for k in 0..3 {
                            g[k] += eps * dphi * p[k] / r;
                        }
                    }
                }
                for k in 0..3 {
                    f[3 * local + k] += g[k];
                }
            }
            *part = [energy, dmin];
        });
        self.partial.iter().fold((0.0, rc), |(e, d), p| (e + p[0], d.min(p[1])))
    }

    /// Total energy `ℰ_h + ℰ_ev + ℰ_wall` and force `G` (into `out`) at `x`.
    fn evaluate(&mut self, x: &[f64], chains: &Chains, q: Option<&[f64]>, p: &FiberParams, o: &RelaxOptions, out: &mut [f64]) -> Result<(f64, f64), FiberError> {
        let fiber = chains.forces(&mut self.mech, x, q, p, out)?.total();
        let (ev, dmin) = self.excluded_volume(x, o, out);
        Ok((fiber + ev, dmin))
    }

    /// Relax one fiber `x` in place (see the module docs). `x` must start strictly inside the
    /// sphere.
    pub fn relax(&mut self, x: &mut [f64], q_mid: Option<&[f64]>, p: &FiberParams, o: &RelaxOptions) -> Result<RelaxReport, FiberError> {
        let chains = Chains::single(n_points(x)?)?;
        self.relax_chains(x, &chains, q_mid, p, o)
    }

    /// Relax several fibers stored one after the other in `x` in place: each fiber's own energy
    /// plus the excluded volume between all points that are not neighbours along one fiber, so
    /// that no two fibers intersect either. `q_mid` holds the Q of all segments.
    pub fn relax_chains(&mut self, x: &mut [f64], chains: &Chains, q_mid: Option<&[f64]>, p: &FiberParams, o: &RelaxOptions) -> Result<RelaxReport, FiberError> {
        chains.check(x)?;
        let n = chains.points();
        self.fiber_of = chains.fiber_of_points();
        p.validate()?;
        o.validate()?;
        if let Some((index, pt)) = x.chunks_exact(3).enumerate().find(|(_, pt)| pt[0] * pt[0] + pt[1] * pt[1] + pt[2] * pt[2] >= o.radius * o.radius) {
            let distance = (pt[0] * pt[0] + pt[1] * pt[1] + pt[2] * pt[2]).sqrt();
            return Err(FiberError::OutsideSphere { index, distance, radius: o.radius });
        }
        let mut force = std::mem::take(&mut self.force);
        let mut trial = std::mem::take(&mut self.trial);
        let mut trial_force = std::mem::take(&mut self.trial_force);
        force.resize(3 * n, 0.0);
        trial.resize(3 * n, 0.0);
        trial_force.resize(3 * n, 0.0);
        let result = (|| {
            let (mut energy, mut dmin) = self.evaluate(x, chains, q_mid, p, o, &mut force)?;
            let mut report = RelaxReport { steps: 0, rejected: 0, energies: vec![energy], max_force: 0.0, converged: false, min_distance: dmin };
            let mut dt = o.dt;
            let max_force = |f: &[f64]| f.chunks_exact(3).map(|g| (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt()).fold(0.0, f64::max);
            'steps: while report.steps < o.max_steps {
                if max_force(&force) < o.force_tol {
                    report.converged = true;
                    break;
                }
                loop {
                    for ((t, xi), g) in trial.iter_mut().zip(x.iter()).zip(&force) {
                        *t = xi + dt * g;
                    }
                    let (e1, d1) = self.evaluate(&trial, chains, q_mid, p, o, &mut trial_force)?;
                    if e1 <= energy {
                        x.copy_from_slice(&trial);
                        std::mem::swap(&mut force, &mut trial_force);
                        (energy, dmin) = (e1, d1);
                        report.energies.push(energy);
                        report.steps += 1;
                        dt = (1.25 * dt).min(o.dt);
                        break;
                    }
                    report.rejected += 1;
                    dt *= 0.5;
                    if dt < 1e-12 * o.dt {
                        break 'steps;
                    }
                }
            }
            report.max_force = max_force(&force);
            report.converged |= report.max_force < o.force_tol;
            report.min_distance = dmin;
            Ok(report)
        })();
        self.force = force;
        self.trial = trial;
        self.trial_force = trial_force;
        result
    }
}

/// Smallest distance between points that are not neighbours along one fiber (`|i-j| ≥ 2`
/// within a fiber, any pair of different fibers) closer than `cutoff` (cell list), or `None`.
pub fn min_nonneighbour_distance(x: &[f64], chains: &Chains, cutoff: f64) -> Result<Option<f64>, FiberError> {
    chains.check(x)?;
    let fiber_of = chains.fiber_of_points();
    if !(cutoff > 0.0 && cutoff.is_finite()) {
        return Err(FiberError::Parameter { name: "cutoff", value: cutoff, allowed: "a finite cut-off > 0" });
    }
    let mut cells = CellList::default();
    cells.build(x, cutoff);
    let mut best = f64::INFINITY;
    for i in 0..x.len() / 3 {
        cells.neighbours(x, &fiber_of, i, cutoff * cutoff, |_, _, r2| best = best.min(r2));
    }
    Ok(best.is_finite().then(|| best.sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random_walk;

    fn brute_min(x: &[f64]) -> f64 {
        let n = x.len() / 3;
        let mut best = f64::INFINITY;
        for i in 0..n {
            for j in i + 2..n {
                let r2: f64 = (0..3).map(|k| (x[3 * i + k] - x[3 * j + k]).powi(2)).sum();
                best = best.min(r2);
            }
        }
        best.sqrt()
    }

    #[test]
    fn cell_list_min_distance_matches_brute_force() {
        let x = random_walk(1500, 0.05, 0.4, 3).unwrap();
        let d = brute_min(&x);
        assert_eq!(min_nonneighbour_distance(&x, &Chains::single(1500).unwrap(), 0.1).unwrap(), Some(d));
    }

    /// [`Relaxer::evaluate`] of one fiber.
    fn evaluate(r: &mut Relaxer, x: &[f64], p: &FiberParams, o: &RelaxOptions, f: &mut [f64]) -> (f64, f64) {
        let chains = Chains::single(x.len() / 3).unwrap();
        r.fiber_of = chains.fiber_of_points();
        r.evaluate(x, &chains, None, p, o, f).unwrap()
    }

    #[test]
    fn excluded_volume_force_is_minus_fd_gradient() {
        let p = FiberParams { e: 0.0, k: 0.0, beta: 0.0, ds: 0.05 };
        let x = random_walk(300, 0.05, 0.25, 8).unwrap();
        let o = RelaxOptions { radius: 0.25, ev_strength: 1e-4, cutoff: 0.1, ..RelaxOptions::for_fiber(&p, 0.25) };
        let mut r = Relaxer::new();
        let mut f = vec![0.0; x.len()];
        evaluate(&mut r, &x, &p, &o, &mut f);
        let (h, mut err, mut scale) = (1e-7, 0.0f64, 0.0f64);
        let mut tmp = vec![0.0; x.len()];
        for i in 0..x.len() {
            let mut xp = x.clone();
            xp[i] += h;
            let ep = evaluate(&mut r, &xp, &p, &o, &mut tmp).0;
            xp[i] -= 2.0 * h;
            let em = evaluate(&mut r, &xp, &p, &o, &mut tmp).0;
            let g = (ep - em) / (2.0 * h);
            err = err.max((f[i] + g).abs());
            scale = scale.max(g.abs());
        }
        assert!(scale > 0.0 && err / scale < 1e-5, "relative error {}", err / scale);
    }

    #[test]
    fn excluded_volume_does_not_depend_on_thread_count() {
        let p = FiberParams { e: 1e-4, k: 10.0, beta: 0.0, ds: 0.02 };
        let x = random_walk(CHUNK + 700, p.ds, 0.5, 6).unwrap();
        let o = RelaxOptions::for_fiber(&p, 0.5);
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut f = vec![0.0; x.len()];
            let e = pool.install(|| evaluate(&mut Relaxer::new(), &x, &p, &o, &mut f));
            (e, f)
        };
        assert_eq!(run(1), run(3));
    }

    #[test]
    fn relaxation_decreases_energy_and_separates_strands() {
        let p = FiberParams { e: 1e-4, k: 10.0, beta: 0.0, ds: 0.02 };
        let mut x = random_walk(2000, p.ds, 0.5, 1).unwrap();
        let o = RelaxOptions { max_steps: 400, ..RelaxOptions::for_fiber(&p, 0.5) };
        let rep = Relaxer::new().relax(&mut x, None, &p, &o).unwrap();
        assert!(rep.energies.windows(2).all(|w| w[1] <= w[0]));
        assert!(x.chunks_exact(3).all(|q| (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt() < 0.5));
        assert!(brute_min(&x) > 0.5 * p.ds, "min distance {}", brute_min(&x) / p.ds);
    }

    #[test]
    fn the_end_of_one_fiber_repels_the_start_of_the_next() {
        // consecutive in the flat slice but on different fibers: the pair (2, 3) counts
        let x = [0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.2, 0.0, 0.0, 0.2, 0.01, 0.0, 0.3, 0.01, 0.0, 0.4, 0.01, 0.0];
        let two = Chains::from_points(&[3, 3]).unwrap();
        let d = min_nonneighbour_distance(&x, &two, 0.05).unwrap().unwrap();
        assert!((d - 0.01).abs() < 1e-15, "{d}");
        assert_eq!(min_nonneighbour_distance(&x, &Chains::single(6).unwrap(), 0.05).unwrap(), None);
    }

    #[test]
    fn relaxation_separates_crossing_fibers() {
        // two walks from nearby starts cross each other many times; after relaxation no two
        // points of different fibers are closer than half a spacing
        let p = FiberParams { e: 1e-4, k: 10.0, beta: 0.0, ds: 0.02 };
        let a = random_walk(600, p.ds, 0.3, 1).unwrap();
        let b: Vec<f64> = random_walk(600, p.ds, 0.3, 2).unwrap().iter().map(|v| v + 0.013).collect();
        let mut x = [a, b].concat();
        let chains = Chains::from_points(&[600, 600]).unwrap();
        let cross = |x: &[f64]| {
            let mut best = f64::INFINITY;
            for i in 0..600 {
                for j in 600..1200 {
                    best = best.min((0..3).map(|k| (x[3 * i + k] - x[3 * j + k]).powi(2)).sum::<f64>());
                }
            }
            best.sqrt()
        };
        assert!(cross(&x) < 0.3 * p.ds, "the test needs crossing walks: {}", cross(&x) / p.ds);
        let o = RelaxOptions { max_steps: 400, ..RelaxOptions::for_fiber(&p, 0.5) };
        let rep = Relaxer::new().relax_chains(&mut x, &chains, None, &p, &o).unwrap();
        assert!(rep.energies.windows(2).all(|w| w[1] <= w[0]));
        assert!(cross(&x) > 0.5 * p.ds, "closest pair of different fibers {} ds", cross(&x) / p.ds);
    }
}
