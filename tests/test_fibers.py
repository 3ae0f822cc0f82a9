"""Scenes with several fibers: the schema, the initial conformations, the coupling through the
fluid only, bitwise resume, the run file's offsets and the per-fiber analysis."""

import numpy as np
import pytest

from activefiber import Scene, Simulation, _engine, analysis as an, fiber as fib, open_run, runs
from activefiber.errors import SceneError
from activefiber.figures import make_figures


def scene(tmp_path, name="fibers", **sections):
    d = Scene.builtin("quickstart").to_dict()
    d["domain"].update(n=16, length=4.0)
    d["time"].update(steps=4, t_end=0.0)
    d["fiber"].update(relax_steps=50, count=3)
    d["output"].update(path=str(tmp_path / f"{name}.h5"), every=2, checkpoint_every=4, fields="none")
    for section, values in sections.items():
        d[section].update(values)
    return Scene.from_dict(d, name=name)


# ------------------------------------------------------------------------------ scene


def test_phi_is_shared_equally_and_lengths_can_be_given_per_fiber(tmp_path):
    one = scene(tmp_path, fiber={"count": 1})
    three = scene(tmp_path)
    assert three.fiber_lengths() == pytest.approx([one.fiber_length() / 3] * 3, rel=1e-15)
    each = scene(tmp_path, fiber={"length": 0.8})
    assert each.fiber_lengths() == [0.8] * 3
    given = scene(tmp_path, fiber={"lengths": [0.5, 1.0, 0.75]})
    # ds = h/2 = 0.125: 4, 8 and 6 segments
    assert given.fiber_point_counts() == [5, 9, 7] and given.fiber_points() == 21
    again = Scene.from_toml(given.to_toml())
    assert again == given and again.fiber.lengths == (0.5, 1.0, 0.75)


@pytest.mark.parametrize("fiber, field, says", [
    ({"lengths": [0.5, 1.0]}, "fiber.lengths", "2 lengths for fiber.count = 3"),
    ({"lengths": [0.5, -1.0, 1.0]}, "fiber.lengths", "each > 0"),
    ({"lengths": ["a"]}, "fiber.lengths", "a list of finite numbers"),
    ({"count": 0}, "fiber.count", "[1, 10000]"),
    ({"count": 2.5}, "fiber.count", "an integer"),
    ({"lengths": [1e9, 1.0, 1.0]}, "fiber.lengths", "together fill"),
])
def test_bad_fiber_counts_and_lengths_are_refused_naming_the_field(tmp_path, fiber, field, says):
    with pytest.raises(SceneError) as e:
        scene(tmp_path, fiber=fiber)
    problems = [(f, why) for f, _, why in e.value.problems]
    assert any(f == field and says in why for f, why in problems), problems


# ------------------------------------------------------------------------------ conformations


def test_walks_start_apart_and_relaxation_keeps_every_fiber_apart_from_every_other():
    params = fib.FiberParams(E=1e-4, K=10.0, beta=0.0, ds=0.02)
    x, offsets = fib.random_conformations([300, 200, 250], params.ds, radius=0.4, seed=3)
    assert list(offsets) == [0, 301, 502, 753] and x.shape == (753, 3)
    # one fiber: exactly the single walk
    np.testing.assert_array_equal(fib.random_conformations([300], params.ds, 0.4, 3)[0],
                                  fib.random_conformation(300, params.ds, 0.4, 3))
    xr, info = fib.relax(x, params, radius=0.4, offsets=offsets, max_steps=300)
    assert np.all(np.diff(info.energies) <= 0)
    fibers = an.split_fibers(xr, offsets)
    closest = min(np.linalg.norm(a[:, None] - b[None], axis=2).min()
                  for i, a in enumerate(fibers) for b in fibers[i + 1:])
    assert closest > 0.5 * params.ds, closest / params.ds
    # the same points as one fiber would join the fibers' ends by segments of arbitrary length
    # and miss the pairs across fibers that the offsets count
    d_all = fib.min_nonneighbour_distance(xr, 2 * params.ds, offsets)
    assert d_all is not None and d_all > 0.5 * params.ds


# ------------------------------------------------------------------------------ coupling


