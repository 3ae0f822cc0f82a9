"""Bingham closure: shipped fit against the ground truth, identities, covariance, projection."""

import numpy as np
import pytest

from activefiber.tensors import SYM_INDEX

from activefiber import closure
from activefiber.closure import table, truth


def rotations(rng, m):
    q, r = np.linalg.qr(rng.normal(size=(m, 3, 3)))
    return q * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]


def eigenframe_tensor(s):
    """Full eigenframe tensors (m, 3, 3, 3, 3) from S_iijj (m, 3, 3)."""
    m = s.shape[0]
    out = np.zeros((m, 3, 3, 3, 3))
    for i in range(3):
        for j in range(3):
            if i == j:
                out[:, i, i, i, i] = s[:, i, i]
            else:
                out[:, i, i, j, j] = out[:, i, j, i, j] = out[:, i, j, j, i] = s[:, i, j]
    return out


def feasible_points(rng):
    """Ordered eigenvalues over the feasible set: interior, edges, isotropic corner, near-uniaxial."""
    r = np.concatenate([rng.random(60), 1 - 10 ** rng.uniform(-5, -1, 20), np.linspace(0, 0.99, 12),
                        np.linspace(0, 0.99, 12), 1e-5 * rng.random(6)])
    s = np.concatenate([rng.random(80), np.zeros(12), np.ones(12), rng.random(6)])
    mu1, mu2, mu3 = table.from_square(r, s)
    for top in (0.98, 0.995):
        m3 = np.linspace((1 - top) / 2, 1e-5, 12)
        mu1 = np.concatenate([mu1, np.full(12, top)])
        mu2 = np.concatenate([mu2, 1 - top - m3])
        mu3 = np.concatenate([mu3, m3])
    keep = mu3 < 1 / 3 - 1e-12
    return mu1[keep], mu2[keep], mu3[keep]


def test_fourth_moment_matches_ground_truth_within_1e_10():
    rng = np.random.default_rng(5)
    mu1, mu2, mu3 = feasible_points(rng)
    rot = rotations(rng, mu1.size)
    q = np.einsum("mia,ma,mja->mij", rot, np.stack([mu1, mu2, mu3], 1), rot)
    exact = np.einsum("mia,mjb,mkc,mld,mabcd->mijkl", rot, rot, rot, rot,
                      eigenframe_tensor(truth.eigenframe_moments(mu1, mu2)))
    s, projected = closure.fourth_moment(q, return_projected=True)
    assert projected == 0
    assert np.abs(s - exact).max() <= 1e-10


def test_isotropic_value_is_exact():
    d = np.eye(3)
    iso = (np.einsum("ij,kl->ijkl", d, d) + np.einsum("ik,jl->ijkl", d, d)
           + np.einsum("il,jk->ijkl", d, d)) / 15
    assert np.abs(closure.fourth_moment(np.eye(3) / 3) - iso).max() <= 3e-17


def test_trace_identities_hold_to_round_off():
    rng = np.random.default_rng(7)
    mu = rng.dirichlet([0.5, 0.5, 0.5], 40)
    rot = rotations(rng, 40)
    q = np.einsum("mia,ma,mja->mij", rot, mu, rot)
    s = closure.fourth_moment(q)
    assert np.abs(np.einsum("miikl->mkl", s) - q).max() <= 1e-15
    assert np.abs(np.einsum("mijkk->mij", s) - q).max() <= 1e-15
    assert np.abs(closure.contract(q, np.broadcast_to(np.eye(3), q.shape)) - q).max() <= 1e-15


def test_rotation_covariance():
    rng = np.random.default_rng(11)
    mu = rng.dirichlet([1.0, 1.0, 1.0], 30)
    rot, spin = rotations(rng, 30), rotations(rng, 30)
    q = np.einsum("mia,ma,mja->mij", rot, mu, rot)
    q_rot = np.einsum("mia,mab,mjb->mij", spin, q, spin)
    s, s_rot = closure.fourth_moment(q), closure.fourth_moment(q_rot)
    expect = np.einsum("mia,mjb,mkc,mld,mabcd->mijkl", spin, spin, spin, spin, s)
    assert np.abs(s_rot - expect).max() <= 1e-14


