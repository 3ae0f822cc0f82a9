//! The second-order semi-implicit fiber step (SBDF2; docs/fiber.md, "Time schemes").
//!
//! Write the fiber's motion as `dX/dt = v(X, t)` with `v = S*[u]` the interpolated velocity, and
//! split it at each step with the local linear operator `L = −M_loc H(Xⁿ)` of
//! [`crate::ImplicitStep`]: `v = L X + N`, `N = v − L X` the rest (the active flow, the
//! mismatch `(M − M_loc) F`, the alignment force, the dropped buckling part). SBDF2 treats `L`
//! implicitly and extrapolates `N` linearly in time from the two last steps:
//!
//! ```text
//! (3Xⁿ⁺¹ − 4Xⁿ + Xⁿ⁻¹)/(2Δt) = L Xⁿ⁺¹ + 2Nⁿ − Nⁿ⁻¹,      Nᵏ = vᵏ − L Xᵏ (the same L for both)
//! ```
//!
//! In increments `ΔXⁿ = Xⁿ⁺¹ − Xⁿ` this is
//! `(3/2 I + Δt M_loc H) (ΔXⁿ − ΔXⁿ⁻¹) = Δt (2vⁿ − vⁿ⁻¹) − ΔXⁿ⁻¹`, i.e. the banded solve of
//! [`crate::ImplicitStep`] with the step `2Δt/3` and the velocity
//! `2vⁿ − vⁿ⁻¹ − ΔXⁿ⁻¹/Δt`, plus `ΔXⁿ⁻¹`: one interpolated velocity per step, as every scheme
//! here, and `O(M)` serial work, so bitwise independent of the thread count.
//!
//! Why this and not the first-order step: the first-order step evaluates everything but `L` at
//! `tⁿ`, so a stiff mode, which follows its quasi-static balance with the flow, lags it by one
//! step whatever the mobility model; here the extrapolated `N` is exact for a flow that changes
//! linearly in time, so the lag is second order, also where `M_loc` differs from the true
//! mobility (docs/fiber.md, "Why the implicit step is biased"). Per mode with true mobility
//! `M_k = r M_loc(k)`, the scheme is stable at any Δt for `0 < r < 4/3` (large-Δt roots of
//! `ζ² − 2(1 − r)ζ + (1 − r) = 0`), against `0 < r < 2` for the first-order step.
//!
//! The history (`ΔXⁿ⁻¹`, `vⁿ⁻¹` and the step that made them) is state: a checkpoint saves it
//! ([`Sbdf2Step::history`], [`Sbdf2Step::set_history`]). The first step, a step after the history
//! was cleared, and a step whose Δt differs from the last one (the adaptive ladder) are the
//! first-order step, which starts the history again: one first-order step keeps the scheme
//! second order overall.

use crate::{Chains, FiberError, FiberParams, ImplicitStep, LocalMobility};

/// Work buffers and history of the SBDF2 fiber step.
#[derive(Debug, Default)]
pub struct Sbdf2Step {
    step: ImplicitStep,
    /// `[ΔXⁿ⁻¹ (3N), vⁿ⁻¹ (3N), Δt of that step]`, empty without a history.
    history: Vec<f64>,
    /// The velocity the banded solve sees, then `Xⁿ` (kept to form the new increment).
    work: Vec<f64>,
    start: Vec<f64>,
}

impl Sbdf2Step {
    pub fn new() -> Self {
        Self::default()
    }

    /// `X ← Xⁿ⁺¹` from `X = Xⁿ` and `v = vⁿ = S*[uⁿ](Xⁿ)` (`3N` values each): SBDF2 when the
    /// history is of a step of this `dt` and of this many points, else the first-order step.
    pub fn advance(&mut self, chains: &Chains, x: &mut [f64], v: &[f64], params: &FiberParams, mobility: &LocalMobility, dt: f64) -> Result<(), FiberError> {
        let len = x.len();
        self.start.clear();
        self.start.extend_from_slice(x);
        if self.has_history(len, dt) {
            let (dx_old, v_old) = self.history.split_at(len);
            self.work.clear();
            self.work.extend(v.iter().zip(&v_old[..len]).zip(dx_old).map(|((vn, vo), d)| 2.0 * vn - vo - d / dt));
            chains.advance_implicit(&mut self.step, x, &self.work, params, mobility, 2.0 * dt / 3.0)?;
            for (xi, d) in x.iter_mut().zip(dx_old) {
                *xi += d;
            }
        } else {
            chains.advance_implicit(&mut self.step, x, v, params, mobility, dt)?;
        }
        self.history.resize(2 * len + 1, 0.0);
        let (dx, rest) = self.history.split_at_mut(len);
        for ((d, a), b) in dx.iter_mut().zip(x.iter()).zip(&self.start) {
            *d = a - b;
        }
        rest[..len].copy_from_slice(v);
        rest[len] = dt;
        Ok(())
    }

    fn has_history(&self, len: usize, dt: f64) -> bool {
        self.history.len() == 2 * len + 1 && self.history[2 * len] == dt
    }

    /// The carried history, `[ΔXⁿ⁻¹, vⁿ⁻¹, Δt]` (`6N + 1` values), or empty before the first step.
    pub fn history(&self) -> &[f64] {
        &self.history
    }

