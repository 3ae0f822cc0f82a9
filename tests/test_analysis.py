"""Analysis functions on arrays against known answers (activefiber.analysis)."""

import numpy as np
import pytest
from scipy.spatial.distance import pdist
from scipy.spatial.transform import Rotation

from activefiber import _pairs
from activefiber import analysis as an


def random_walk(n, step=1.0, seed=0):
    """Points of a walk with ``n`` isotropic steps of length ``step``, shape (n + 1, 3)."""
    rng = np.random.default_rng(seed)
    t = rng.standard_normal((n, 3))
    t *= step / np.linalg.norm(t, axis=1)[:, None]
    return np.vstack([np.zeros(3), np.cumsum(t, axis=0)])


def circle(a, n=None, angles=None, frame=None):
    """Points on a circle of radius ``a`` about the origin in the plane of ``frame`` (a rotation)."""
    phi = 2 * np.pi * np.arange(n) / n if angles is None else angles
    x = np.stack([a * np.cos(phi), a * np.sin(phi), np.zeros_like(phi)], axis=1)
    return x if frame is None else frame.apply(x)


def pair_bins(x, edges):
    """Pair counts and sums of r² per bin over all unordered pairs, by scipy's pdist."""
    r = pdist(x)
    counts, _ = np.histogram(r, edges)
    r2, _ = np.histogram(r, edges, weights=r**2)
    return counts, r2


# ------------------------------------------------------------------ displacement correlation


def test_rigid_translation_gives_unit_correlation_exact_and_sampled():
    x0 = random_walk(800, 0.05, seed=1)
    x1 = x0 + np.array([0.3, -0.2, 0.05])
    r, c = an.displacement_correlation(x0, x1, 25)
    filled = ~np.isnan(c)
    assert filled.sum() >= 12  # bins reach 2 max|x - mean|, beyond the walk's largest distance
    assert np.abs(c[filled] - 1).max() < 1e-12
    _, cs, err = an.displacement_correlation(x0, x1, 25, method="sampled", n_pairs=50_000,
                                             return_stderr=True)
    ok = ~np.isnan(cs)
    assert np.abs(cs[ok] - 1).max() < 1e-12 and np.nanmax(err) < 1e-12


def test_rotating_circle_correlation_is_one_minus_r2_over_2a2():
    # d_i·d_j = |d|² cos(φ_i - φ_j) and r² = 2a²(1 - cos(φ_i - φ_j)), so per pair C = 1 - r²/(2a²);
    # a bin holds the pair mean 1 - <r²>_bin/(2a²), whatever the rotation angle.
    a = 0.8
    frame = Rotation.from_rotvec([0.4, -1.1, 0.7])
    rng = np.random.default_rng(2)
    phi = rng.uniform(0, 2 * np.pi, 1500)
    x0 = circle(a, angles=phi, frame=frame) + [0.1, 0.2, -0.3]
    x1 = circle(a, angles=phi + 0.9, frame=frame) + [0.1, 0.2, -0.3]
    edges = np.linspace(0, 2 * a, 41)
    r, c = an.displacement_correlation(x0, x1, edges)
    counts, r2 = pair_bins(x0, edges)
    expected = 1 - r2 / counts / (2 * a**2)
    assert np.abs(c - expected).max() < 1e-12
    # narrow bins: the bin-centre formula within the bin's spread of r²/(2a²)
    width = edges[1] - edges[0]
    assert np.abs(c - (1 - r**2 / (2 * a**2))).max() < 2 * a * width / (2 * a**2)
    # negative beyond r = √2 a
    assert (c[r > np.sqrt(2) * a + width] < 0).all() and (c[r < np.sqrt(2) * a - width] > 0).all()


