//! Unit tests of the closure: known contractions (isotropic Q, identity A), the fourth moment
//! against the contraction, projection and its count, and the field kernel bitwise equal to
//! the point kernel. In their own file because they are as long as the code they test.

use super::*;
use crate::eigen::tests::rotated;
use crate::table::tests::flat_table;

fn closure() -> BinghamClosure {
    BinghamClosure::new(flat_table(), 1e-12).unwrap()
}

#[test]
fn isotropic_q_gives_isotropic_contraction() {
    // S_iso:A = (2A + tr(A) I)/15 for symmetric A.
    let c = closure();
    let q = [1.0 / 3.0, 0.0, 0.0, 1.0 / 3.0, 0.0, 1.0 / 3.0];
    let a = [1.0, 0.2, -0.3, 2.0, 0.5, -1.0];
    let (b, bad) = c.contract_point(&q, &a);
    let tr = a[0] + a[3] + a[5];
    for (k, &(i, j)) in PAIRS.iter().enumerate() {
        let expect = (2.0 * a[k] + if i == j { tr } else { 0.0 }) / 15.0;
        assert!((b[k] - expect).abs() < 1e-16, "{k}: {} vs {expect}", b[k]);
    }
    assert!(!bad);
}

#[test]
fn contraction_with_identity_gives_q() {
    // S_ijkk = Q_ij for any feasible Q, whatever the table (rows sum to μ).
    let c = closure();
    let q = rotated([0.7, 0.2, 0.1], 0.8);
    let (b, _) = c.contract_point(&q, &[1.0, 0.0, 0.0, 1.0, 0.0, 1.0]);
    for k in 0..6 {
        assert!((b[k] - q[k]).abs() < 1e-15);
    }
}

#[test]
fn fourth_moment_matches_contraction() {
    let c = closure();
    let q = rotated([0.5, 0.3, 0.2], 0.4);
    let a = [0.3, -0.1, 0.7, 1.1, 0.2, -0.4];
    let (s, _) = c.fourth_moment_point(&q);
    let (b, _) = c.contract_point(&q, &a);
    let full = |k: usize, l: usize| {
        let idx = PAIRS.iter().position(|&p| p == (k.min(l), k.max(l))).unwrap();
        a[idx]
    };
    for (d, &(i, j)) in PAIRS.iter().enumerate() {
        let sum: f64 = (0..9).map(|kl| s[(i * 3 + j) * 9 + kl] * full(kl / 3, kl % 3)).sum();
        assert!((sum - b[d]).abs() < 1e-15);
    }
}

#[test]
fn contract_projecting_replaces_only_infeasible_q_by_its_projection() {
    let c = closure();
    let m = 2;
    let good = rotated([0.5, 0.3, 0.2], 0.3);
    let bad = rotated([0.6, 0.45, -0.05], 0.7);
    let mut q = vec![0.0; 6 * m];
    for k in 0..6 {
        q[k * m] = good[k];
        q[k * m + 1] = bad[k];
    }
    let a = vec![0.1; 6 * m];
    let mut out = vec![0.0; 6 * m];
    assert_eq!(c.contract_projecting(&mut q, &a, &mut out).unwrap(), 1);
    let expect = rotated([0.575, 0.425, 0.0], 0.7);
    for k in 0..6 {
        assert_eq!(q[k * m], good[k]);
        assert!((q[k * m + 1] - expect[k]).abs() < 1e-14, "{k}: {} vs {}", q[k * m + 1], expect[k]);
    }
    // the projected state is feasible: a second call projects nothing
    assert_eq!(c.contract_projecting(&mut q, &a, &mut out).unwrap(), 0);
}

#[test]
fn infeasible_points_are_projected_and_counted() {
    let c = closure();
    let m = 5;
    let pts = [
        rotated([0.5, 0.3, 0.2], 0.3),
        rotated([0.7, 0.4, -0.1], 0.3),   // negative eigenvalue
        rotated([0.5, 0.3, 0.3], 1.0),    // trace 1.1
        rotated([0.6, 0.4, -1e-14], 0.2), // within tolerance
        rotated([0.6, 0.4, -1e-14], 0.2),
    ];
    let mut q = vec![0.0; 6 * m];
    for (p, qp) in pts.iter().enumerate() {
        for k in 0..6 {
            q[k * m + p] = qp[k];
        }
    }
    let a = vec![1.0; 6 * m];
    let mut out = vec![0.0; 6 * m];
    assert_eq!(c.contract(&q, &a, &mut out).unwrap(), 2);
    // Projection of (0.7, 0.4, -0.1): θ = 0.05 -> (0.65, 0.35, 0), trace 1.
    let (b, bad) = c.contract_point(&pts[1], &[1.0, 0.0, 0.0, 1.0, 0.0, 1.0]);
    assert!(bad);
    let p = rotated([0.65, 0.35, 0.0], 0.3);
    for k in 0..6 {
        assert!((b[k] - p[k]).abs() < 1e-15);
    }
}

#[test]
fn contract_many_equals_separate_contractions() {
    let c = closure();
    let m = 3000; // more than one chunk
    let mut q = vec![0.0; 6 * m];
    let mut a = vec![0.0; 12 * m];
    for p in 0..m {
        let qp = rotated([0.5, 0.3, 0.2], p as f64 * 1e-3);
        for k in 0..6 {
            q[k * m + p] = qp[k];
            a[k * m + p] = (p + k) as f64 * 1e-3;
            a[6 * m + k * m + p] = ((p * k) % 7) as f64;
        }
    }
    let mut both = vec![0.0; 12 * m];
    c.contract_many(&q, &a, &mut both).unwrap();
    let mut one = vec![0.0; 6 * m];
    for f in 0..2 {
        c.contract(&q, &a[6 * m * f..6 * m * (f + 1)], &mut one).unwrap();
        assert_eq!(&both[6 * m * f..6 * m * (f + 1)], &one[..]);
    }
}