def test_contract_equals_full_tensor_contraction_with_leading_shape():
    rng = np.random.default_rng(13)
    mu = rng.dirichlet([1.0, 1.0, 1.0], 6)
    rot = rotations(rng, 6)
    q = np.einsum("mia,ma,mja->mij", rot, mu, rot).reshape(2, 3, 3, 3)
    a = rng.normal(size=(2, 3, 3, 3))
    a = a + np.swapaxes(a, -1, -2)
    s = closure.fourth_moment(q)
    assert s.shape == (2, 3, 3, 3, 3, 3)
    b = closure.contract(q, a)
    assert b.shape == a.shape
    assert np.abs(b - np.einsum("...ijkl,...kl->...ij", s, a)).max() <= 1e-14


def test_engine_matches_numpy_reference_evaluator():
    rng = np.random.default_rng(17)
    mu = -np.sort(-rng.dirichlet([1.0, 1.0, 1.0], 50), axis=1)
    ref = table.Table.load().moments(mu[:, 0], mu[:, 1], mu[:, 2])
    s = closure.fourth_moment(np.einsum("ma,ab->mab", mu, np.eye(3)))
    got = np.stack([[s[:, i, i, j, j] for j in range(3)] for i in range(3)], -1).transpose(1, 0, 2)
    assert np.abs(got - ref).max() <= 1e-14


def test_infeasible_q_are_projected_and_counted():
    rng = np.random.default_rng(19)
    rot = rotations(rng, 4)
    mu = np.array([[0.7, 0.4, -0.1], [0.5, 0.3, 0.3], [0.6, 0.4, -1e-13], [0.5, 0.3, 0.2]])
    q = np.einsum("mia,ma,mja->mij", rot, mu, rot)
    s, projected = closure.fourth_moment(q, return_projected=True)
    assert projected == 2  # negative eigenvalue, trace 1.1; -1e-13 is within the tolerance
    # Euclidean projections onto the simplex: (0.65, 0.35, 0) and (0.4667, 0.2667, 0.2667).
    proj = np.array([[0.65, 0.35, 0.0], [0.5 - 0.1 / 3, 0.3 - 0.1 / 3, 0.3 - 0.1 / 3]])
    q_proj = np.einsum("mia,ma,mja->mij", rot[:2], proj, rot[:2])
    assert np.abs(s[:2] - closure.fourth_moment(q_proj)).max() <= 1e-14
    assert np.abs(np.einsum("miikl->mkl", s[:2]) - q_proj).max() <= 1e-15


def test_nonsymmetric_non_finite_or_complex_input_raises_naming_the_tensor():
    q = np.stack([np.eye(3) / 3] * 3)
    a = np.zeros((3, 3, 3))
    a[2] = np.arange(9.0).reshape(3, 3)
    with pytest.raises(ValueError, match=r"A: tensor 2 is not symmetric \(max \|A - Aᵀ\| = 4"):
        closure.contract(q, a)
    bad = q.copy()
    bad[1, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"Q: element \(1, 0, 0\) is nan; expected finite values"):
        closure.contract(bad, np.zeros_like(q))
    with pytest.raises(ValueError, match=r"Q: element \(1, 0, 0\) is nan; expected finite values"):
        closure.fourth_moment(bad)
    with pytest.raises(ValueError, match="Q: complex values are not allowed"):
        closure.contract(q + 0j, np.zeros_like(q))
    with pytest.raises(ValueError, match="Q: shape"):
        closure.fourth_moment(np.zeros((3, 2)))