def test_exact_sum_matches_direct_all_pairs_sum():
    rng = np.random.default_rng(3)
    x0 = rng.uniform(-1, 1, (300, 3))
    x1 = x0 + 0.1 * np.sin(3 * x0[:, [1, 2, 0]]) + 0.02 * rng.standard_normal((300, 3))
    d = x1 - x0
    edges = np.array([0.0, 0.1, 0.25, 0.5, 0.8, 1.2, 2.0, 3.5])  # not uniform
    iu = np.triu_indices(300, 1)
    r = np.linalg.norm(x0[:, None] - x0[None], axis=-1)[iu]
    dots = (d @ d.T)[iu]
    num, _ = np.histogram(r, edges, weights=dots)
    cnt, _ = np.histogram(r, edges)
    expected = num / cnt / np.mean(np.sum(d * d, axis=1))
    _, c = an.displacement_correlation(x0, x1, edges, method="exact")
    assert np.abs(c - expected).max() < 1e-12
    binner = _pairs.Binner(edges)
    counts, sums = _pairs.exact_sums(x0, d, binner, chunk=700)  # two rows per block
    assert (counts == cnt).all() and np.abs(sums - num).max() < 1e-12


def test_sampled_estimator_agrees_with_exact_within_stated_error():
    rng = np.random.default_rng(4)
    x0 = random_walk(3000, 0.04, seed=4)
    x0 -= x0.mean(axis=0)
    x1 = x0 + np.cross([0.0, 0.0, 0.2], x0) + 0.05 * rng.standard_normal(x0.shape)
    edges = np.linspace(0, np.linalg.norm(x0, axis=1).max() * 2, 31)
    _, exact = an.displacement_correlation(x0, x1, edges, method="exact")
    z = []
    for seed in range(8):
        _, c, err = an.displacement_correlation(x0, x1, edges, method="sampled", n_pairs=200_000,
                                                seed=seed, return_stderr=True)
        ok = ~np.isnan(err)
        z.append((c[ok] - exact[ok]) / err[ok])
    z = np.concatenate(z)
    assert len(z) > 150
    assert np.abs(z).max() < 5
    # the stated error is the actual one: z² averages 1 (4 standard deviations of the mean)
    assert abs(np.mean(z**2) - 1) < 4 * np.sqrt(2 / len(z))


def test_auto_method_switches_to_sampled_beyond_exact_max(monkeypatch):
    x0 = random_walk(200, 0.1, seed=5)
    x1 = x0 + 0.1 * np.sin(x0)
    monkeypatch.setattr(an, "EXACT_MAX_POINTS", 100)
    auto = an.displacement_correlation(x0, x1, 10, n_pairs=5000, seed=7, return_stderr=True)
    sampled = an.displacement_correlation(x0, x1, 10, method="sampled", n_pairs=5000, seed=7,
                                          return_stderr=True)
    exact = an.displacement_correlation(x0, x1, 10, method="exact", return_stderr=True)
    assert np.array_equal(auto[1], sampled[1], equal_nan=True)
    assert np.nanmax(auto[2]) > 0 and np.nanmax(exact[2]) == 0
    assert np.nanmax(np.abs(auto[1] - exact[1])) > 1e-6


def test_displacement_correlation_rejects_bad_arguments():
    x = random_walk(10)
    with pytest.raises(ValueError, match="X1 has shape"):
        an.displacement_correlation(x, x[:-1], 5)
    with pytest.raises(ValueError, match="bins"):
        an.displacement_correlation(x, x, [1.0, 0.5])
    with pytest.raises(ValueError, match="method"):
        an.displacement_correlation(x, x, 5, method="fast")
    with pytest.raises(an.UndefinedStatisticError, match="X1 equals X0.*undefined"):  # no motion: 0/0
        an.displacement_correlation(x, x, 5)
    with pytest.raises(ValueError, match="X0: complex values are not allowed"):
        an.displacement_correlation(x + 0j, x, 5)
    bad = x.copy()
    bad[3, 2] = np.inf
    with pytest.raises(ValueError, match=r"X1: element \(3, 2\) is inf"):
        an.displacement_correlation(x, bad, 5)
    bad[3, 2] = 1e300  # finite, but d_i·d_j overflows
    with pytest.raises(ValueError, match=r"X1: element \(3, 2\) is 1e\+300; expected coordinates of magnitude"):
        an.displacement_correlation(x, bad, 5)


def test_lags_skip_origins_without_motion():
    x = random_walk(30)
    moved = x + np.array([0.1, 0.0, 0.0])  # a rigid translation: C = 1 in every bin with pairs
    frames = [x, x, moved]  # no motion from frame 0 to 1; translation from 1 to 2 and 0 to 2
    _, c = an.displacement_correlation_lags(frames, [1], 5, origins=[0, 1])
    assert np.nanmax(np.abs(c[0] - 1.0)) < 1e-12 and np.isfinite(c[0]).any()


