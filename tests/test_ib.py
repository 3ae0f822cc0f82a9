"""Immersed-boundary layer: kernel moment conditions, smoothness, adjointness, determinism, r_h."""

import numpy as np
import pytest

import activefiber
from activefiber import ib
from activefiber.grid import PeriodicGrid

K = 59 / 60 - np.sqrt(29) / 20
SUM_OF_SQUARES = {"peskin4": 3 / 8, "bkp6": 67 / 128 - 11 * K / 32 + 3 * K**2 / 32}
KINDS = ("center", "face_x", "face_y", "face_z", "faces")


def node_distances(kernel, shifts):
    """Distances r - j from a point at fractional shift r to every node j in the support."""
    s = kernel.width // 2
    j = np.arange(-s + 1, s + 1)
    return shifts[:, None] - j[None, :], j


@pytest.mark.parametrize("name", ["bkp6", "peskin4"])
def test_kernel_sums_moments_and_sum_of_squares_at_random_shifts(name):
    k = ib.kernel(name)
    d, j = node_distances(k, np.random.default_rng(0).random(1000))
    w = k(d)
    assert np.abs(w.sum(axis=1) - 1).max() < 1e-14
    assert np.abs(w[:, j % 2 == 0].sum(axis=1) - 0.5).max() < 1e-14
    assert np.abs(w[:, j % 2 == 1].sum(axis=1) - 0.5).max() < 1e-14
    assert np.abs((d * w).sum(axis=1)).max() < 1e-14
    assert np.abs((w**2).sum(axis=1) - SUM_OF_SQUARES[name]).max() < 1e-14
    assert w.min() >= -1e-16
    assert k(np.array([k.support, -k.support, 10.0])).tolist() == [0.0, 0.0, 0.0]
    assert k(0.25) == k(-0.25) == k(np.array([[0.25]]))[0, 0]


def test_bkp6_second_moment_is_k_and_third_moment_vanishes():
    k = ib.kernel("bkp6")
    d, _ = node_distances(k, np.random.default_rng(1).random(1000))
    w = k(d)
    assert abs(K - 0.714075) < 1e-6
    assert np.abs((d**2 * w).sum(axis=1) - K).max() < 1e-13
    assert np.abs((d**3 * w).sum(axis=1)).max() < 1e-13


def one_sided_derivatives(f, x0, side, order, eps=2e-3):
    """Derivatives 0..order of f at x0 from one side by Richardson-extrapolated differences."""
    def estimate(e):
        x = x0 + side * e * np.arange(order + 2)
        vals = f(x)
        out = []
        for m in range(order + 1):
            diff = np.diff(vals, n=m)[0] if m else vals[0]
            out.append(diff / (side * e) ** m)
        return np.array(out)
    return 2 * estimate(eps / 2) - estimate(eps)


def derivative_jumps(kernel, order):
    """Largest jump of φ, φ', ..., φ^(order) over the breakpoints (the integers in the support)."""
    s = kernel.width // 2
    return np.max([np.abs(one_sided_derivatives(kernel, x0, +1, order)
                          - one_sided_derivatives(kernel, x0, -1, order))
                   for x0 in range(-s, s + 1)], axis=0)


def test_bkp6_has_three_continuous_derivatives():
    jumps = derivative_jumps(ib.kernel("bkp6"), 4)
    # Richardson one-sided differences resolve a continuous third derivative to ~1e-4.
    assert np.all(jumps[:4] < [1e-12, 1e-7, 1e-4, 2e-3]), jumps
    # The probe does see jumps: the 4th derivative of the 6-point kernel (O(1)) and the 2nd
    # derivative of the 4-point kernel, which is only C1.
    assert jumps[4] > 1.0
    assert derivative_jumps(ib.kernel("peskin4"), 2)[2] > 0.5


@pytest.mark.parametrize("kernel", ["bkp6", "peskin4"])
@pytest.mark.parametrize("kind", KINDS)
def test_spread_interp_adjoint(kind, kernel):
    g = PeriodicGrid(16, 1.7)
    rng = np.random.default_rng(2)
    points = rng.uniform(-2, 2, (50, 3))  # beyond the box: exercises the wrap
    for c in (1, 3, 6):
        if kind == "faces" and c != 3:
            continue
        F = rng.standard_normal((50, c))
        u = rng.standard_normal((c, 16, 16, 16))
        lhs = np.vdot(g.spread(points, F, kind, kernel), u) * g.h**3
        rhs = np.vdot(F, g.interpolate(u, points, kind, kernel))
        assert abs(lhs - rhs) < 1e-13 * abs(rhs)


@pytest.mark.parametrize("kernel", ["bkp6", "peskin4"])
def test_spread_matches_direct_sum_over_periodic_images(kernel):
    g = PeriodicGrid(16, 1.0)
    rng = np.random.default_rng(8)
    points, F = rng.uniform(-0.7, 0.7, (5, 3)), rng.standard_normal((5, 3))
    phi = ib.kernel(kernel)
    got = g.spread(points, F, "faces", kernel)
    for d, kind in enumerate(("face_x", "face_y", "face_z")):
        x = g.nodes(kind)[..., None, :]
        r = (x - points + g.length / 2) % g.length - g.length / 2  # nearest image
        delta = np.prod(phi(r / g.h), axis=-1) / g.h**3
        assert np.abs(got[d] - delta @ F[:, d]).max() < 1e-12 * np.abs(got[d]).max()


