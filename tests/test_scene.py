"""Scenes: TOML round trip, defaults, and every invalid field reported at once."""

import math

import pytest

from activefiber import SceneError
from activefiber.scene import Scene, builtin_names


def test_every_builtin_scene_loads_and_round_trips():
    names = builtin_names()
    for required in ("quickstart", "paper-beta0", "paper-beta0.1", "paper-beta0.2", "tracers",
                     "periodic-suspension", "passive-relaxation"):
        assert required in names
    for name in names:
        scene = Scene.builtin(name)
        again = Scene.from_toml(scene.to_toml())
        assert again == scene


def test_defaults_are_the_papers_parameters():
    s = Scene()
    assert (s.suspension.sigma_a, s.suspension.D_T, s.suspension.D_R, s.suspension.nu) == (-1.0, 5e-4, 1e-3, 0.1)
    assert (s.fiber.E, s.fiber.K, s.fiber.phi) == (1e-4, 10.0, 0.15)


def test_all_problems_reported_at_once():
    text = """
    [domain]
    n = 15
    kernel = "gauss"
    colour = "red"
    [fiber]
    K = -1.0
    E = "stiff"
    [time]
    dt = 0.001
    [extra]
    a = 1
    """
    with pytest.raises(SceneError) as err:
        Scene.from_toml(text)
    fields = {p[0] for p in err.value.problems}
    assert {"domain.n", "domain.kernel", "domain.colour", "fiber.K", "fiber.E", "extra"} <= fields
    msg = str(err.value)
    assert "domain.n = 15" in msg and "fiber.K = -1.0" in msg and "unknown field" in msg
    assert isinstance(err.value, ValueError)


def test_sphere_outside_the_box_is_refused_with_the_needed_size():
    with pytest.raises(SceneError, match="domain.length = 2.2.*larger than 2.474"):
        Scene.from_dict({"domain": {"n": 32, "length": 2.2, "radius": 1.0}, "time": {"dt": 0.01}})


def test_dt_beyond_the_fiber_limit_is_refused_with_the_limit():
    h = 2.4 / 64
    limit = 50 * h**2 / 10  # the stretching limit of docs/model.md §2.9 (K = 10; bending is far looser)
    with pytest.raises(SceneError, match=f"{limit:.4g}"):
        Scene.from_dict({"domain": {"n": 64, "length": 2.4}, "time": {"dt": 1.01 * limit}})
    ok = Scene.from_dict({"domain": {"n": 64, "length": 2.4}, "time": {"dt": 1.01 * limit, "allow_unstable_dt": True}})
    assert ok.time.dt > limit
    # no fiber: no limit
    assert Scene.from_dict({"fiber": {"enabled": False}, "time": {"dt": 1.0}}).fiber_dt_limit() == math.inf


def test_dt_limit_follows_the_fiber_scheme():
    h = 2.4 / 64
    explicit, implicit = 50 * h**2 / 10, 400 * h**2 / 10  # docs/fiber.md, "Time schemes" (K = 10)
    with pytest.raises(SceneError, match=f'explicit fiber stability limit {explicit:.4g}.*time.fiber_scheme = "implicit"'):
        Scene.from_dict({"domain": {"n": 64, "length": 2.4}, "time": {"dt": 2 * explicit}})
    ok = Scene.from_dict({"domain": {"n": 64, "length": 2.4}, "time": {"dt": 2 * explicit, "fiber_scheme": "implicit"}})
    assert ok.fiber_dt_limit() == pytest.approx(implicit)
    # SBDF2: 4x the explicit limit (crates/fiber/src/stability.rs, SBDF2_STRETCH)
    ok = Scene.from_dict({"domain": {"n": 64, "length": 2.4}, "time": {"dt": 2 * explicit, "fiber_scheme": "sbdf2"}})
    assert ok.fiber_dt_limit() == pytest.approx(4 * explicit)
    with pytest.raises(SceneError, match="sbdf2 fiber stability limit"):
        Scene.from_dict({"domain": {"n": 64, "length": 2.4}, "time": {"dt": 5 * explicit, "fiber_scheme": "sbdf2"}})
    with pytest.raises(SceneError, match=f"implicit fiber stability limit {implicit:.4g}"):
        Scene.from_dict({"domain": {"n": 64, "length": 2.4}, "time": {"dt": 1.01 * implicit, "fiber_scheme": "implicit"}})
    with pytest.raises(SceneError, match="time.fiber_scheme = 'crank'.*explicit, implicit"):
        Scene.from_dict({"time": {"fiber_scheme": "crank"}})
    # adaptive: the ladder's smallest step must be stable, the largest need not be
    grid = {"n": 64, "length": 2.4}
    ok = Scene.from_dict({"domain": grid, "time": {"dt": 7 * explicit, "adaptive": True, "adaptive_levels": 4}})
    assert ok.time.dt > ok.fiber_dt_limit()
    with pytest.raises(SceneError, match=r"time.dt = .*smallest adaptive step dt/2\^2 = .*explicit fiber stability limit.*adaptive_levels"):
        Scene.from_dict({"domain": grid, "time": {"dt": 4.5 * explicit, "adaptive": True, "adaptive_levels": 3}})