# ----------------------------------------------------------------------------- nematic order


def test_parallel_segments_have_unit_fiber_order_and_their_director():
    n = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    x = np.outer(np.linspace(0, 1, 40) ** 1.5, n) + [0.1, 0.0, -0.2]
    res = an.fiber_nematic(x, [[0.1, 0.0, -0.2], [0.3, 0.3, 0.3]], radius=2.0)
    assert np.abs(res["s_f"] - 1).max() < 1e-12
    assert np.abs(np.abs(res["director"] @ n) - 1).max() < 1e-12
    assert np.abs(res["Q_f"] - (np.outer(n, n) - np.eye(3) / 3)).max() < 1e-12
    assert (res["count"] == 39).all() and np.abs(res["length"] - 1).max() < 1e-12


@pytest.mark.parametrize("n_seg", [2_000, 200_000])
def test_isotropic_random_walk_order_vanishes_like_one_over_sqrt_n(n_seg):
    # Q_f = mean(τ̂τ̂ - I/3) has E|Q_f|_F² = (2/3)/N, and λ_max <= sqrt(2/3)|Q_f|_F for a traceless
    # 3x3 tensor, so E[s_f²] = (9/4) E[λ_max²] <= 1/N.
    s = np.array([an.fiber_nematic(random_walk(n_seg, seed=seed), [[0.0, 0, 0]], 1e9)["s_f"][0]
                  for seed in range(6)])
    # tolerance 3/sqrt(N) per walk (Markov: P(s_f > 3/sqrt(N)) <= 1/9); sample mean of N s_f² near 1
    assert (s < 3 / np.sqrt(n_seg)).all()
    assert np.mean(n_seg * s**2) < 1.5
    assert np.mean(s) > 0.1 / np.sqrt(n_seg)  # it is a 1/sqrt(N) effect, not a smaller one


def test_fiber_nematic_weights_segments_by_length_within_each_ball():
    # ten segments of 0.01 along x, then five of 0.02 along y: equal lengths in each direction
    xs = np.stack([np.arange(11) * 0.01, np.zeros(11), np.zeros(11)], axis=1)
    ys = np.stack([np.full(5, 0.1), 0.02 * np.arange(1, 6), np.zeros(5)], axis=1)
    x = np.vstack([xs, ys])
    res = an.fiber_nematic(x, [[0.1, 0.05, 0.0], [5.0, 5.0, 5.0]], radius=1.0)
    assert abs(res["s_f"][0] - 0.25) < 1e-12  # (3·(1/2) - 1)/2
    assert abs(res["director"][0][2]) < 1e-12
    local = an.fiber_nematic(x, [[0.02, 0.0, 0.0]], radius=0.03)
    assert abs(local["s_f"][0] - 1) < 1e-12 and abs(local["director"][0][0] - 1) < 1e-12
    assert local["count"][0] == 5  # midpoints 0.005 .. 0.045 lie within 0.03 of 0.02
    far = res["count"][1], res["length"][1], res["s_f"][1], res["director"][1], res["Q_f"][1]
    assert far[0] == 0 and far[1] == 0 and np.isnan(far[2]) and np.isnan(far[3]).all()
    assert np.isnan(far[4]).all()


def test_fiber_nematic_matches_direct_ball_average():
    x = random_walk(400, 0.05, seed=8)
    rng = np.random.default_rng(8)
    centers = x[rng.integers(0, len(x), 12)] + 0.05 * rng.standard_normal((12, 3))
    res = an.fiber_nematic(x, centers.reshape(3, 4, 3), radius=0.3)
    assert res["Q_f"].shape == (3, 4, 3, 3) and res["s_f"].shape == (3, 4)
    seg = np.diff(x, axis=0)
    mid = 0.5 * (x[1:] + x[:-1])
    for k, c in enumerate(centers):
        inside = np.linalg.norm(mid - c, axis=1) <= 0.3
        s = seg[inside]
        lengths = np.linalg.norm(s, axis=1)
        q = sum(np.outer(v, v) / ell for v, ell in zip(s, lengths)) / lengths.sum() - np.eye(3) / 3
        assert np.abs(res["Q_f"].reshape(12, 3, 3)[k] - q).max() < 1e-12
        assert abs(res["s_f"].ravel()[k] - 1.5 * np.linalg.eigvalsh(q)[-1]) < 1e-12