def test_contract_on_user_tensors_equals_the_engine_field_kernel_bitwise():
    # the (..., 3, 3) path reads the tensors in place; the field path is the time step's
    rng = np.random.default_rng(7)
    rot, _ = np.linalg.qr(rng.standard_normal((101, 3, 3)))
    mu = rng.dirichlet([0.7, 0.7, 0.7], size=101)
    q = np.einsum("mia,ma,mja->mij", rot, mu, rot)
    q = 0.5 * (q + np.swapaxes(q, 1, 2))
    a = rng.standard_normal((101, 3, 3))
    a = a + np.swapaxes(a, 1, 2)
    out = closure.contract(q.reshape(101, 1, 3, 3), a.reshape(101, 1, 3, 3))
    assert out.shape == (101, 1, 3, 3)
    rows, cols = zip(*SYM_INDEX)
    q6 = np.ascontiguousarray(q[:, rows, cols].T)
    a6 = np.ascontiguousarray(a[:, rows, cols].T)
    b6, _ = closure.contract_fields(q6, a6)
    np.testing.assert_array_equal(out[:, 0][:, rows, cols].T, b6)
    np.testing.assert_array_equal(out, np.swapaxes(out, -1, -2))


def test_ground_truth_matches_brute_force_sphere_quadrature():
    # Independent rule: Gauss-Legendre in cos(theta) about e3, trapezoid in phi, at moderate order.
    mu1 = np.array([0.5, 0.7, 0.45])
    mu2 = np.array([0.3, 0.2, 0.45])
    lam = truth.bingham_exponents(mu1, mu2)
    x, w = np.polynomial.legendre.leggauss(200)
    phi = np.linspace(0, 2 * np.pi, 401)[:-1]
    z, ph = np.meshgrid(x, phi, indexing="ij")
    st = np.sqrt(1 - z**2)
    p = np.stack([st * np.cos(ph), st * np.sin(ph), z])
    for k in range(3):
        f = np.exp(lam[k, 0] * p[0] ** 2 + lam[k, 1] * p[1] ** 2) * w[:, None]
        f /= f.sum()
        m2 = np.einsum("iab,ab->i", p**2, f)
        m4 = np.einsum("iab,jab,ab->ij", p**2, p**2, f)
        assert np.abs(m2 - [mu1[k], mu2[k], 1 - mu1[k] - mu2[k]]).max() <= 1e-13
        assert np.abs(m4 - truth.eigenframe_moments(mu1[k:k + 1], mu2[k:k + 1])[0]).max() <= 1e-13


ROWS, COLS = [0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]


def feasible_grid_field(rng, n):
    """Random feasible Q at the points of an n³ grid: as (n³, 3, 3) tensors and as the
    structure-of-arrays (6, n, n, n) field of the time step."""
    mu = -np.sort(-rng.dirichlet([1.0, 1.0, 1.0], n**3), axis=1)
    rot = rotations(rng, n**3)
    q = np.einsum("mia,ma,mja->mij", rot, mu, rot)
    return q, np.ascontiguousarray(q[:, ROWS, COLS].T.reshape(6, n, n, n))


def test_stacked_fields_equal_separate_contractions():
    rng = np.random.default_rng(23)
    q, q6 = feasible_grid_field(rng, 4)
    rows, cols = ROWS, COLS
    a6 = rng.normal(size=(2, 6, 4, 4, 4))
    both, projected = closure.contract_fields(q6, a6)
    assert projected == 0 and both.shape == a6.shape
    for k in range(2):
        one, _ = closure.contract_fields(q6, np.ascontiguousarray(a6[k]))
        assert np.array_equal(both[k], one)
        a = np.zeros((64, 3, 3))
        a[:, rows, cols] = a6[k].reshape(6, -1).T
        a[:, cols, rows] = a6[k].reshape(6, -1).T
        b = closure.contract(q, a)
        assert np.abs(b[:, rows, cols].T.reshape(6, 4, 4, 4) - one).max() <= 1e-15


