//! SplitMix64 (Steele, Lea & Flood, OOPSLA 2014): a tiny, seedable, portable generator, enough
//! for reproducible initial conformations (same seed, same walk, on every platform).

#[derive(Clone, Debug)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform double in `[0, 1)` with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform direction on the unit sphere (Archimedes: z uniform in [-1, 1], azimuth uniform).
    pub fn unit_vector(&mut self) -> [f64; 3] {
        let z = 2.0 * self.next_f64() - 1.0;
        let phi = 2.0 * std::f64::consts::PI * self.next_f64();
        let r = (1.0 - z * z).max(0.0).sqrt();
        [r * phi.cos(), r * phi.sin(), z]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_mean_and_direction_moments() {
        let mut g = SplitMix64::new(7);
        let n = 200_000;
        let mut mean = 0.0;
        let mut zz = 0.0;
        for _ in 0..n {
            mean += g.next_f64();
            let u = g.unit_vector();
            zz += u[2] * u[2];
        }
        // E[U] = 1/2, E[z²] = 1/3; standard errors ~ 6.5e-4 and 6.7e-4.
        assert!((mean / n as f64 - 0.5).abs() < 4e-3);
        assert!((zz / n as f64 - 1.0 / 3.0).abs() < 4e-3);
    }
}