def passive_pair(tmp_path, separation, which):
    """Two bent fibers (or one of them, ``which`` in {"both", "first"}) in a passive periodic
    fluid; returns the first fiber's points after 30 steps and its displacement."""
    n, length = 32, 2.0
    s = Scene.from_dict({"domain": {"kind": "periodic", "n": n, "length": length},
                         "suspension": {"enabled": False},
                         "fiber": {"E": 1e-3, "K": 1.0, "length": 0.4},
                         "time": {"dt": 0.01, "steps": 30},
                         "output": {"path": str(tmp_path / "pair.h5"), "fields": "none"}})
    ds = s.fiber.ds_over_h * s.domain.h
    m, radius = 12, 0.2
    # an arc of radius 0.2 with chords ds (unstretched): only the bending relaxes
    theta = 2 * np.arcsin(ds / (2 * radius)) * (np.arange(m + 1) - m / 2)
    a = np.stack([radius * np.cos(theta) - radius, radius * np.sin(theta), np.zeros(m + 1)], axis=1)
    b = a + [separation, 0.0, 0.0]
    x, offsets = (np.vstack([a, b]), [0, m + 1, 2 * m + 2]) if which == "both" else (a, None)
    st = _engine.Stepper(s, None, np.ascontiguousarray(x), None, None, fiber_offsets=offsets)
    st.run(30)
    out = st.fiber()[: m + 1]
    return out, np.abs(out - a).max()


def test_two_far_fibers_in_a_passive_fluid_each_relax_as_alone_up_to_their_decaying_flow(tmp_path):
    alone, moved = passive_pair(tmp_path, 0.5, "first")
    near = np.abs(passive_pair(tmp_path, 0.5, "both")[0] - alone).max()
    far = np.abs(passive_pair(tmp_path, 1.0, "both")[0] - alone).max()
    assert moved > 1e-3  # the bent fiber does relax
    # the other fiber acts only through the fluid, by the flow of its force-free bending forces:
    # a stresslet, odd in r and falling off as 1/r², so doubling the distance divides the effect
    # by at least 4 (at half the box side the images' odd flows cancel as well); measured
    # 5.8% and 0.8% of the motion
    assert 0 < 4 * far < near < 0.1 * moved, (near, far, moved)


# ------------------------------------------------------------------------------ run files


@pytest.mark.parametrize("scheme", ["explicit", "implicit", "sbdf2"])
def test_a_three_fiber_scene_resumes_bitwise(tmp_path, scheme):
    def make(path, steps):
        return scene(tmp_path, output={"path": str(path), "checkpoint_every": 4},
                     time={"steps": steps, "fiber_scheme": scheme})

    full = Simulation(make(tmp_path / "full.h5", 8), cache_dir=tmp_path / "cache").run()
    half = tmp_path / "half.h5"
    Simulation(make(half, 8), cache_dir=tmp_path / "cache").run(until=5)
    Simulation(make(half, 8), resume=True, cache_dir=tmp_path / "cache").run()
    with open_run(full) as a, open_run(half) as b:
        assert np.abs(a.fiber[-1] - a.fiber[0]).max() > 1e-6
        np.testing.assert_array_equal(a.fiber[-1], b.fiber[-1])
        np.testing.assert_array_equal(a.fiber_offsets, b.fiber_offsets)


def test_the_run_file_stores_offsets_and_the_analysis_works_per_fiber(tmp_path):
    path = Simulation(scene(tmp_path, fiber={"lengths": [0.5, 1.0, 0.75]}), cache_dir=tmp_path / "cache").run()
    with open_run(path) as run:
        o = run.fiber_offsets
        assert list(o) == [0, 5, 14, 21] and run.fiber.shape[1:] == (21, 3)
        x = run.fiber
        lp = runs.persistence_length(run)
        per = lp["ell_p_per_fiber"]
        assert per.shape == (len(x), 3)
        for c in range(3):
            want = an.persistence_length_series(x[:, o[c]:o[c + 1]])
            np.testing.assert_array_equal(per[:, c], want)
        pooled = [np.concatenate([an.persistence_length(f) for f in an.split_fibers(xf, o)]).mean() for xf in x]
        np.testing.assert_allclose(lp["ell_p"], pooled, rtol=1e-15)
        ext = runs.fiber_extent(run)
        np.testing.assert_allclose(ext["mean_radius_per_fiber"][:, 1], np.linalg.norm(x[:, 5:14], axis=2).mean(axis=1))
        ds = run.to_xarray(fields=False)
        assert list(ds.fiber_id.values) == [0] * 5 + [1] * 9 + [2] * 7
    report = make_figures([path], tmp_path / "figures")
    saved = np.load(tmp_path / "figures" / "persistence_length.npz")
    np.testing.assert_array_equal(saved["ell_p_per_fiber_0"], per)
    assert not report.skipped or all(fig != "persistence_length" for fig, _, _ in report.skipped)


