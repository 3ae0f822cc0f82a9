//! The patch lookup along one variable of the table: breakpoints with a uniform grid over
//! [0, 1] that maps a coordinate to its patch without a search. Apart from the table because it
//! knows nothing of the moments or the series, only of one sorted set of breakpoints.

use super::MAX_LANES;
use crate::simd::Real;

/// Bounds of the uniform lookup grid that maps a coordinate to its patch without a search:
/// the grid is refined (by powers of two, so that `x * cells` is exact) until no cell holds more
/// than one breakpoint, which makes the lookup one branch-free step; past the largest size, a
/// cell may hold several and the lookup walks them.
const MIN_CELLS: usize = 1024;
const MAX_CELLS: usize = 1 << 16;

/// Breakpoints of one variable with a uniform lookup grid over [0, 1].
#[derive(Debug, Clone)]
pub(super) struct Axis {
    breaks: Vec<f64>,
    /// `breaks[i + 1]`, and infinity for the last patch, so the step past it is never taken.
    next: Vec<f64>,
    /// `2 / (breaks[i + 1] - breaks[i])`, so the lookup needs no division.
    scale: Vec<f64>,
    /// `first[c]`: the patch containing `c / cells`.
    first: Vec<u16>,
    cells: usize,
    /// Every cell meets at most two patches (one step from `first` suffices).
    one_step: bool,
}

impl Axis {
    pub(super) fn new(breaks: &[f64]) -> Self {
        let last = breaks.len() - 2;
        let patch_of = |x: f64| (breaks.partition_point(|&v| v <= x).clamp(1, last + 1) - 1) as u16;
        let mut cells = MIN_CELLS;
        let (first, one_step) = loop {
            let first: Vec<u16> = (0..=cells).map(|c| patch_of(c as f64 / cells as f64)).collect();
            let one_step = first.windows(2).all(|w| w[1] <= w[0] + 1);
            if one_step || cells == MAX_CELLS {
                break (first[..cells].to_vec(), one_step);
            }
            cells *= 2;
        };
        let scale = breaks.windows(2).map(|w| 2.0 / (w[1] - w[0])).collect();
        let next = (0..=last).map(|i| if i < last { breaks[i + 1] } else { f64::INFINITY }).collect();
        Axis { breaks: breaks.to_vec(), next, scale, first, cells, one_step }
    }

    pub(super) fn patches(&self) -> usize {
        self.breaks.len() - 1
    }

    /// Patch index and local coordinate in [-1, 1] of every lane of `x` (in [0, 1]).
    #[inline(always)]
    pub(super) fn locate<T: Real>(&self, x: T) -> ([usize; MAX_LANES], T) {
        // The lookup cell of x clamped into [0, 1] (a NaN to 0); exact, `cells` being a power of 2.
        let cell = x.max(T::splat(0.0)).min(T::splat(1.0)) * self.cells as f64;
        let (mut patch, mut lo, mut scale) = ([0usize; MAX_LANES], [0.0; MAX_LANES], [0.0; MAX_LANES]);
        for l in 0..T::LANES {
            let (xl, cl) = (x.lane(l), cell.lane(l));
            // SAFETY: 0 <= cl <= cells, finite, so the conversion is exact and in range.
            let c = (unsafe { cl.to_int_unchecked::<u32>() } as usize).min(self.cells - 1);
            let mut i = self.first[c] as usize;
            if self.one_step {
                i += (xl >= self.next[i]) as usize;
            } else {
                while xl >= self.next[i] {
                    i += 1;
                }
            }
            (patch[l], lo[l], scale[l]) = (i, self.breaks[i], self.scale[i]);
        }
        // SAFETY: `T::LANES <= MAX_LANES` values.
        let (lo, scale) = unsafe { (T::load(lo.as_ptr()), T::load(scale.as_ptr())) };
        (patch, ((x - lo) * scale - 1.0).clamp(-1.0, 1.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookup_finds_the_patch_of_every_coordinate() {
        // A mesh graded like the shipped one (one step from the grid suffices) and one with two
        // breakpoints inside one cell of the finest grid (the lookup walks).
        let graded: Vec<f64> = (0..=8).map(|i| i as f64 * 0.75 / 8.0).chain((1..18).map(|k| 1.0 - 0.25 * 0.5f64.powf(k as f64 / 2.0))).chain([1.0]).collect();
        let steep = vec![0.0, 0.3, 0.5, 0.5 + 1e-6, 0.5 + 2e-6, 0.9999, 0.99999, 1.0];
        for (breaks, one_step) in [(graded, true), (steep, false)] {
            let axis = Axis::new(&breaks);
            assert_eq!(axis.one_step, one_step);
            let probes = (0..=20000).map(|k| 1.0 - (k as f64 / 20000.0).powi(4)).chain((0..=100).map(|k| 0.5 + k as f64 * 3e-8)).chain(breaks.iter().copied());
            for x in probes {
                let (i, local) = axis.locate(x);
                let i = i[0];
                assert!(breaks[i] <= x && (x < breaks[i + 1] || i == breaks.len() - 2), "{x} -> {i}");
                assert!((-1.0..=1.0).contains(&local));
            }
            let (i, local) = axis.locate(f64::NAN);
            assert!(i[0] == 0 && local.is_nan());
        }
    }
}