def test_suspension_order_isotropic_zero_and_uniaxial_delta_one():
    assert abs(an.suspension_order(np.eye(3) / 3)) < 1e-15
    p = np.array([0.3, -0.4, 0.5]) / np.linalg.norm([0.3, -0.4, 0.5])
    assert abs(an.suspension_order(np.outer(p, p)) - 1) < 1e-14
    # uniaxial Q = S(nn - I/3) + I/3 with S > 0 has order S
    S = np.array([0.1, 0.45, 0.9])
    q = S[:, None, None] * (np.outer(p, p) - np.eye(3) / 3) + np.eye(3) / 3
    assert np.abs(an.suspension_order(q) - S).max() < 1e-14


def test_suspension_order_sym6_layout_matches_full_tensor():
    rng = np.random.default_rng(9)
    a = rng.standard_normal((4, 5, 6, 3, 3))
    q = a @ np.swapaxes(a, -1, -2)
    q /= np.trace(q, axis1=-2, axis2=-1)[..., None, None]
    six = np.stack([q[..., i, j] for i, j in [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]])
    s = an.suspension_order(q)
    assert s.shape == (4, 5, 6)
    assert np.abs(an.suspension_order(six, layout="sym6", axis=0) - s).max() < 1e-14
    assert np.abs(an.suspension_order(np.moveaxis(six, 0, -1), "sym6", axis=-1) - s).max() < 1e-14
    with pytest.raises(ValueError, match="sym6"):
        an.suspension_order(q, layout="sym6", axis=0)


# ------------------------------------------------------------------------- persistence length


def test_straight_fiber_persistence_length_is_infinite():
    n = np.array([0.3, 0.9, -0.4]) / np.linalg.norm([0.3, 0.9, -0.4])
    s = np.cumsum(np.random.default_rng(10).uniform(0.005, 0.02, 60))
    x = np.outer(s, n) + [3.0, -7.0, 11.0]
    lp = an.persistence_length(x)
    assert lp.shape == (56,) and np.isposinf(lp).all()


def fit_exponential(ds, c):
    """Least-squares 1/ℓ in log c = -Δs/ℓ through the origin, by numpy's lstsq."""
    kappa = np.linalg.lstsq(ds[:, None], -np.log(c), rcond=None)[0][0]
    return 1.0 / kappa


@pytest.mark.parametrize("window", [3, 5, 8])
def test_circle_persistence_length_matches_fit_of_cosine(window):
    a, n = 0.7, 120
    x = circle(a, n, frame=Rotation.from_rotvec([0.2, 0.5, -0.3]))
    x = np.vstack([x, x[:window]])  # close the loop so every window sees the same curve
    lp = an.persistence_length(x, window)
    assert lp.shape == (n + 1,)
    assert np.ptp(lp) < 1e-10 * lp.mean()
    ds = a * (2 * np.pi / n) * np.arange(1, window - 1)  # arclength along the circle
    expected = fit_exponential(ds, np.cos(ds / a))
    theta = 2 * np.pi / n  # polygon chords are shorter than the arcs by θ²/24
    assert abs(lp[0] / expected - 1) < theta**2


def test_gently_bent_fiber_is_finite_and_follows_small_spacing_estimate():
    a, h = 1e4, 1e-2
    phi = h / a * np.arange(30)
    # an arc of radius 1e4 through the origin, coordinates accurate to round-off
    x = np.stack([-2 * a * np.sin(phi / 2) ** 2, a * np.sin(phi), np.zeros(30)], axis=1)
    lp = an.persistence_length(x, 5)
    assert np.isfinite(lp).all()
    assert np.abs(lp / (7 * a**2 / (9 * h)) - 1).max() < 1e-6


def test_tangents_turning_past_a_right_angle_give_zero_persistence_length():
    t = np.deg2rad(120) * np.arange(6)
    x = np.vstack([np.zeros(3), np.cumsum(np.stack([np.cos(t), np.sin(t), 0 * t], 1), axis=0)])
    assert (an.persistence_length(x, 3) == 0).all()


