//! Reproducible random walks inside a sphere: the raw initial conformation before relaxation.

use crate::{Chains, FiberError, SplitMix64};

/// Tries per step before falling back to a step towards the centre.
const TRIES: usize = 1000;

/// A random walk of `n_points` points with steps of exactly `ds` inside the sphere of `radius`
/// centred at the origin, reproducible from `seed` (SplitMix64).
///
/// The walk starts at the origin. Each step draws a uniform direction and rejects it if the new
/// point would lie farther than `radius - ds` from the centre (so the soft wall of the relaxation
/// starts finite) or if it turns back by more than 120° (`u·u_prev < -1/2`, so `X_{m+1}` is at
/// least `ds` from `X_{m-1}`). After 1000 rejections it steps towards the centre.
pub fn random_walk(n_points: usize, ds: f64, radius: f64, seed: u64) -> Result<Vec<f64>, FiberError> {
    random_walk_from([0.0; 3], n_points, ds, radius, seed)
}

/// Fraction of the radius within which [`random_walks`] starts its fibers.
pub const START_BALL: f64 = 0.5;

/// Several fibers' walks, one after the other in one slice, with their [`Chains`]. One fiber
/// is exactly [`random_walk`] (from the centre, with `seed`). Several start at points drawn
/// uniformly in the ball of radius `START_BALL · radius` (so that the fibers begin apart, as
/// chromosome territories, instead of all at the centre), each walk with its own seed; all
/// draws come from one SplitMix64 stream of `seed`.
pub fn random_walks(points: &[usize], ds: f64, radius: f64, seed: u64) -> Result<(Vec<f64>, Chains), FiberError> {
    let chains = Chains::from_points(points)?;
    if points.len() == 1 {
        return Ok((random_walk(points[0], ds, radius, seed)?, chains));
    }
    let mut rng = SplitMix64::new(seed);
    let mut x = Vec::with_capacity(3 * chains.points());
    for &n in points {
        let start = loop {
            let p = [0, 1, 2].map(|_| START_BALL * radius * (2.0 * rng.next_f64() - 1.0));
            if p[0] * p[0] + p[1] * p[1] + p[2] * p[2] <= (START_BALL * radius).powi(2) {
                break p;
            }
        };
        x.extend(random_walk_from(start, n, ds, radius, rng.next_u64())?);
    }
    Ok((x, chains))
}

/// [`random_walk`] from `start` (inside the sphere by at least `ds`).
fn random_walk_from(start: [f64; 3], n_points: usize, ds: f64, radius: f64, seed: u64) -> Result<Vec<f64>, FiberError> {
    if n_points < 3 {
        return Err(FiberError::TooFewPoints { n: n_points });
    }
    if !(ds > 0.0 && ds.is_finite()) {
        return Err(FiberError::Parameter { name: "ds", value: ds, allowed: "a finite spacing > 0" });
    }
    if !(radius > 4.0 * ds && radius.is_finite()) {
        return Err(FiberError::SphereTooSmall { radius, ds });
    }
    let mut rng = SplitMix64::new(seed);
    let limit2 = (radius - ds) * (radius - ds);
    let mut x = Vec::with_capacity(3 * n_points);
    let mut p = start;
    let mut prev: Option<[f64; 3]> = None;
    x.extend_from_slice(&p);
    for _ in 1..n_points {
        let mut step = None;
        for _ in 0..TRIES {
            let u = rng.unit_vector();
            let q = [p[0] + ds * u[0], p[1] + ds * u[1], p[2] + ds * u[2]];
            let inside = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] <= limit2;
            let turn_ok = prev.is_none_or(|v| v[0] * u[0] + v[1] * u[1] + v[2] * u[2] >= -0.5);
            if inside && turn_ok {
                step = Some(u);
                break;
            }
        }
        let u = step.unwrap_or_else(|| {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            [-p[0] / r, -p[1] / r, -p[2] / r]
        });
        p = [p[0] + ds * u[0], p[1] + ds * u[1], p[2] + ds * u[2]];
        prev = Some(u);
        x.extend_from_slice(&p);
    }
    Ok(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn walk_has_unit_steps_stays_inside_and_is_reproducible() {
        let (ds, r) = (0.05, 0.5);
        let x = random_walk(2000, ds, r, 11).unwrap();
        assert_eq!(x, random_walk(2000, ds, r, 11).unwrap());
        assert_ne!(x, random_walk(2000, ds, r, 12).unwrap());
        for (m, p) in x.chunks_exact(3).enumerate() {
            assert!((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() <= r - ds + 1e-12);
            if m > 0 {
                let q = &x[3 * (m - 1)..3 * m];
                let l = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                assert!((l - ds).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn several_walks_start_apart_inside_the_start_ball() {
        let (ds, r) = (0.02, 1.0);
        let (x, chains) = random_walks(&[300, 200, 300], ds, r, 5).unwrap();
        assert_eq!(chains.offsets(), &[0, 300, 500, 800]);
        assert_eq!(random_walks(&[300, 200, 300], ds, r, 5).unwrap().0, x);
        assert_eq!(random_walks(&[300], ds, r, 5).unwrap().0, random_walk(300, ds, r, 5).unwrap());
        let starts: Vec<&[f64]> = chains.offsets()[..3].iter().map(|&o| &x[3 * o..3 * o + 3]).collect();
        for (i, s) in starts.iter().enumerate() {
            assert!(s.iter().map(|v| v * v).sum::<f64>().sqrt() <= START_BALL * r);
            for t in &starts[i + 1..] {
                assert!(s.iter().zip(t.iter()).map(|(a, b)| (a - b) * (a - b)).sum::<f64>() > 0.0);
            }
        }
        for p in x.chunks_exact(3) {
            assert!((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() <= r - ds + 1e-12);
        }
    }
}
