"""SphereDomain: no-slip Stokes and Dirichlet Helmholtz in a sphere against analytic interior
solutions, zero slip at the markers, convergence with n, the factor cache, bad input."""

import numpy as np
import pytest

import sphere_cases as cases
from activefiber.grid import DEFAULT_MARKER_INSET_H, PeriodicGrid, SphereDomain

BOX = 3.0
KAPPA = 0.01


def rotating(n, **kw):
    grid = PeriodicGrid(n, BOX)
    dom = SphereDomain(grid, **kw)
    f, exact, inside = cases.rotating_flow(grid)
    u, q = dom.solve_stokes(f)
    return grid, dom, u, q, cases.relative_error(u, exact, inside), np.abs(exact).max()


def test_rotating_flow_interior_error_decreases_with_n_and_no_slip_at_markers():
    # markers on the sphere (inset 0): plain IB, first order near the wall
    errs, hs = [], []
    for n in (24, 32):
        grid, dom, u, q, err, umax = rotating(n, inset=0.0)
        at = grid.interpolate(u, dom.markers, kind="faces")
        assert np.abs(at).max() < 1e-10 * umax
        # the exact pressure is constant inside: q of the final solve varies by little there
        x = grid.nodes("center")
        qin = q[(x**2).sum(-1) < cases.INTERIOR**2]
        assert np.ptp(qin) < 0.1 * 10 * np.linalg.norm(cases.OMEGA), np.ptp(qin)
        errs.append(err)
        hs.append(grid.h)
    order = cases.observed_order(hs, errs)
    print(f"rotating flow, inset 0: interior errors {errs}, observed order {order:.2f}")
    assert errs[1] < errs[0] and errs[1] < 0.2, errs
    assert order > 0.7, order
    # the default inset (markers 0.45 h outside the sphere) removes most of the wall error
    grid, dom, u, q, err, umax = rotating(32)
    assert np.abs(grid.interpolate(u, dom.markers, kind="faces")).max() < 1e-10 * umax
    print(f"rotating flow, default inset: interior error {err}")
    assert err < 0.01 and err < 0.25 * errs[1], (err, errs)


def helmholtz_error(n, **kw):
    grid = PeriodicGrid(n, BOX)
    dom = SphereDomain(grid, **kw)
    g, b, exact, inside = cases.helmholtz(grid, KAPPA, dom.markers)
    phi = dom.solve_helmholtz(g, KAPPA, b)
    assert phi.shape == g.shape
    at = grid.interpolate(phi, dom.markers, kind="center")
    assert np.abs(at - b).max() < 1e-10
    return grid, dom, g, b, phi, cases.relative_error(phi, exact, inside)


def test_dirichlet_helmholtz_interior_error_decreases_and_boundary_values_hold():
    errs, hs = [], []
    for n in (24, 32):
        grid, dom, g, b, phi, err = helmholtz_error(n, inset=0.0)
        errs.append(err)
        hs.append(grid.h)
    # one field at a time gives the same answer as the stacked solve
    one = dom.solve_helmholtz(np.ascontiguousarray(g[0]), KAPPA, np.ascontiguousarray(b[:, 0]))
    assert np.abs(one - phi[0]).max() < 1e-12
    assert list(dom.info["helmholtz"]) == [KAPPA]
    order = cases.observed_order(hs, errs)
    print(f"helmholtz, inset 0: interior errors {errs}, observed order {order:.2f}")
    assert errs[1] < errs[0] and errs[1] < 0.05, errs
    assert order > 0.7, order
    *_, err = helmholtz_error(32)
    print(f"helmholtz, default inset: interior error {err}")
    assert err < 0.6 * errs[1], (err, errs)