def test_spread_conserves_total_and_first_moment():
    g = PeriodicGrid(32, 2.0)
    rng = np.random.default_rng(3)
    points = rng.uniform(-0.5, 0.5, (20, 3))
    values, weights = rng.standard_normal(20), rng.uniform(0.5, 1.5, 20)
    field = g.spread(points, values, weights=weights)
    x = np.moveaxis(g.nodes("center"), -1, 0)
    assert abs(field.sum() * g.h**3 - values @ weights) < 1e-13
    moment = (x * field).sum(axis=(1, 2, 3)) * g.h**3
    assert np.abs(moment - (values * weights) @ points).max() < 1e-13


def test_interpolation_of_smooth_field_is_second_order():
    errs = []
    for n in (16, 32, 64):
        g = PeriodicGrid(n, 2 * np.pi)
        x, y, z = np.moveaxis(g.nodes("face_y"), -1, 0)
        pts = np.random.default_rng(4).uniform(-3, 3, (30, 3))
        exact = np.sin(pts[:, 0]) * np.cos(2 * pts[:, 1]) + np.cos(pts[:, 2])
        got = g.interpolate(np.sin(x) * np.cos(2 * y) + np.cos(z), pts, "face_y")
        errs.append(np.abs(got - exact).max())
    orders = np.log2(np.array(errs[:-1]) / errs[1:])
    # Pre-asymptotic at n = 16 (1.88), then 1.97: second order.
    assert orders[0] > 1.8 and 1.9 < orders[-1] < 2.1, orders


def test_spread_points_outside_box_wrap_periodically():
    g = PeriodicGrid(16, 1.0)
    rng = np.random.default_rng(5)
    points = rng.uniform(-0.5, 0.5, (10, 3))
    values = rng.standard_normal((10, 3))
    shifts = rng.integers(-3, 4, (10, 3)).astype(float)
    a = g.spread(points, values, "faces")
    b = g.spread(points + shifts, values, "faces")
    assert np.abs(a - b).max() < 1e-12 * np.abs(a).max()


def test_non_finite_points_raise_with_first_bad_index():
    g = PeriodicGrid(8, 1.0)
    points = np.zeros((5, 3))
    points[3, 1] = np.inf
    points[4, 0] = np.nan
    with pytest.raises(ValueError, match="point 3"):
        g.spread(points, np.ones(5))
    with pytest.raises(ValueError, match="kind"):
        g.spread(np.zeros((1, 3)), np.ones(1), kind="edges")
    with pytest.raises(ValueError, match="kernel"):
        g.spread(np.zeros((1, 3)), np.ones(1), kernel="gauss")
    with pytest.raises(ValueError, match="values"):
        g.spread(np.zeros((2, 3)), np.ones(3))


def test_spread_identical_with_one_and_two_threads():
    g = PeriodicGrid(32, 1.0)
    rng = np.random.default_rng(6)
    points, values = rng.uniform(-0.5, 0.5, (4000, 3)), rng.standard_normal((4000, 3))
    before = activefiber.get_num_threads()
    try:
        results = {}
        for threads in (1, 2):
            activefiber.set_num_threads(threads)
            results[threads] = [g.spread(points, values, kind) for kind in ("center", "faces")]
    finally:
        activefiber.set_num_threads(before)
    for a, b in zip(results[1], results[2]):
        assert np.array_equal(a, b)


def test_spreader_reuses_points_for_spread_and_interpolate():
    g = PeriodicGrid(16, 1.0)
    rng = np.random.default_rng(7)
    sp = ib.Spreader(g, "faces", "peskin4")
    for _ in range(2):
        points, F = rng.uniform(-1, 1, (12, 3)), rng.standard_normal((12, 3))
        sp.set_points(points)
        assert len(sp) == 12
        assert np.array_equal(sp.spread(F), g.spread(points, F, "faces", "peskin4"))
        u = rng.standard_normal((3, 16, 16, 16))
        assert np.array_equal(sp.interpolate(u), g.interpolate(u, points, "faces", "peskin4"))


@pytest.mark.parametrize("name, published", [("bkp6", 1.4685), ("peskin4", 1.255)])
def test_hydrodynamic_radius_matches_published_mac_value(name, published):
    g = PeriodicGrid(32, 32.0)
    a = ib.hydrodynamic_radius(name, g) / g.h
    assert abs(a / published - 1) < 5e-3, a


def test_hydrodynamic_radius_in_grid_spacings_does_not_depend_on_the_grid():
    # every scene uses the value measured on 32 cells with h = 1; the paper's grid (64 cells,
    # h = 2.4/64) measures the same radius in grid spacings to the box independence of the
    # Hasimoto correction (2e-4)
    g = PeriodicGrid(64, 2.4)
    assert ib.hydrodynamic_radius("bkp6", g) / g.h == pytest.approx(ib.hydrodynamic_radius("bkp6"), rel=2e-4)
    with pytest.raises(ValueError, match="n = 4 is not allowed"):
        ib.hydrodynamic_radius("bkp6", PeriodicGrid(4, 1.0))


def test_kernel_refuses_complex_and_non_finite_offsets_naming_the_element():
    from activefiber import ib

    phi = ib.kernel("bkp6")
    r = np.array([[0.0, 0.5], [1.5, np.nan]])
    with pytest.raises(ValueError, match=r"r: element \(1, 1\) is nan; expected finite values"):
        phi(r)
    with pytest.raises(ValueError, match="r: complex values are not allowed"):
        phi(np.array([0.5 + 1j]))
    with pytest.raises(ValueError, match=r"r: element \(0,\) is inf"):
        ib.kernel("peskin4")(np.array([np.inf]))
    assert phi(0.0) == pytest.approx(phi(np.array([0.0]))[0])  # finite input still works
