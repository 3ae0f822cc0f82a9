//! Reproducible random walks inside a sphere: the raw initial conformation before relaxation.

use crate::{FiberError, SplitMix64};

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
    let mut p = [0.0f64; 3];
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
}
