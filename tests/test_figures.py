"""Figures and run-file time series: every figure is written, its saved numbers equal the analysis
functions applied to the run's arrays, and synthetic runs with known answers come out right."""

import sys

import numpy as np
import pytest

from activefiber import Scene, Simulation, analysis as an, open_run, runs
from activefiber.cli import main
from activefiber.figures import conformation_image, make_figures, write_movie
from activefiber.output import RunWriter

pytestmark = pytest.mark.filterwarnings("ignore:Mean of empty slice")  # bins no pair reaches

PER_FIBER_RUN = ("conformation", "displacement", "fiber_order_section", "suspension_section")
ACROSS_RUNS = ("fiber_order", "suspension_order", "persistence_length", "fiber_extent",
               "correlation_fiber_tracers")


def tiny_run(name, tmp, beta=None):
    data = Scene.builtin(name).to_dict()
    data["domain"].update(n=16, length=4.0)
    data["time"].update(steps=10, t_end=0.0)
    data["fiber"]["relax_steps"] = min(data["fiber"]["relax_steps"], 50)
    data["tracers"]["count"] = min(data["tracers"]["count"], 50)
    if beta is not None:
        data["suspension"]["beta"] = beta
    data["output"].update(path=str(tmp / f"{name}.h5"), every=2, checkpoint_every=10)
    return Simulation(Scene.from_dict(data, name=name), cache_dir=tmp / "cache").run()


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("runs")
    paths = [tiny_run("paper-beta0", tmp), tiny_run("paper-beta0.2", tmp), tiny_run("tracers", tmp)]
    out = tmp / "figures"
    return paths, out, make_figures(paths, out)


def test_every_figure_is_written_for_fiber_and_tracer_runs(tiny_runs):
    paths, out, report = tiny_runs
    names = [f"{p.stem}_{fig}" for p in paths[:2] for fig in PER_FIBER_RUN]
    names += [f"tracers_{fig}" for fig in ("displacement", "suspension_section")] + list(ACROSS_RUNS)
    for name in names:
        for ext in ("png", "npz"):
            assert (out / f"{name}.{ext}").stat().st_size > 0, f"{name}.{ext}"
    assert len(report.written) == 2 * len(names)
    skipped = {(fig, run) for fig, run, _ in report.skipped}
    assert skipped == {(f, "tracers") for f in ("conformation", "fiber_order_section", "fiber_order",
                                                 "persistence_length", "fiber_extent")}


def test_saved_displacement_correlation_equals_the_analysis_function(tiny_runs):
    paths, out, _ = tiny_runs
    for path, which in ((paths[1], "fiber"), (paths[2], "tracers")):
        saved = np.load(out / f"{path.stem}_displacement.npz")
        with open_run(path) as run:
            x = run.fiber if which == "fiber" else run.tracers
            assert len(x) == 6
            assert saved["lags"].tolist() == [1, 2, 4, 5]
            edges = np.linspace(0.0, 2.0, 41)
            for lag, c in zip(saved["lags"], saved["C"]):
                origins = np.unique(np.round(np.linspace(0, 5 - lag, min(4, 6 - lag))).astype(int))
                direct = np.nanmean([an.displacement_correlation(x[o], x[o + lag], edges)[1]
                                     for o in origins], axis=0)
                np.testing.assert_allclose(c, direct, rtol=1e-12, atol=1e-12, equal_nan=True)
            np.testing.assert_allclose(saved["dt"], saved["lags"] * 2 * run.scene.time.dt, rtol=1e-12)


def test_saved_fiber_order_persistence_and_extent_equal_the_analysis_functions(tiny_runs):
    paths, out, _ = tiny_runs
    order = np.load(out / "fiber_order.npz")
    ell = np.load(out / "persistence_length.npz")
    extent = np.load(out / "fiber_extent.npz")
    assert order["beta"].tolist() == [0.0, 0.2]
    for k, path in enumerate(paths[:2]):
        with open_run(path) as run:
            centers = runs.lattice_centers(1.0, 0.2)
            for i, x in enumerate(run.fiber):
                res = an.fiber_nematic(x, centers, 0.2)
                assert order[f"s_f_{k}"][i] == pytest.approx(np.nanmean(res["s_f"]), rel=1e-12)
                assert ell[f"ell_p_{k}"][i] == pytest.approx(an.persistence_length(x, 5).mean(), rel=1e-12)
                assert extent[f"mean_radius_{k}"][i] == pytest.approx(np.mean(np.sqrt((x**2).sum(1))), rel=1e-12)
            np.testing.assert_array_equal(order[f"t_{k}"], run.times)


