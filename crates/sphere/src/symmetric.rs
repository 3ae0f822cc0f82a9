//! The reflection group `G = Z₂³` of the centred sphere in the periodic box, and the marker set
//! invariant under it.
//!
//! `g ∈ 0..8` is a bit mask: bit `a` set means coordinate `a` is negated. The box, the MAC grid,
//! the even kernels and the centred sphere are invariant under every `g`, so on a marker set
//! invariant under `G` the mobility matrices commute with the reflections and split into one
//! block per character `χ_p(g) = (-1)^{|p ∧ g|}`, `p ∈ 0..8` (see `crate::blocks`).
//!
//! The set: one open octant (`x, y, z > 0`) divided into `N₀` cells of equal area in latitude
//! bands (the band heights in `z` are proportional to their cell counts, as area on the sphere is
//! uniform in `z`), one marker in each cell (at the root mean square of its `z` range and the
//! middle of its azimuth range), and the 7 mirror images of those. Each marker is half a cell from the mirror
//! planes, so its images are about a spacing away, as its neighbours are. All `8 N₀` cells have
//! the same area, so the equal area weights are exact cell areas.

use crate::markers::check_radius;
use crate::{Markers, SphereError};

/// The order of the group.
pub(crate) const GROUP: usize = 8;

/// `χ_q(g) = (-1)^{|q ∧ g|}`: the character `q` of the reflection `g`.
pub(crate) fn sign(q: usize, g: usize) -> f64 {
    if (q & g).count_ones() % 2 == 0 {
        1.0
    } else {
        -1.0
    }
}

/// Unit vectors of the `n0` cell centres of the open octant, point-major.
fn octant_cells(n0: usize) -> Vec<f64> {
    let cell = std::f64::consts::FRAC_PI_2 / n0 as f64; // area of one cell on the unit sphere
    // bands of about one cell side in colatitude; the cumulative cell count above the colatitude
    // θ is the area fraction 1 - cos θ of the octant, rounded, so the counts add up to n0
    let bands = ((std::f64::consts::FRAC_PI_2 / cell.sqrt()).round() as usize).max(1);
    let above = |b: usize| -> usize {
        if b == bands {
            n0
        } else {
            ((1.0 - (b as f64 * std::f64::consts::FRAC_PI_2 / bands as f64).cos()) * n0 as f64).round() as usize
        }
    };
    let mut out = Vec::with_capacity(3 * n0);
    for b in 0..bands {
        let (first, last) = (above(b), above(b + 1));
        let k = last - first;
        // the band's z range is [lo, hi]; the markers sit at its root mean square, so that the
        // equal weights integrate z² (and every quadratic) exactly
        let (lo, hi) = (1.0 - last as f64 / n0 as f64, 1.0 - first as f64 / n0 as f64);
        let z = ((hi * hi + hi * lo + lo * lo) / 3.0).sqrt();
        let r = (1.0 - z * z).max(0.0).sqrt();
        for m in 0..k {
            let phi = (m as f64 + 0.5) * std::f64::consts::FRAC_PI_2 / k as f64;
            out.extend_from_slice(&[r * phi.cos(), r * phi.sin(), z]);
        }
    }
    debug_assert_eq!(out.len(), 3 * n0);
    out
}

impl Markers {
    /// The reflection-symmetric set with `n0` markers per octant (`8 n0` in all), ordered by
    /// reflection: marker `g n0 + i` is octant marker `i` reflected by `g`.
    pub fn symmetric(radius: f64, n0: usize) -> Result<Self, SphereError> {
        check_radius(radius)?;
        if n0 == 0 {
            return Err(SphereError::Invalid { name: "marker count", value: "0".into(), allowed: "at least 8 (one per octant)".into() });
        }
        let cells = octant_cells(n0);
        let mut normals = Vec::with_capacity(GROUP * cells.len());
        for g in 0..GROUP {
            for p in cells.chunks_exact(3) {
                normals.extend((0..3).map(|a| sign(1 << a, g) * p[a]));
            }
        }
        Ok(Markers::from_normals(radius, normals, Some(n0)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_set_is_mapped_onto_itself_by_every_reflection_and_keeps_off_the_mirror_planes() {
        let m = Markers::symmetric(1.3, 200).unwrap();
        let n0 = 200;
        assert_eq!(m.len(), 8 * n0);
        let spacing = m.mean_spacing();
        for i in 0..n0 {
            let p = &m.points[3 * i..3 * i + 3];
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            assert!((r - 1.3).abs() < 1e-14);
            // at least a third of the spacing from each mirror plane (by construction half a cell)
            assert!(p.iter().all(|&c| c > spacing / 3.0), "marker {i} at {p:?}, spacing {spacing}");
            for g in 0..GROUP {
                for a in 0..3 {
                    assert_eq!(m.points[3 * (g * n0 + i) + a], sign(1 << a, g) * p[a]);
                }
            }
        }
    }

    #[test]
    fn mean_spacing_matches_the_fibonacci_lattice_of_the_same_count_and_quadrature_is_second_order() {
        // on the unit sphere with the equal weights: odd functions integrate to zero exactly (the
        // symmetry), quadratics exactly (the band heights), ∫ x²y² dA = 4π/15 and ∫ z⁴ dA = 4π/5
        // to second order in the cell size (midpoint rule on equal-area cells): the error falls
        // about 4x when N grows 4x
        let pi = std::f64::consts::PI;
        let errs: Vec<(f64, f64)> = [250usize, 1000]
            .iter()
            .map(|&n0| {
                let m = Markers::symmetric(1.0, n0).unwrap();
                let quad = |f: &dyn Fn(&[f64]) -> f64| m.points.chunks_exact(3).map(f).sum::<f64>() * m.area;
                let fib = Markers::fibonacci(1.0, m.len()).unwrap();
                let (s, sf) = (m.mean_spacing(), fib.mean_spacing());
                assert!((s / sf - 1.0).abs() < 0.05, "mean spacing {s} against the Fibonacci lattice's {sf}");
                assert!(quad(&|p| p[0] * p[1] * p[2]).abs() < 1e-13);
                for a in 0..3 {
                    assert!((quad(&|p| p[a] * p[a]) - 4.0 * pi / 3.0).abs() < 1e-12, "∫ x_{a}² dA");
                }
                ((quad(&|p| p[0] * p[0] * p[1] * p[1]) - 4.0 * pi / 15.0).abs(), (quad(&|p| p[2].powi(4)) - 4.0 * pi / 5.0).abs())
            })
            .collect();
        let order = |a: f64, b: f64| (a / b).ln() / 4f64.ln();
        assert!(order(errs[0].0, errs[1].0) > 0.8 && errs[1].0 < 1e-3, "x²y² errors {errs:?}");
        assert!(order(errs[0].1, errs[1].1) > 0.8 && errs[1].1 < 1e-3, "z⁴ errors {errs:?}");
    }
}
