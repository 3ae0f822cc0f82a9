"""Fiber mechanics: exact forces of the discrete energy, free ends, alignment convergence,
initial conformations and their relaxation."""

import math

import numpy as np
import pytest

from activefiber import fiber

RNG = np.random.default_rng(20261214)


def bent_stretched_fiber(M, ds, stretch=1.04, seed=0):
    """A perturbed helix sampled with spacing ``stretch * ds`` (bent and stretched)."""
    rng = np.random.default_rng(seed)
    s = stretch * ds * np.arange(M + 1)
    X = np.stack([0.3 * np.cos(s / 0.3), 0.3 * np.sin(s / 0.3), 0.5 * s], axis=1)
    return X + 0.1 * ds * rng.standard_normal(X.shape)


def random_q(M, seed=1):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((M, 3, 3))
    Q = np.einsum("mij,mkj->mik", A, A)
    return Q / np.trace(Q, axis1=1, axis2=2)[:, None, None]


def fd_gradient(f, X, h=1e-6):
    g = np.zeros_like(X)
    for idx in np.ndindex(X.shape):
        Xp, Xm = X.copy(), X.copy()
        Xp[idx] += h
        Xm[idx] -= h
        g[idx] = (f(Xp) - f(Xm)) / (2 * h)
    return g


@pytest.mark.parametrize("with_alignment", [False, True])
def test_forces_equal_minus_fd_gradient_of_discrete_energy(with_alignment):
    params = fiber.FiberParams(E=0.3, K=10.0, beta=0.7, ds=0.05)
    X = bent_stretched_fiber(24, params.ds)
    Q = random_q(24) if with_alignment else None
    F = fiber.forces(X, params, Q)
    g = fd_gradient(lambda Y: fiber.energy(Y, params, Q), X)
    rel = np.abs(F + g).max() / np.abs(g).max()
    assert rel < 1e-6, rel
    if with_alignment:  # the alignment part is really exercised
        Fa = F - fiber.forces(X, params)
        assert np.abs(Fa).max() > 1e-3 * np.abs(F).max()


def test_elastic_forces_have_zero_net_force_and_torque():
    params = {"E": 0.2, "K": 5.0, "beta": 0.0, "ds": 0.05}
    X = bent_stretched_fiber(40, 0.05, stretch=1.1, seed=3)
    F = fiber.forces(X, params)
    scale = np.abs(F).max() * len(X)
    assert np.abs(F.sum(axis=0)).max() < 1e-13 * scale
    assert np.abs(np.cross(X, F).sum(axis=0)).max() < 1e-13 * scale


def test_alignment_forces_have_zero_net_force():
    params = fiber.FiberParams(E=0.0, K=0.0, beta=0.4, ds=0.05)
    X = bent_stretched_fiber(30, 0.05)
    F = fiber.forces(X, params, random_q(30))
    assert np.abs(F.sum(axis=0)).max() < 1e-13 * np.abs(F).max() * len(X)


def test_straight_fiber_at_unit_stretch_feels_no_force():
    params = fiber.FiberParams(E=1.0, K=10.0, beta=0.0, ds=0.1)
    direction = np.array([0.48, -0.6, 0.64])
    X = 0.2 + 0.1 * np.arange(30)[:, None] * direction
    assert np.abs(fiber.forces(X, params)).max() < 1e-12
    assert abs(fiber.energy(X, params)) < 1e-25


def test_free_end_ghosts_make_end_curvature_and_third_derivative_vanish():
    ds = 0.05
    X = bent_stretched_fiber(20, ds)
    Xss = fiber.second_differences(X, ds)
    assert np.abs(Xss[[0, -1]]).max() < 1e-10
    np.testing.assert_allclose(Xss[1:-1], (X[2:] - 2 * X[1:-1] + X[:-2]) / ds**2, rtol=1e-12)
    G = fiber.ghost_points(X)  # X_{-2}, X_{-1}, X_{M+1}, X_{M+2}
    Xe = np.vstack([G[:2], X, G[2:]])
    c = Xe[2:] - 2 * Xe[1:-1] + Xe[:-2]  # second differences at X_{-1} .. X_{M+1}
    assert np.abs(c[[0, 1, -2, -1]]).max() < 1e-14  # X_ss = 0 at ghost and end, so X_sss = 0
    # the bending force is the five-point -E ds D⁴X on the ghost-extended points
    params = fiber.FiberParams(E=0.7, K=0.0, beta=0.0, ds=ds)
    d4 = (Xe[4:] - 4 * Xe[3:-1] + 6 * Xe[2:-2] - 4 * Xe[1:-3] + Xe[:-4]) / ds**4
    np.testing.assert_allclose(fiber.forces(X, params), -params.E * ds * d4, rtol=1e-9, atol=1e-9)


def helix(s, a=0.3, b=0.2):
    c = math.hypot(a, b)  # unit speed
    return np.stack([a * np.cos(s / c), a * np.sin(s / c), b * s / c], axis=-1)