def test_saved_suspension_order_is_the_runs_in_sphere_mean(tiny_runs):
    paths, out, _ = tiny_runs
    saved = np.load(out / "suspension_order.npz")
    assert saved["runs"].tolist() == ["paper-beta0", "tracers", "paper-beta0.2"]
    with open_run(paths[2]) as run:
        np.testing.assert_array_equal(saved["s_1"], run.diagnostic("order_mean"))
        # the simulator's diagnostic equals the mean order over the cells inside the sphere
        # only when full fields are stored; here the run stores the mid-plane: check the section
        sec = np.load(out / "tracers_suspension_section.npz")
        q = run.field("Q_mid")[-1]
        s = an.suspension_order(q, "sym6", 0)
        inside = an.disk_mask(sec["u"], sec["v"], 1.0)
        np.testing.assert_allclose(sec["s"][inside], s[inside], rtol=1e-12)
        assert np.isnan(sec["s"][~inside]).all()


def test_suspension_order_from_full_fields_matches_the_diagnostic(tmp_path):
    data = Scene.builtin("tracers").to_dict()
    data["domain"].update(n=16, length=4.0)
    data["time"].update(steps=4, t_end=0.0)
    data["tracers"]["count"] = 10
    data["output"].update(path=str(tmp_path / "full.h5"), every=2, fields="full")
    path = Simulation(Scene.from_dict(data), cache_dir=tmp_path / "cache").run()
    with open_run(path) as run:
        diag = runs.suspension_order(run)
        full = runs.suspension_order(run, source="Q")
    assert diag["source"] == "diagnostic" and full["source"] == "Q"
    np.testing.assert_allclose(full["s"], diag["s"], rtol=1e-10)


# ---------------------------------------------------------------- synthetic runs, known answers


def synthetic_run(path, frames, q_mid=None, order_mean=None):
    """A run file holding the given fiber frames (and mid-plane Q) at times 0, 1, 2, ..."""
    scene = Scene.builtin("paper-beta0.1").to_dict()
    scene["domain"].update(n=16, length=4.0)
    layout = {"fiber": frames.shape[1], "tracers": 0, "fields": {}, "diagnostics": [],
              "timings": [], "state": {"fiber": (frames.shape[1:], "f8")}}
    if q_mid is not None:
        layout["fields"] = {"Q_mid": (6, 16, 16)}
        layout["diagnostics"] = ["order_mean"]
    w = RunWriter(path, layout, Scene.from_dict(scene).to_toml(), "test")
    for i, x in enumerate(frames):
        data = {"fiber/X": x}
        if q_mid is not None:
            data["fields/Q_mid"] = q_mid
            data["diagnostics/order_mean"] = order_mean
        w.write_frame(i, float(i), data)
    w.close()
    return path


def test_rigidly_rotating_circle_gives_one_minus_r2_over_2a2_and_the_cosine_persistence(tmp_path):
    a, n_pts, omega = 0.6, 200, 0.3
    phi = 2 * np.pi * np.arange(n_pts + 1) / n_pts
    frames = np.array([np.stack([a * np.cos(phi + omega * t), a * np.sin(phi + omega * t),
                                 0 * phi], axis=1) for t in range(5)])
    with open_run(synthetic_run(tmp_path / "circle.h5", frames)) as run:
        corr = runs.displacement_correlation(run, which="fiber")
        lp = runs.persistence_length(run)
        extent = runs.fiber_extent(run)
    np.testing.assert_allclose(extent["mean_radius"], a, rtol=1e-12)
    # the closing point repeats the first: one point of N + 1 counted twice, still at distance a
    np.testing.assert_allclose(extent["gyration"], a * np.sqrt(1 - (1 / (n_pts + 1)) ** 2), rtol=1e-9)
    ok = np.isfinite(corr["C"][0])
    width = 2.0 / 40
    for c in corr["C"]:
        np.testing.assert_allclose(c[ok], 1 - corr["r"][ok] ** 2 / (2 * a * a), atol=1.2 * width / a)
    assert (corr["C"][:, corr["r"] > 1.5 * a][:, :3] < 0).all()  # negative beyond √2 a
    theta = 2 * np.pi / n_pts
    ds = np.array([1, 2, 3]) * 2 * a * np.sin(theta / 2)
    expect = (ds**2).sum() / (ds * -np.log(np.cos(np.array([1, 2, 3]) * theta))).sum()
    assert lp["ell_p"] == pytest.approx(np.full(5, expect), rel=1e-9)  # the regular polygon