def test_persistence_length_rejects_bad_arguments():
    with pytest.raises(ValueError, match="window"):
        an.persistence_length(random_walk(10), 2)
    with pytest.raises(ValueError, match="at least window"):
        an.persistence_length(random_walk(3), 5)
    with pytest.raises(ValueError, match="coincident consecutive points 2 and 3"):
        an.persistence_length(np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 0, 0], [3, 0, 0]]))


# ----------------------------------------------------------------------------- cross sections


def test_cross_section_is_exact_for_linear_fields_and_keeps_leading_axes():
    n, length = 16, 2.4
    xc = an.cell_centers(n, length)
    x, y, z = np.meshgrid(xc, xc, xc, indexing="ij")
    field = np.stack([x + 2 * y + 3 * z, x * y - z])
    u, v, sec = an.cross_section(field, length, axis=2, offset=0.13)
    assert sec.shape == (2, n, n)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    assert np.abs(sec[0] - (uu + 2 * vv + 0.39)).max() < 1e-12
    assert np.abs(sec[1] - (uu * vv - 0.13)).max() < 1e-12
    _, _, mid = an.cross_section(field[0], length, axis=0)
    assert np.abs(mid - 0.5 * (field[0][n // 2 - 1] + field[0][n // 2])).max() < 1e-15


def test_section_points_disk_mask_and_near_plane():
    u, v, pts = an.section_points(10, extent=1.0, axis=1, offset=0.25)
    assert pts.shape == (10, 10, 3) and (pts[..., 1] == 0.25).all()
    assert np.array_equal(pts[3, 7, [0, 2]], [u[3], v[7]])
    inside = an.disk_mask(u, v, radius=1.0, offset=0.25)
    assert np.array_equal(inside, np.linalg.norm(pts, axis=-1) < 1.0)
    x = np.array([[0, 0, 0.05], [0, 0, -0.1], [0, 0, 0.2], [1, 1, 0.0]])
    assert np.array_equal(an.near_plane(x, axis=2, half_width=0.1), [True, True, False, True])


# ------------------------------------------------------------------------------- time series


def test_time_series_helpers_on_rigid_motions():
    a = 0.6
    phi = np.random.default_rng(11).uniform(0, 2 * np.pi, 400)
    rotating = [circle(a, angles=phi + 0.05 * k) for k in range(8)]
    edges = np.linspace(0, 2 * a, 13)
    r, c = an.displacement_correlation_lags(rotating, lags=[1, 3, 20], bins=edges, origins=[0, 2])
    assert c.shape == (3, 12)
    counts, r2 = pair_bins(rotating[0], edges)
    expected = 1 - r2 / counts / (2 * a**2)
    # every frame is the same set of distances (a rotated circle): mean over origins is exact
    assert np.abs(c[:2] - expected).max() < 1e-12 and np.isnan(c[2]).all()
    r_int, c_int = an.displacement_correlation_lags(rotating, [2], bins=12, origins=[0, 50])
    r_one, c_one = an.displacement_correlation(rotating[0], rotating[2], 12)
    assert np.array_equal(r_int, r_one) and np.array_equal(c_int[0], c_one, equal_nan=True)

    straight = [np.outer(np.linspace(0, 1, 30), [0, 0, 1]) + k for k in range(3)]
    assert np.abs(an.fiber_nematic_series(straight)["s_f_mean"] - 1).max() < 1e-12
    fixed = an.fiber_nematic_series(straight, centers=np.zeros((2, 3)), radius=0.5)
    assert fixed["s_f"].shape == (3, 2) and fixed["count"][0, 0] == 15

    radii = [0.5, 1.0, 2.0]
    loops = [circle(ra, 200) for ra in radii]
    lp = an.persistence_length_series(loops, 5)
    assert np.abs(lp / [an.persistence_length(x, 5).mean() for x in loops] - 1).max() < 1e-14
    assert np.all(np.diff(lp) > 0)
    assert np.isposinf(an.persistence_length_series(straight)).all()

    q_iso = np.zeros((6, 4, 4, 4))
    q_iso[[0, 3, 5]] = 1 / 3
    q_z = np.zeros((6, 4, 4, 4))
    q_z[5] = 1.0
    mask = np.zeros((4, 4, 4), bool)
    mask[1:3, 1:3, 1:3] = True
    assert np.abs(an.suspension_order_series([q_iso, q_z], mask=mask) - [0, 1]).max() < 1e-14
