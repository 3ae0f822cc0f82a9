//! The fitted Bingham closure as the engine's [`Closure`].

use crate::Closure;
use activefiber_closure::BinghamClosure;

impl Closure for BinghamClosure {
    fn contract(&self, q: &mut [f64], a: &[f64], out: &mut [f64]) -> usize {
        self.contract_projecting(q, a, out).expect("the stepper sizes every field as 6 n³")
    }
}
