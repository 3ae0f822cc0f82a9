"""Python face of the periodic grid: solver accuracy and argument checks."""

import numpy as np
import pytest

from activefiber.grid import PeriodicGrid

L = 2 * np.pi


def divergence(g, u):
    """Discrete MAC divergence (forward differences), independent of the engine."""
    return sum(np.roll(u[d], -1, axis=d) - u[d] for d in range(3)) / g.h


def manufactured_stokes(g):
    """Divergence-free u, pressure q and f = -Δu + ∇q at the MAC nodes."""
    u, f = [], []
    for d, kind in enumerate(("face_x", "face_y", "face_z")):
        x, y, z = np.moveaxis(g.nodes(kind), -1, 0)
        q = np.sin(x) * np.cos(2 * y) * np.sin(z)
        grad_q = [np.cos(x) * np.cos(2 * y) * np.sin(z), -2 * np.sin(x) * np.sin(2 * y) * np.sin(z),
                  np.sin(x) * np.cos(2 * y) * np.cos(z)][d]
        ud = [np.cos(x) * np.sin(y) + np.sin(2 * z), -np.sin(x) * np.cos(y) + np.cos(z), np.sin(x + y)][d]
        lap = [-2 * np.cos(x) * np.sin(y) - 4 * np.sin(2 * z), 2 * np.sin(x) * np.cos(y) - np.cos(z),
               -2 * np.sin(x + y)][d]
        u.append(ud)
        f.append(-lap + grad_q)
    xc, yc, zc = np.moveaxis(g.nodes("center"), -1, 0)
    return np.stack(u), np.sin(xc) * np.cos(2 * yc) * np.sin(zc), np.ascontiguousarray(np.stack(f))


def observed_orders(ns, errs):
    return [np.log(errs[i] / errs[i + 1]) / np.log(ns[i + 1] / ns[i]) for i in range(len(ns) - 1)]


def test_stokes_second_order_convergence():
    ns = [24, 48, 96]
    eu, eq = [], []
    for n in ns:
        g = PeriodicGrid(n, L)
        u_exact, q_exact, f = manufactured_stokes(g)
        u, q = g.solve_stokes(f)
        eu.append(np.abs(u - u_exact).max())
        eq.append(np.abs(q - q_exact).max())
    for order in observed_orders(ns, eu) + observed_orders(ns, eq):
        assert 1.9 <= order <= 2.1


def test_stokes_discrete_divergence_at_round_off():
    g = PeriodicGrid(32, 1.7)
    rng = np.random.default_rng(1)
    f = rng.standard_normal((3, 32, 32, 32))
    u, _ = g.solve_stokes(f)
    assert np.abs(divergence(g, u)).max() < 1e-12 * np.abs(u).max() / g.h
    assert np.abs(u.mean(axis=(1, 2, 3))).max() < 1e-14


def test_stokes_of_pure_gradient_force_is_zero():
    g = PeriodicGrid(16, 1.0)
    rng = np.random.default_rng(2)
    p = rng.standard_normal((16, 16, 16))
    f = np.ascontiguousarray(np.stack([(p - np.roll(p, 1, axis=d)) / g.h for d in range(3)]))
    u, q = g.solve_stokes(f)
    assert np.abs(u).max() < 1e-12
    assert np.allclose(q, p - p.mean(), atol=1e-12)


def test_helmholtz_second_order_and_many_fields():
    kappa = 0.3
    ns = [24, 48, 96]
    errs = []
    for n in ns:
        g = PeriodicGrid(n, L)
        x, y, z = np.moveaxis(g.nodes("center"), -1, 0)
        a, b = np.exp(np.sin(x)), np.exp(np.cos(y))
        phi = a * b * np.sin(z)
        lap = ((np.cos(x) ** 2 - np.sin(x)) + (np.sin(y) ** 2 - np.cos(y)) - 1) * phi
        rhs = phi - kappa * lap
        out = g.solve_helmholtz(np.ascontiguousarray(np.stack([rhs, -rhs])), kappa)
        assert out.shape == (2, n, n, n)
        np.testing.assert_allclose(out[1], -out[0], atol=1e-13)
        errs.append(np.abs(out[0] - phi).max())
    for order in observed_orders(ns, errs):
        assert 1.9 <= order <= 2.1


def test_helmholtz_kappa_zero_returns_input():
    g = PeriodicGrid(8, 1.0)
    rhs = np.random.default_rng(3).standard_normal((8, 8, 8))
    np.testing.assert_allclose(g.solve_helmholtz(rhs, 0.0), rhs, atol=1e-14)


def test_nodes_follow_documented_coordinates():
    g = PeriodicGrid(8, 2.0)
    c = g.nodes("center")
    fx = g.nodes("face_x")
    assert c.shape == (8, 8, 8, 3)
    assert c[0, 0, 0] == pytest.approx([-1 + 0.125] * 3)
    assert fx[1, 0, 0] == pytest.approx([-1 + 0.25, -1 + 0.125, -1 + 0.125])


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: PeriodicGrid(4, 1.0), "n = 4"),
        (lambda: PeriodicGrid(16, -1.0), "length = -1"),
        (lambda: PeriodicGrid(16, 0.0), "length = 0"),
        (lambda: PeriodicGrid(8, 1.0).solve_stokes(np.zeros((3, 8, 8))), "f: shape"),
        (lambda: PeriodicGrid(8, 1.0).solve_helmholtz(np.zeros((8, 8, 9)), 0.1), "g: shape"),
        (lambda: PeriodicGrid(8, 1.0).solve_helmholtz(np.zeros((8, 8, 8)), -0.1), "kappa = -0.1"),
        (lambda: PeriodicGrid(8, 1.0).nodes("edge"), "kind = \"edge\""),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_non_finite_and_complex_inputs_are_refused_naming_the_argument_and_element():
    from activefiber.ib import Spreader

    grid = PeriodicGrid(16, 1.0)
    f = np.zeros((3, 16, 16, 16))
    f[1, 2, 3, 4] = np.nan
    with pytest.raises(ValueError, match=r"f: element \(1, 2, 3, 4\) is nan; expected finite values"):
        grid.solve_stokes(f)
    u, _ = grid.solve_stokes(f, check_finite=False)  # the opt-out hands NaN to the solver, and back
    assert np.isnan(u).any()
    with pytest.raises(ValueError, match="g: complex values are not allowed"):
        grid.solve_helmholtz(np.zeros((16, 16, 16)) + 1j, 0.1)
    sp = Spreader(grid, "faces", "bkp6", np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"values: element \(0, 2\) is inf"):
        sp.spread(np.array([[1.0, 2.0, np.inf], [0.0, 0.0, 0.0]]))
    with pytest.raises(ValueError, match=r"field: element \(0, 0, 0, 0\) is inf"):
        sp.interpolate(np.full((3, 16, 16, 16), np.inf))


def test_float32_and_strided_inputs_are_read_as_users_hold_them():
    grid = PeriodicGrid(8, 1.0)
    f = np.random.default_rng(3).standard_normal((3, 8, 8, 16))
    u, _ = grid.solve_stokes(np.ascontiguousarray(f[..., ::2]))
    np.testing.assert_array_equal(grid.solve_stokes(f[..., ::2])[0], u)
    u32, _ = grid.solve_stokes(np.ascontiguousarray(f[..., ::2]).astype(np.float32))
    assert np.abs(u32 - u).max() < 1e-6 * np.abs(u).max()