# ------------------------------------------------------------------------------ analysis


def test_nematic_order_of_several_fibers_never_counts_a_segment_joining_two():
    # three straight parallel fibers along x, side by side, the middle one reversed: s_f = 1 in
    # every ball; read as one fiber the two segments joining their ends (along y) would lower it
    line = np.stack([np.linspace(-0.3, 0.3, 13), np.zeros(13), np.zeros(13)], axis=1)
    x = np.vstack([line + [0, -0.1, 0], line[::-1], line + [0, 0.1, 0]])
    offsets = [0, 13, 26, 39]
    centre = [[0.3, 0.0, 0.0]]
    assert an.fiber_nematic(x, centre, 0.25, offsets=offsets)["s_f"][0] == pytest.approx(1.0, abs=1e-14)
    assert an.fiber_nematic(x, centre, 0.25)["s_f"][0] < 0.99
    seg = an.fiber_nematic(x, centre, 0.25, offsets=offsets)["count"][0]
    # the ball about x = 0.3 holds one of the two joining segments (the other is at x = -0.3)
    assert seg == an.fiber_nematic(x, centre, 0.25)["count"][0] - 1
    with pytest.raises(ValueError, match="offsets"):
        an.fiber_nematic(x, centre, 0.25, offsets=[0, 13, 40])


@pytest.mark.parametrize("offsets", [[0, 5], [0, -3, 22], [0, 11.5, 22], [0, 2**70, 22], [0, True, 22],
                                     [1, 11, 22], [0, 12, 11, 22], [0, 1, 22]])
def test_bad_offsets_are_refused_naming_them_before_any_work(offsets):
    params = fib.FiberParams(E=1e-4, K=10.0, beta=0.0, ds=0.02)
    x, _ = fib.random_conformations([10, 10], params.ds, 0.4, 1)
    for call in (lambda: fib.relax(x, params, 0.4, offsets=offsets),
                 lambda: fib.min_nonneighbour_distance(x, 0.1, offsets),
                 lambda: an.persistence_length(x, 3, offsets=offsets),
                 lambda: an.fiber_nematic(x, [[0.0, 0.0, 0.0]], 0.2, offsets=offsets)):
        with pytest.raises(ValueError, match=r"offsets = .* is not allowed; expected increasing integers \[0, \.\.\., 22\]"):
            call()


def test_several_fibers_step_identically_on_one_and_two_threads(tmp_path):
    import activefiber

    before = activefiber.get_num_threads()
    finals = []
    try:
        for threads in (1, 2):
            activefiber.set_num_threads(threads)
            s = scene(tmp_path, name=f"t{threads}", time={"steps": 6, "fiber_scheme": "implicit"}, fiber={"count": 4})
            with open_run(Simulation(s, cache_dir=tmp_path / "cache").run()) as run:
                finals.append(run.fiber[-1])
                moved = np.abs(run.fiber[-1] - run.fiber[0]).max()
    finally:
        activefiber.set_num_threads(before)
    assert moved > 1e-6
    np.testing.assert_array_equal(finals[0], finals[1])


def test_a_sweep_over_the_number_of_fibers_and_their_lengths_expands_and_validates(tmp_path):
    from activefiber.sweep import Sweep

    sweep = Sweep.from_dict({"base": "chromosomes", "mode": "zip",
                             "parameters": {"fiber.count": [1, 2], "fiber.lengths": [[2.0], [1.0, 3.0]]}})
    scenes = [sweep.scene(p, tmp_path) for p in sweep.points]
    assert [s.fiber_lengths() for s in scenes] == [[2.0], [1.0, 3.0]]
    with pytest.raises(SceneError, match="fiber.lengths"):
        Sweep.from_dict({"base": "chromosomes", "parameters": {"fiber.lengths": [[1.0, 2.0]]}})