def q_field(x):
    """A smooth symmetric tensor field with trace 1."""
    u = np.stack([np.sin(2 * x[..., 0] + x[..., 2]), np.cos(x[..., 1]), 0.5 + x[..., 0] * x[..., 1]], -1)
    Q = np.einsum("...i,...j->...ij", u, u) + 0.2 * np.eye(3)
    return Q / np.trace(Q, axis1=-2, axis2=-1)[..., None, None]


def alignment_flux(s):
    """(I - ττ)·Q(X(s))·τ on the helix, τ the exact unit tangent."""
    h = 1e-6
    tau = (helix(s + h) - helix(s - h)) / (2 * h)
    tau /= np.linalg.norm(tau, axis=-1, keepdims=True)
    Qt = np.einsum("...ij,...j->...i", q_field(helix(s)), tau)
    return Qt - np.einsum("...i,...i->...", tau, Qt)[..., None] * tau


def test_alignment_force_converges_to_continuum_formula_at_second_order():
    beta, length = 0.3, 2.0
    errors = []
    for M in (20, 40, 80, 160):
        ds = length / M
        s = ds * np.arange(M + 1)
        X = helix(s)
        Q_mid = q_field(0.5 * (X[1:] + X[:-1]))  # Q at the chord midpoints, as interpolation gives
        F = fiber.forces(X, fiber.FiberParams(E=0.0, K=0.0, beta=beta, ds=ds), Q_mid) / ds
        e = 1e-3  # fourth-order derivative of the exact flux: error ~1e-12
        dflux = (-alignment_flux(s + 2 * e) + 8 * alignment_flux(s + e) - 8 * alignment_flux(s - e)
                 + alignment_flux(s - 2 * e)) / (12 * e)
        exact = -beta * dflux
        errors.append(np.abs(F[1:-1] - exact[1:-1]).max() / np.abs(exact).max())
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    print("alignment force relative errors", errors, "observed orders", orders)
    assert errors[-1] < 1e-3
    assert orders.min() > 1.8, orders


def test_random_conformation_is_reproducible_with_unit_steps_inside_sphere():
    X = fiber.random_conformation(1000, 0.02, radius=0.5, seed=4)
    assert X.shape == (1001, 3)
    np.testing.assert_array_equal(X, fiber.random_conformation(1000, 0.02, radius=0.5, seed=4))
    assert not np.array_equal(X, fiber.random_conformation(1000, 0.02, radius=0.5, seed=5))
    np.testing.assert_allclose(np.linalg.norm(np.diff(X, axis=0), axis=1), 0.02, rtol=1e-12)
    assert np.linalg.norm(X, axis=1).max() <= 0.5 - 0.02 + 1e-12


def min_nonneighbour_distance_brute(X):
    d = np.linalg.norm(X[:, None] - X[None], axis=-1)
    i, j = np.indices(d.shape)
    return d[np.abs(i - j) >= 2].min()


def test_relaxation_decreases_energy_stays_inside_and_separates_strands():
    params = fiber.FiberParams(E=1e-4, K=10.0, beta=0.0, ds=0.02)
    radius = 0.4
    X0 = fiber.random_conformation(1000, params.ds, radius=radius, seed=2)
    d0 = min_nonneighbour_distance_brute(X0)
    X, info = fiber.relax(X0, params, radius=radius, max_steps=300)
    assert info.steps == 300 and len(info.energies) == 301
    assert np.all(np.diff(info.energies) <= 0)
    assert info.energies[-1] < 0.5 * info.energies[0]
    assert np.linalg.norm(X, axis=1).max() < radius
    d = min_nonneighbour_distance_brute(X)
    print(f"min non-neighbour distance: walk {d0 / params.ds:.3f} ds, relaxed {d / params.ds:.3f} ds")
    assert d0 < 0.5 * params.ds  # the raw walk nearly self-intersects ...
    assert d > 0.5 * params.ds  # ... the relaxed fiber does not
    assert d == pytest.approx(fiber.min_nonneighbour_distance(X, 2 * params.ds), rel=1e-14)
    st = fiber.stretch(X, params.ds)
    assert abs(st["mean"]) < 0.02 and st["max"] < 0.05


def test_tangents_and_stretch_statistics_match_numpy():
    X = bent_stretched_fiber(30, 0.05, stretch=1.03)
    D = np.diff(X, axis=0)
    np.testing.assert_allclose(fiber.tangents(X), D / np.linalg.norm(D, axis=1, keepdims=True), rtol=1e-14)
    ext = np.linalg.norm(D, axis=1) / 0.05 - 1
    st = fiber.stretch(X, 0.05)
    assert st["min"] == pytest.approx(ext.min()) and st["max"] == pytest.approx(ext.max())
    assert st["mean"] == pytest.approx(ext.mean(), rel=1e-12)


def test_q_as_3x3_equals_its_six_symmetric_components():
    params = fiber.FiberParams(E=0.1, K=1.0, beta=0.5, ds=0.05)
    X = bent_stretched_fiber(10, 0.05)
    Q = random_q(10)
    q6 = np.stack([Q[:, 0, 0], Q[:, 0, 1], Q[:, 0, 2], Q[:, 1, 1], Q[:, 1, 2], Q[:, 2, 2]], axis=1)
    np.testing.assert_array_equal(fiber.forces(X, params, Q), fiber.forces(X, params, q6))
    tau = fiber.tangents(X)
    expected = -0.5 * params.beta * params.ds * np.einsum("mi,mij,mj->", tau, Q, tau)
    assert fiber.energy(X, params, Q, parts=True)["alignment"] == pytest.approx(expected, rel=1e-13)


