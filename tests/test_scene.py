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