def test_wrong_types_are_named():
    with pytest.raises(SceneError, match="domain.n = 32.5: must be an integer"):
        Scene.from_dict({"domain": {"n": 32.5}})
    with pytest.raises(SceneError, match="fiber.enabled = 'yes': must be a boolean"):
        Scene.from_dict({"fiber": {"enabled": "yes"}})
    with pytest.raises(SceneError, match="fiber.E = .*: must be a finite number"):  # found by the fuzz test
        Scene.from_dict({"fiber": {"E": 9 ** 400}})


def test_unknown_builtin_lists_the_available_ones():
    with pytest.raises(SceneError, match="quickstart"):
        Scene.load("no-such-scene")


def test_t_end_sets_the_step_count():
    s = Scene.from_dict({"time": {"dt": 0.01, "t_end": 1.0}, "fiber": {"enabled": False}})
    assert s.time.total_steps() == 100


@pytest.mark.parametrize("data, field", [
    ({"domain": {"n": 0}}, "domain.n"),
    ({"domain": {"length": 1e308}, "time": {"t_end": 1e308}, "fiber": {"enabled": False}}, "time.t_end"),
    ({"time": {"steps": 10**12}}, "time.steps"),
    ({"output": {"path": ""}}, "output.path"),
    ({"output": {"path": "."}}, "output.path"),
    ({"domain": {"markers": "hexagonal"}}, "domain.markers"),
])
def test_impossible_values_get_one_scene_error_naming_the_field(data, field):
    with pytest.raises(SceneError) as err:
        Scene.from_dict(data)
    assert [p[0] for p in err.value.problems] == [field]


def test_a_wrong_typed_field_is_reported_once_not_echoed_by_checks_that_depend_on_it():
    # with n of the wrong type, the dt limit (which needs h = length / n) is not checked on the default n
    with pytest.raises(SceneError) as err:
        Scene.from_dict({"domain": {"n": "64", "length": 2.0}, "time": {"dt": 0.5}})
    assert [p[0] for p in err.value.problems] == ["domain.n"]


def test_binary_and_deeply_nested_files_are_scene_errors(tmp_path):
    (tmp_path / "binary.toml").write_bytes(bytes(range(256)))
    (tmp_path / "deep.toml").write_text("a = " + "[" * 100000 + "]" * 100000)
    for name in ("binary.toml", "deep.toml"):
        with pytest.raises(SceneError):
            Scene.load(tmp_path / name)


def test_scenes_that_cannot_fit_or_exceed_the_memory_are_refused_naming_the_field():
    # volume fraction π r_h² L / (4π R³/3) with r_h = 1.4685 h, h = 3.4/32: L = 500 gives 9.13
    with pytest.raises(SceneError, match=r"fiber.length = 500.0: fills 9.13 times the volume"):
        Scene.from_dict({"fiber": {"length": 500.0}, "domain": {"n": 32, "length": 3.4}})
    # the random walk needs ds < R/4: at n = 16 in a 3.4 box, ds_over_h = 1.9 gives ds = 0.40
    with pytest.raises(SceneError, match=r"fiber.ds_over_h = 1.9: gives a walk step ds = 0.4037"):
        Scene.from_dict({"fiber": {"ds_over_h": 1.9}, "domain": {"n": 16, "length": 3.4}})
    # 1e8 tracers, a 2048³ grid, a fiber of 1e9 points: each more memory than a machine has
    for data, name in [({"tracers": {"count": 10**12}}, "tracers.count"), ({"domain": {"n": 8192, "length": 2.4}}, "domain.n"),
                       ({"fiber": {"ds_over_h": 1e-7}}, "fiber.ds_over_h")]:
        with pytest.raises(SceneError, match=rf"{name} = .*GB, more than the .* GB this machine has available"):
            Scene.from_dict(data)
    # a marker spacing of 0.01 h at n = 256: 1.4e9 markers (32 GB for their coordinates alone)
    # aborted the process in the engine before its matrix check; the boundary matrices need 80 bytes
    # per marker pair, beyond any machine
    with pytest.raises(SceneError, match=r"domain.marker_spacing = 0.01: .*GB.*sphere's boundary matrices"):
        Scene.from_dict({"domain": {"n": 256, "marker_spacing": 0.01}, "time": {"allow_unstable_dt": True}})
    assert Scene.builtin("paper-beta0.2").fiber_points() == 3518  # L = 65.95 at ds = h/2: M = 3517