/// A table with random coefficients on the triangle i + j <= 5 (degree 4 per variable plus a
/// zero square corner), on uneven patches, so lanes land in different patches.
fn random_table() -> MomentTable {
    let n = 6;
    let (rb, sb) = ([0.0, 0.3, 0.7, 0.95, 1.0], [0.0, 0.45, 0.8, 1.0]);
    let mut seed = 7u64;
    let coeffs: Vec<f64> = (0..4 * 3 * 3 * n * n)
        .map(|t| {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let (i, j) = ((t / n) % n, t % n);
            if i + j <= 5 { 1e-2 * ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) } else { 0.0 }
        })
        .collect();
    MomentTable::new(&rb, &sb, n - 1, &coeffs).unwrap()
}

#[test]
fn field_kernel_equals_point_kernel_bitwise() {
    // Runs of nearby Q (lanes sharing a patch) and scattered Q (lanes in different patches),
    // a length that leaves a partial last vector, and infeasible points.
    let c = BinghamClosure::new(random_table(), 1e-12).unwrap();
    let m = 4099;
    let mut q = vec![0.0; 6 * m];
    let mut a = vec![0.0; 12 * m];
    for p in 0..m {
        let t = p as f64;
        let (l1, l2) = if p % 64 < 32 { (0.5 + 1e-4 * (t * 0.01).sin(), 0.3) } else { (0.34 + 0.6 * ((t * 0.77).sin() * 0.5 + 0.5), 0.1 + 0.1 * (t * 1.3).cos()) };
        let l3 = if p % 97 == 5 { -0.05 } else { 1.0 - l1 - l2 };
        let qp = rotated([l1, l2.min(l1), l3], t * 0.37);
        for k in 0..6 {
            q[k * m + p] = qp[k];
            a[k * m + p] = (t * 0.1 + k as f64).sin();
            a[6 * m + k * m + p] = (t * 0.2 - k as f64).cos();
        }
    }
    let mut out = vec![0.0; 12 * m];
    let mut projected_q = q.clone();
    let count = c.contract_projecting(&mut projected_q, &a, &mut out).unwrap();
    let mut expect_count = 0;
    for p in 0..m {
        let qp: [f64; 6] = std::array::from_fn(|k| q[k * m + p]);
        for f in 0..2 {
            let ap: [f64; 6] = std::array::from_fn(|k| a[6 * m * f + k * m + p]);
            let (b, bad) = c.contract_point(&qp, &ap);
            for k in 0..6 {
                assert_eq!(out[6 * m * f + k * m + p].to_bits(), b[k].to_bits(), "point {p}, field {f}, component {k}");
            }
            expect_count += (bad && f == 0) as usize;
        }
    }
    assert_eq!(count, expect_count);
    assert!(count > 30);
}

#[test]
fn non_finite_q_is_counted() {
    let c = closure();
    let mut q = rotated([0.5, 0.3, 0.2], 0.1);
    q[1] = f64::NAN;
    let (b, bad) = c.contract_point(&q, &[1.0; 6]);
    assert!(bad && b.iter().all(|x| x.is_nan()));
}

#[test]
fn wrong_lengths_are_rejected() {
    let c = closure();
    let mut out = vec![0.0; 12];
    let err = c.contract(&[0.0; 12], &[0.0; 6], &mut out).unwrap_err();
    assert!(matches!(err, ClosureError::Length { name: "a", .. }));
}

#[test]
fn full_tensors_give_the_field_kernels_bits_and_name_the_first_bad_tensor() {
    // more than one chunk, and a last chunk that is not a whole number of vectors
    let c = closure();
    let m = 2 * CHUNK + 37;
    let (mut q6, mut a6) = (vec![0.0; 6 * m], vec![0.0; 6 * m]);
    for p in 0..m {
        let t = p as f64 * 0.37;
        let mu0 = 0.4 + 0.5 * (0.5 + 0.5 * t.sin());
        let mu1 = (1.0 - mu0) * (0.5 + 0.4 * (1.3 * t).cos());
        let q = rotated([mu0, mu1, 1.0 - mu0 - mu1], t);
        for k in 0..6 {
            q6[k * m + p] = q[k];
            a6[k * m + p] = (t * (k + 1) as f64).cos();
        }
    }
    let full = |x: &[f64]| -> Vec<f64> {
        let mut out = Vec::with_capacity(9 * m);
        for p in 0..m {
            for (i, j) in (0..3).flat_map(|i| (0..3).map(move |j| (i, j))) {
                out.push(x[PAIRS.iter().position(|&pair| pair == (i.min(j), i.max(j))).unwrap() * m + p]);
            }
        }
        out
    };
    let (q9, a9) = (full(&q6), full(&a6));
    let mut out6 = vec![0.0; 6 * m];
    let mut out9 = vec![f64::NAN; 9 * m];
    assert_eq!(c.contract(&q6, &a6, &mut out6).unwrap(), c.contract_tensors(&q9, &a9, &mut out9).unwrap());
    assert_eq!(full(&out6), out9);
    // an asymmetric A in the second chunk and a NaN Q in the third: the first is named
    let (mut bad_a, mut bad_q) = (a9.clone(), q9.clone());
    bad_a[9 * (CHUNK + 5) + 1] += 1e-6;
    bad_q[9 * (2 * CHUNK + 3)] = f64::NAN;
    let err = c.contract_tensors(&bad_q, &bad_a, &mut out9).unwrap_err();
    assert!(matches!(err, ClosureError::NotSymmetric { name: "A", index, .. } if index == CHUNK + 5), "{err}");
}