def test_straight_translating_fiber_has_unit_correlation_order_and_infinite_persistence(tmp_path):
    s = np.linspace(-0.7, 0.7, 70)
    line = np.stack([s, 0 * s, 0 * s], axis=1)
    frames = np.array([line + [0.0071 + 0.0137 * t, 0.0, 0.0] for t in range(4)])
    q = np.zeros((6, 16, 16))
    q[0] = 1.0  # Q = x x: the uniaxial delta, s = 1, director x
    with open_run(synthetic_run(tmp_path / "line.h5", frames, q, 0.25)) as run:
        corr = runs.displacement_correlation(run, which="fiber")
        order = runs.fiber_order(run)
        sec = runs.fiber_order_section(run, frame=0, n=20)
        lp = runs.persistence_length(run)
        susp = runs.suspension_order_section(run)
        mid = runs.suspension_order(run, source="Q_mid")
    c = corr["C"][np.isfinite(corr["C"])]
    np.testing.assert_allclose(c, 1.0, rtol=1e-12)
    np.testing.assert_allclose(order["s_f"], 1.0, rtol=1e-12)
    assert (order["occupied"] == 9).all()  # lattice points x = -0.8 .. 0.8 on the axis
    hit = sec["count"] > 0
    np.testing.assert_allclose(sec["s_f"][hit], 1.0, rtol=1e-12)
    np.testing.assert_allclose(np.abs(sec["director"][hit][:, 0]), 1.0, rtol=1e-12)
    assert np.isinf(lp["ell_p"]).all()
    inside = np.isfinite(susp["s"])
    np.testing.assert_allclose(susp["s"][inside], 1.0, rtol=1e-12)
    np.testing.assert_allclose(np.abs(susp["director"][inside][:, 0]), 1.0, rtol=1e-12)
    np.testing.assert_allclose(mid["s"], 1.0, rtol=1e-12)


def test_default_lags_double_from_one_to_the_last_frame():
    assert runs.default_lags(6) == [1, 2, 4, 5]
    assert runs.default_lags(2) == [1]
    assert runs.default_lags(1) == []
    assert runs.default_lags(101) == [1, 4, 32, 100]


def test_lattice_centers_count_the_lattice_points_in_the_ball():
    assert len(runs.lattice_centers(1.0, 1.0)) == 7  # origin and the six unit vectors
    # spacing 0.5: integer points of norm² <= 4 on the lattice Z³: 1 + 6 + 12 + 8 + 6 = 33
    assert len(runs.lattice_centers(1.0, 0.5)) == 33


# ---------------------------------------------------------------- movie and command line


def test_conformation_frame_has_the_requested_size_and_shows_the_fiber():
    s = np.linspace(-0.7, 0.7, 50)
    img = conformation_image(np.stack([s, 0 * s, 0 * s], axis=1), size=160)
    assert img.shape == (160, 160, 3) and img.dtype == np.uint8
    coloured = (img.max(axis=2).astype(int) - img.min(axis=2)) > 60  # viridis, not the grey sphere
    assert coloured.sum() > 30


def test_movie_without_imageio_ffmpeg_says_how_to_install_it(tiny_runs, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    paths = tiny_runs[0]
    with pytest.raises(ModuleNotFoundError, match=r"activefiber\[movie\]"):
        write_movie(paths[0])
    assert main(["movie", str(paths[0])]) == 2
    assert "imageio-ffmpeg" in capsys.readouterr().err


def test_figures_command_lists_the_files_and_what_it_skipped(tiny_runs, tmp_path, capsys):
    paths = tiny_runs[0]
    assert main(["figures", str(paths[2]), "-o", str(tmp_path / "f")]) == 0
    out, err = capsys.readouterr()
    assert len(out.split()) == 2 * 4  # tracers_displacement, tracers_suspension_section, two series
    assert err.count("skipped") == 5 and "no fiber in the run" in err