@pytest.mark.parametrize("text", [
    "[" + ".".join(["a"] * 5000) + "]\nx = 1",  # a table header 5000 deep: parsed, but its repr recursed
    "a = " + "{b = " * 3000 + "1" + "}" * 3000,  # inline tables: the parser itself recursed
    "[domain." + ".".join(["t"] * 100000) + "]",
])
def test_tables_nested_deeply_are_scene_errors_naming_the_file(tmp_path, text):
    path = tmp_path / "deep.toml"
    path.write_text(text)
    with pytest.raises(SceneError) as err:
        Scene.load(path)
    assert str(path) in str(err.value) or err.value.problems[0][0] in ("a", "domain.t")
    assert len(str(err.value)) < 2000  # the value is shown cut short, not in full


def test_a_parse_error_names_the_file_and_the_line(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[domain]\nn = 32\nlength = \n")
    with pytest.raises(SceneError) as err:
        Scene.load(path)
    (field, value, allowed), = err.value.problems
    assert (field, value) == ("scene", str(path))
    assert "not valid TOML" in allowed and "line 3" in allowed


def test_every_problem_of_a_multi_error_scene_names_its_field():
    # n and dt of the wrong type, in their sections and (a common slip) above every header
    for data, names in [({"domain": {"n": "64"}, "time": {"dt": "x"}}, ["domain.n", "time.dt"]),
                        ({"n": "64", "dt": "x"}, ["n", "dt"])]:
        with pytest.raises(SceneError) as err:
            Scene.from_dict(data)
        assert [p[0] for p in err.value.problems] == names
        msg = str(err.value)
        assert all(f"  - {name} = " in msg for name in names)
    with pytest.raises(SceneError, match=r"dt is a field of \[time\]"):
        Scene.from_dict({"dt": 0.1})


@pytest.mark.parametrize("text", ["", "# only a comment\n", 'name = "nothing"\n'])
def test_a_scene_file_that_sets_nothing_is_refused_with_the_builtin_scenes(tmp_path, text):
    path = tmp_path / "empty.toml"
    path.write_text(text)
    with pytest.raises(SceneError) as err:
        Scene.load(path)
    (field, value, allowed), = err.value.problems
    assert (field, value) == ("scene", str(path))
    assert "sets no field" in allowed and all(name in allowed for name in builtin_names())


def test_a_file_scene_without_output_path_writes_its_stem(tmp_path):
    (tmp_path / "my-run.toml").write_text("[time]\nsteps = 3\n")
    (tmp_path / "kept.toml").write_text('[output]\npath = "elsewhere.h5"\nevery = 3\n')
    assert Scene.load(tmp_path / "my-run.toml").output.path == "my-run.h5"
    assert Scene.load(tmp_path / "kept.toml").output.path == "elsewhere.h5"
    assert Scene.from_toml("[time]\nsteps = 3\n").output.path == "run.h5"  # text, not a file: no stem


def test_simulation_takes_a_builtin_name_or_a_file_and_refuses_other_kinds(tmp_path):
    from activefiber import Simulation

    sim = Simulation("quickstart", output=tmp_path / "q.h5")
    assert sim.scene == Scene.builtin("quickstart") and sim.path == tmp_path / "q.h5"
    (tmp_path / "s.toml").write_text("[time]\nsteps = 3\n")
    assert Simulation(tmp_path / "s.toml", output=tmp_path / "s.h5").scene.time.steps == 3
    with pytest.raises(SceneError, match="neither a TOML file nor a built-in scene"):
        Simulation("no-such-scene")
    with pytest.raises(TypeError, match="scene = 3: expected an activefiber.Scene"):
        Simulation(3)


def test_a_scene_that_would_take_days_is_refused_with_the_estimate_unless_allowed():
    from activefiber.scene import WORK_BOUNDS, WORK_RATES

    # the paper scene's setup and run are far inside the bounds
    paper = Scene.builtin("paper-beta0.2")
    est = paper.work_estimate()
    assert est["relaxation"] + est["factors"] < WORK_BOUNDS["setup"] and est["run"] < WORK_BOUNDS["run"]
    # relaxing its 3518 points 1e9 times: at 1 µs per point and step, 3.5e6 s
    with pytest.raises(SceneError) as err:
        Scene.from_dict({"fiber": {"relax_steps": 10**9}})
    (field, value, allowed), = err.value.problems
    assert (field, value) == ("fiber.relax_steps", 10**9) and "allow_long_run" in allowed
    amount, unit = allowed.split("at least ")[1].split(" ")[:2]
    seconds = float(amount) * (86400 if unit.startswith("days") else 3600)
    assert seconds == pytest.approx(WORK_RATES["relax_point_step"] * 3518 * 10**9, rel=2e-3)
    # 1e8 steps of a 64³ grid: at least 0.3 µs per cell and step, 91 days
    with pytest.raises(SceneError, match=r"time.steps = 100000000: the run \(1e\+08 steps of a 64³ grid.*at least 9[0-9.]+ days"):
        Scene.from_dict({"time": {"steps": 10**8}})
    # confirmed: accepted
    ok = Scene.from_dict({"time": {"steps": 10**8, "allow_long_run": True}})
    assert ok.work_estimate()["run"] > WORK_BOUNDS["run"]