def test_contract_into_out_equals_allocating_call_and_checks_out():
    rng = np.random.default_rng(31)
    _, q6 = feasible_grid_field(rng, 3)
    a6 = rng.normal(size=(2, 6, 3, 3, 3))
    fresh, _ = closure.contract_fields(q6, a6)
    out = np.full_like(a6, np.nan)
    got, projected = closure.contract_fields(q6, a6, out)
    assert got is out and projected == 0 and np.array_equal(out, fresh)
    with pytest.raises(ValueError, match=r"out: shape \[6, 3, 3, 3\] is not allowed"):
        closure.contract_fields(q6, a6, np.zeros((6, 3, 3, 3)))
    with pytest.raises(ValueError, match="out: expected a numpy array of dtype float64"):
        closure.contract_fields(q6, a6, np.zeros(a6.shape, np.float32))
    with pytest.raises(ValueError, match="out: the array cannot be written"):
        closure.contract_fields(q6, a6, a6)


def test_empty_and_non_finite_input():
    assert closure.contract(np.zeros((0, 3, 3)), np.zeros((0, 3, 3))).shape == (0, 3, 3)
    assert closure.fourth_moment(np.zeros((0, 3, 3))).shape == (0, 3, 3, 3, 3)
    with pytest.raises(ValueError, match=r"Q: element \(0, 0\) is nan"):
        closure.fourth_moment(np.full((3, 3), np.nan))


def test_result_independent_of_thread_count():
    import activefiber

    rng = np.random.default_rng(29)
    q6 = np.zeros((6, 20, 20, 20))
    mu = -np.sort(-rng.dirichlet([1.0, 1.0, 1.0], 8000), axis=1)
    q6[0], q6[3], q6[5] = (mu[:, k].reshape(20, 20, 20) for k in range(3))
    q6[5, 0, 0, :4] -= 0.5  # four infeasible points
    a6 = rng.normal(size=(6, 20, 20, 20))
    before = activefiber.get_num_threads()
    try:
        activefiber.set_num_threads(1)
        one = closure.contract_fields(q6, a6)
        activefiber.set_num_threads(2)
        two = closure.contract_fields(q6, a6)
    finally:
        activefiber.set_num_threads(before)
    assert one[1] == two[1] == 4
    assert np.array_equal(one[0], two[0])


def test_non_finite_and_out_of_domain_input_is_refused_at_every_entry_naming_the_element():
    q6 = np.zeros((6, 4, 5))
    q6[[0, 3, 5]] = 1.0 / 3.0
    a6 = np.zeros_like(q6)
    bad = q6.copy()
    bad[3, 2, 1] = np.inf
    with pytest.raises(ValueError, match=r"q6: element \(3, 2, 1\) is inf; expected finite values"):
        closure.contract_fields(bad, a6)
    bad_a = a6.copy()
    bad_a[1, 0, 4] = np.nan
    with pytest.raises(ValueError, match=r"a6: element \(1, 0, 4\) is nan"):
        closure.contract_fields(q6, bad_a, np.empty_like(a6))
    with pytest.raises(ValueError, match=r"q: element \(0, 0\) is nan"):
        closure.engine_closure().fourth_moment(np.full((6, 3), np.nan))
    # a feasible Q has components in [-1/2, 1]: one scaled by 1e300 is far outside the domain the
    # projection can mean anything for, at every entry point
    q = np.stack([np.eye(3) / 3] * 2)
    q[1] *= 1e300
    for call in (lambda: closure.contract(q, np.zeros_like(q)), lambda: closure.fourth_moment(q),
                 lambda: closure.contract_fields(q6 * 1e300, a6)):
        with pytest.raises(ValueError, match=r"element \(\w?[0-9, ]*\) is 3.33+[0-9]?e299; expected values of magnitude "
                                             r"at most 1e3 \(the closure's domain"):
            call()
    # a Q just outside the feasible set (round-off) is still projected and counted, not refused
    near = np.stack([np.diag([0.5 + 1e-8, 0.5, -1e-8])])
    _, projected = closure.contract(near, np.zeros_like(near), return_projected=True)
    assert projected == 1
    with pytest.raises(ValueError, match="q6: complex values are not allowed"):
        closure.contract_fields(q6 + 0j, a6)