def test_fiber_length_gives_the_volume_fraction():
    h = 2.4 / 64
    r_h = 1.4685 * h  # the 6-point kernel's published hydrodynamic radius
    L = fiber.fiber_length(0.15, r_h)
    assert math.pi * r_h**2 * L / (4 * math.pi / 3) == pytest.approx(0.15, rel=1e-14)
    assert L == pytest.approx(0.2 / (1.4685 * 0.0375) ** 2, rel=1e-14)  # 65.95
    assert fiber.n_segments(L, fiber.default_ds(h)) == round(L / (h / 2))


def test_euler_time_step_limit_of_six_point_kernel():
    # The binding and its validation only: these restate the constants. That the limit is the
    # coupled step's is tested by running it at 0.8x and past it in
    # crates/engine/tests/time_step_limit.rs.
    h = 2.4 / 64
    lim = fiber.euler_time_step_limit(h, K=10.0, E=1e-4)
    assert lim["stretching"] == pytest.approx(50 * h**2 / 10, rel=1e-14)
    assert lim["bending"] == pytest.approx(70 * h**4 / 1e-4, rel=1e-14)
    assert lim["dt"] == pytest.approx(0.00703125, rel=1e-12)
    assert fiber.euler_time_step_limit(h, K=0.0, E=1e-4)["stretching"] == math.inf
    with pytest.raises(ValueError, match="kernel"):
        fiber.euler_time_step_limit(h, 10.0, 1e-4, kernel="peskin4")


def test_reusable_force_evaluator_writes_the_same_forces_into_out():
    params = fiber.FiberParams(E=0.3, K=10.0, beta=0.7, ds=0.05)
    ff = fiber.FiberForces(params)
    out = np.full((25, 3), np.nan)
    for seed in (0, 1):  # reuse the same buffers
        X = bent_stretched_fiber(24, params.ds, seed=seed)
        Q = random_q(24, seed=seed)
        e = ff(X, fiber.sym6(Q), out=out)
        np.testing.assert_array_equal(out, fiber.forces(X, params, Q))
        assert e == fiber.energy(X, params, Q)
    with pytest.raises(ValueError, match="out"):
        ff(X, None, out=np.zeros((24, 3)))


def test_coincident_points_raise_numerical_error():
    from activefiber.errors import NumericalError

    X = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.1, 0, 0], [0.2, 0, 0]])
    with pytest.raises(NumericalError, match="segment 1 has length"):
        fiber.forces(X, fiber.FiberParams(ds=0.1))


@pytest.mark.parametrize(
    "X, params, Q, match",
    [
        (np.zeros((2, 3)), {"E": 1, "K": 1, "beta": 0, "ds": 0.1}, None, "at least 3 points"),
        (np.array([[0, 0, 0], [0.1, 0, 0], [np.nan, 0, 0]]), {"E": 1, "K": 1, "beta": 0, "ds": 0.1}, None, "finite"),
        (np.zeros((4, 2)), {"E": 1, "K": 1, "beta": 0, "ds": 0.1}, None, r"\(M \+ 1, 3\)"),
        (np.eye(3), {"E": -1, "K": 1, "beta": 0, "ds": 0.1}, None, "E = -1"),
        (np.eye(3), {"E": 1, "K": 1, "beta": 0}, None, "missing"),
        (np.eye(3), {"E": 1, "K": 1, "beta": 0, "ds": 0.1}, np.zeros((3, 6)), "Q_mid"),
    ],
)
def test_bad_arguments_raise_value_error(X, params, Q, match):
    with pytest.raises(ValueError, match=match):
        fiber.forces(X, params, Q)


def test_complex_and_absurdly_large_input_is_refused_naming_the_array_and_element():
    X = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.3, 0, 0]])
    params = {"E": 1e-4, "K": 10.0, "beta": 0.1, "ds": 0.1}
    for call in (fiber.energy, fiber.forces):
        with pytest.raises(ValueError, match="X: complex values are not allowed"):
            call(X + 1j, params)
        with pytest.raises(ValueError, match="Q_mid: complex values are not allowed"):
            call(X, params, np.zeros((3, 6)) + 0j)
        with pytest.raises(ValueError, match=r"Q_mid: element \(2, 4\) is nan"):
            q = np.zeros((3, 6))
            q[2, 4] = np.nan
            call(X, params, q)
    huge = X.copy()
    huge[2, 1] = 1e300  # its squared differences overflow: the energy would be inf
    with pytest.raises(ValueError, match=r"X: element \(2, 1\) is 1e300; expected values of magnitude at most 1e50"):
        fiber.energy(huge, params)
    # the largest allowed coordinate still gives a finite energy (the bound's reason)
    big = X * 1e49
    assert np.isfinite(fiber.energy(big, params))