    /// Restore a history of [`Sbdf2Step::history`]; empty clears it (the next step is first order).
    pub fn set_history(&mut self, history: &[f64], points: usize) -> Result<(), FiberError> {
        if !history.is_empty() && history.len() != 6 * points + 1 {
            return Err(FiberError::HistoryLayout { len: history.len(), points });
        }
        if let Some(&dt) = history.last() {
            if !(dt > 0.0 && dt.is_finite()) {
                return Err(FiberError::Parameter { name: "history dt", value: dt, allowed: "the positive finite step of the carried SBDF2 history" });
            }
        }
        self.history.clear();
        self.history.extend_from_slice(history);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a linear mode the scheme is the textbook SBDF2: a straight fiber of three points along
    /// x, symmetric about the middle one, whose only motion is the stretching mode
    /// `ẏ = u(t) − λ y` of the end segments' extension `y`, with the local model equal to the
    /// true mobility (`λ = (a/Δs)(K/Δs)`). With `u = cos t` the error at t = 2 falls 4× when Δt
    /// halves (second order), the first-order step's 2× (measured at Δt = 0.02 and 0.01: ratios 3.6
    /// and 2.0).
    #[test]
    fn linear_mode_converges_at_second_order() {
        let ds = 0.1;
        let params = FiberParams { e: 0.0, k: 1.0, beta: 0.0, ds };
        let mobility = LocalMobility { a: 0.05, ell: 0.0 };
        let lambda = (mobility.a / ds) * (params.k / ds);
        let chains = Chains::single(3).unwrap();
        let exact = |t: f64| {
            // y' = cos t − λ y, y(0) = 0.01
            let (c, s) = (lambda / (1.0 + lambda * lambda), 1.0 / (1.0 + lambda * lambda));
            c * t.cos() + s * t.sin() + (0.01 - c) * (-lambda * t).exp()
        };
        let run = |steps: usize, second: bool| {
            let dt = 2.0 / steps as f64;
            let mut x = vec![-ds - 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, ds + 0.01, 0.0, 0.0];
            let mut s = Sbdf2Step::new();
            let mut first = ImplicitStep::new();
            for n in 0..steps {
                let t = n as f64 * dt;
                let y = x[6] - ds;
                // the true velocity: the ends move apart at the mode's rate, the middle stays
                let rate = t.cos() - lambda * y;
                let v = [-rate, 0.0, 0.0, 0.0, 0.0, 0.0, rate, 0.0, 0.0];
                if second {
                    s.advance(&chains, &mut x, &v, &params, &mobility, dt).unwrap();
                } else {
                    chains.advance_implicit(&mut first, &mut x, &v, &params, &mobility, dt).unwrap();
                }
            }
            (x[6] - ds - exact(2.0)).abs()
        };
        for (second, lo, hi) in [(true, 3.5, 4.5), (false, 1.7, 2.3)] {
            let (coarse, fine) = (run(100, second), run(200, second));
            eprintln!("second order {second}: errors {coarse:.3e}, {fine:.3e}, ratio {:.2}", coarse / fine);
            assert!((lo..hi).contains(&(coarse / fine)), "second order {second}: errors {coarse:.3e}, {fine:.3e}");
        }
    }

    /// A change of Δt, and a cleared history, restart with the first-order step: its result is
    /// bitwise the first-order step's.
    #[test]
    fn restarts_with_the_first_order_step() {
        let ds = 0.1;
        let params = FiberParams { e: 0.01, k: 1.0, beta: 0.0, ds };
        let mobility = LocalMobility { a: 0.05, ell: 0.1 };
        let chains = Chains::single(5).unwrap();
        let x0: Vec<f64> = (0..5).flat_map(|p| [p as f64 * ds * 1.02, 0.01 * (p as f64).sin(), 0.0]).collect();
        let v: Vec<f64> = (0..15).map(|i| 0.01 * (i as f64).cos()).collect();
        let first_order = |dt: f64, x: &[f64]| {
            let mut y = x.to_vec();
            chains.advance_implicit(&mut ImplicitStep::new(), &mut y, &v, &params, &mobility, dt).unwrap();
            y
        };
        let mut s = Sbdf2Step::new();
        let mut x = x0.clone();
        s.advance(&chains, &mut x, &v, &params, &mobility, 0.1).unwrap();
        assert_eq!(x, first_order(0.1, &x0));
        let x1 = x.clone();
        s.advance(&chains, &mut x, &v, &params, &mobility, 0.05).unwrap();
        assert_eq!(x, first_order(0.05, &x1), "a new dt restarts");
        let x2 = x.clone();
        s.advance(&chains, &mut x, &v, &params, &mobility, 0.05).unwrap();
        assert_ne!(x, first_order(0.05, &x2), "the same dt continues with SBDF2");
        let x3 = x.clone();
        s.set_history(&[], 5).unwrap();
        s.advance(&chains, &mut x, &v, &params, &mobility, 0.05).unwrap();
        assert_eq!(x, first_order(0.05, &x3), "a cleared history restarts");
        assert!(matches!(s.set_history(&[0.0; 7], 5), Err(FiberError::HistoryLayout { len: 7, points: 5 })));
        let mut bad = s.history().to_vec();
        *bad.last_mut().unwrap() = f64::NAN;
        assert!(matches!(s.set_history(&bad, 5), Err(FiberError::Parameter { name: "history dt", .. })));
    }
}