def test_info_reports_sizes_and_conditioning():
    grid = PeriodicGrid(16, 4.0)
    dom = SphereDomain(grid, marker_spacing=2.0)
    assert dom.info["stokes"] is None
    dom.prepare(kappas=[0.1])
    info = dom.info
    nb = info["nb"]
    assert dom.markers.shape == (nb, 3) and dom.normals.shape == (nb, 3)
    np.testing.assert_allclose(np.linalg.norm(dom.normals, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose((dom.markers * dom.normals).sum(1), info["marker_radius"], atol=1e-14)
    # the Fibonacci lattice with N = 4π r² / (1.07 s²) markers on the marker radius r
    assert nb == round(4 * np.pi * info["marker_radius"] ** 2 / (1.07 * (2.0 * grid.h) ** 2))
    assert info["marker_radius"] == pytest.approx(1.0 - DEFAULT_MARKER_INSET_H * grid.h)
    st = info["stokes"]
    assert st["dim"] == 3 * nb and st["bytes"] == 8 * (3 * nb) ** 2
    assert 1.0 < st["condition"] < 1e8 and 1.0 < info["helmholtz"][0.1]["condition"] < 1e8


def test_cache_is_reused_and_a_corrupt_file_is_rebuilt(tmp_path):
    grid = PeriodicGrid(16, 4.0)
    f, _, _ = cases.rotating_flow(grid)

    def build():
        dom = SphereDomain(grid, marker_spacing=2.0, cache_dir=tmp_path)
        return dom, dom.solve_stokes(f)[0]

    first, u1 = build()
    assert first.info["stokes"]["from_cache"] is False
    files = list(tmp_path.glob("factor-*.bin"))
    assert len(files) == 1
    second, u2 = build()
    assert second.info["stokes"]["from_cache"] is True
    assert np.array_equal(u1, u2)
    data = bytearray(files[0].read_bytes())
    data[len(data) // 2] ^= 0x10
    files[0].write_bytes(bytes(data))
    third, u3 = build()
    assert third.info["stokes"]["from_cache"] is False
    assert "checksum" in third.info["stokes"]["cache_note"]
    assert np.abs(u3 - u1).max() < 1e-12 * np.abs(u1).max()
    fourth, _ = build()
    assert fourth.info["stokes"]["from_cache"] is True


def test_a_cache_folder_that_cannot_be_written_costs_the_cache_not_the_result(tmp_path):
    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder")
    grid = PeriodicGrid(16, 4.0)
    f, _, _ = cases.rotating_flow(grid)
    dom = SphereDomain(grid, marker_spacing=2.0, cache_dir=blocked)
    u = dom.solve_stokes(f)[0]
    fresh = SphereDomain(grid, marker_spacing=2.0, cache_dir=None).solve_stokes(f)[0]
    assert np.array_equal(u, fresh)
    note = dom.info["stokes"]["cache_note"]
    assert note.startswith("not cached") and str(blocked) in note, note


INTERRUPTED_FORMATION = """
import signal, sys
# a shell's background job starts with SIGINT ignored, and Python then keeps it ignored
signal.signal(signal.SIGINT, signal.default_int_handler)
from activefiber.grid import PeriodicGrid, SphereDomain
dom = SphereDomain(PeriodicGrid(64, 2.4), cache_dir=sys.argv[1])
print("forming", flush=True)
dom.prepare()  # minutes of column solves at n = 64
print("formed", flush=True)
"""


def test_ctrl_c_during_matrix_formation_stops_at_once_and_caches_nothing(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    cache = tmp_path / "cache"
    p = subprocess.Popen([sys.executable, "-c", INTERRUPTED_FORMATION, str(cache)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "forming"
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    sent = time.monotonic()
    out, err = p.communicate(timeout=120)
    waited = time.monotonic() - sent
    assert "formed" not in out and "KeyboardInterrupt" in err, (out, err)
    # the formation alone takes ~50 s at n = 64 on 2 idle cores; stopping takes one column
    assert waited < 10.0, waited
    assert not cache.exists() or not any(cache.iterdir())


def test_bad_scenes_and_arguments_raise_value_error_before_formation():
    grid = PeriodicGrid(24, BOX)
    for spacing in (0.0, -0.1, 4.01):
        with pytest.raises(ValueError, match="marker_spacing"):
            SphereDomain(grid, marker_spacing=spacing)
    with pytest.raises(ValueError, match="kernel support"):
        SphereDomain(grid, radius=1.3)
    with pytest.raises(ValueError, match="inset"):
        SphereDomain(grid, inset=3.0)
    with pytest.raises(ValueError, match="kernel"):
        SphereDomain(grid, kernel="nope")
    with pytest.raises(ValueError, match="grid"):
        SphereDomain("grid")
    # ~1.5e6 markers: 8 (3 Nb)² bytes ~ 1.7e14, refused with the bytes in the message
    big = PeriodicGrid(256, 2.4)
    with pytest.raises(ValueError, match=r"needs \d{15} bytes"):
        SphereDomain(big, marker_spacing=0.3)
    dom = SphereDomain(PeriodicGrid(16, 4.0), marker_spacing=3.0)
    nb = len(dom.markers)
    with pytest.raises(ValueError, match="f: shape"):
        dom.solve_stokes(np.zeros((3, 16, 16)))
    with pytest.raises(ValueError, match="f: complex values are not allowed"):
        dom.solve_stokes(np.zeros((3, 16, 16, 16), dtype=complex))
    g = np.zeros((2, 16, 16, 16))
    with pytest.raises(ValueError, match="boundary_values"):
        dom.solve_helmholtz(g, KAPPA, np.zeros((nb, 3)))
    with pytest.raises(ValueError, match="kappa"):
        dom.solve_helmholtz(g, -1.0, np.zeros((nb, 2)))


@pytest.mark.parametrize("nu", [0.0, 1.0])
def test_anchored_q_relaxes_to_the_harmonic_extension_of_the_boundary_value(nu, tmp_path):
    """Passive suspension, D_R = 0, D_T = 1: the steady Q solves ΔQ = 0 inside with
    Q = Q_b = ν nn + (1 - ν)/2 (I - nn) on the sphere. nn - I/3 is the trace on the unit sphere
    of the harmonic l = 2 field xx - r² I/3, so Q = a I + b (xx - r² I/3 + I/3) with
    a = (1 - ν)/2, b = (3ν - 1)/2. Plain IB is first order at the wall with a large constant: at
    n = 32 the error inside r < 0.7 is 4% of |b|; a 20% change of ν nn (at ν = 1) or of
    (1 - ν)/2 (at ν = 0) moves the solution there by 13% and 7% of |b|."""
    from activefiber import Scene, Simulation

    n, length = 32, 2.8
    scene = Scene.from_dict({
        "domain": {"kind": "sphere", "n": n, "length": length},
        "suspension": {"sigma_a": 0.0, "D_R": 0.0, "D_T": 1.0, "beta": 0.0, "nu": nu, "perturbation": 0.0},
        "fiber": {"enabled": False},
        "time": {"dt": 1.0, "steps": 20},
        "output": {"path": str(tmp_path / "anchoring.h5"), "every": 20, "fields": "none"},
    })
    sim = Simulation(scene, cache_dir=tmp_path / "cache").build()
    sim.stepper.run(20)  # (I - Δ) per step: the slowest mode decays by 1/(1 + π²) a step
    q = sim.stepper.q()
    sim.close()
    x = PeriodicGrid(n, length).nodes("center")
    r2 = np.einsum("...i,...i->...", x, x)
    a, b = (1 - nu) / 2, (3 * nu - 1) / 2
    inner = r2 < 0.7**2
    for c, (i, j) in enumerate(((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
        d = float(i == j)
        exact = a * d + b * (x[..., i] * x[..., j] - r2 * d / 3 + d / 3)
        err = np.abs(q[c] - exact)[inner].max()
        assert err < 0.06 * abs(b), (nu, (i, j), err)


def test_isotropic_suspension_inside_drives_no_flow_whatever_the_anchored_exterior_holds(tmp_path):
    """The active stress acts only inside the sphere (σ_a ∇·(χQ), χ the ball's indicator): with
    Q = I/3 inside, χQ/3 has a pure-gradient divergence, which the pressure absorbs exactly on the
    MAC grid, so the first step's flow is zero, although the exterior holds the anisotropic
    anchoring ν nn + (1 - ν)/2 (I - nn) extended radially (whose divergence is not a gradient)."""
    from activefiber import Scene, Simulation

    scene = Scene.from_dict({
        "domain": {"kind": "sphere", "n": 16, "length": 4.0},
        "suspension": {"sigma_a": -1.0, "nu": 0.1, "perturbation": 0.0},
        "fiber": {"enabled": False},
        "time": {"dt": 0.01, "steps": 1},
        "output": {"path": str(tmp_path / "inert.h5"), "every": 1, "fields": "none"},
    })
    sim = Simulation(scene, cache_dir=tmp_path / "cache").build()
    q = sim.stepper.q()
    outside = ~sim.inside
    assert np.abs(q[0][outside] - 1 / 3).max() > 0.1  # the exterior is anisotropic
    sim.stepper.run(1)
    assert np.abs(sim.stepper.velocity()).max() < 1e-13
    sim.close()


def _both_cases(n, length, markers):
    """Interior errors of the rotating flow and the Helmholtz problem (default spacing and
    inset) and the domain's info, for one marker set."""
    grid = PeriodicGrid(n, length)
    dom = SphereDomain(grid, markers=markers)
    f, exact, inside = cases.rotating_flow(grid)
    u, _q = dom.solve_stokes(f)
    g, b, hexact, hinside = cases.helmholtz(grid, KAPPA, dom.markers)
    phi = dom.solve_helmholtz(g, KAPPA, b)
    info = dom.info
    assert info["markers"] == markers
    return cases.relative_error(u, exact, inside), cases.relative_error(phi, hexact, hinside), info


def test_symmetric_markers_are_no_less_accurate_than_the_fibonacci_lattice():
    # benchmarks/results/symmetric_markers_accuracy.md, n = 32 (box 2.8), default spacing and
    # inset: the Fibonacci lattice (541 markers) gives 0.365% (Stokes) and 0.739% (Helmholtz),
    # the symmetric set (544) 0.337% and 0.737%
    es, hs, info = _both_cases(32, 2.8, "symmetric")
    assert es <= 0.00365 and hs <= 0.00739, (es, hs)
    # the Fibonacci lattice's marker density, rounded to a multiple of 8; the 8 blocks of N/8
    # hold (3N)²/8 doubles
    assert info["nb"] == 544
    for f in (info["stokes"], info["helmholtz"][KAPPA]):
        assert f["bytes"] == f["dim"] ** 2


def test_marker_set_names_are_checked():
    with pytest.raises(ValueError, match='markers = "hexagonal" is not allowed: "symmetric" or "fibonacci"'):
        SphereDomain(PeriodicGrid(24, BOX), markers="hexagonal")
