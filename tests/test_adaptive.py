"""The adaptive time step (``time.adaptive``) through the driver: validated fields, the step
per frame in the run file, the sphere's Q factor per level, and bitwise resume.

The engine's tests (``crates/engine/tests/adaptive.rs``, ``time_step_limit.rs``) show that an
undone substep is undone exactly and that the stretch control holds a fiber the fixed step
blows up; here the same is checked end to end in the sphere.
"""

import numpy as np
import pytest

from activefiber import Scene, Simulation, open_run
from activefiber.errors import SceneError
from test_simulation import tiny

STEPS = 8


def scene(tmp_path, name, steps=STEPS, **time):
    s = tiny("quickstart", tmp_path, steps=steps, time=time)
    d = s.to_dict()
    d["output"].update(path=str(tmp_path / name), every=2, checkpoint_every=4, fields="midplane")
    return Scene.from_dict(d)


@pytest.fixture(scope="module")
def warm(tmp_path_factory):
    """The sphere scene after 10 fixed half steps (past the first steps, in which the flow
    grows from nothing as the wall's boundary layer forms; after them max |u| varies by 6% over
    16 half steps), and the CFL tolerance its next half step meets with ratio 0.7 (a full
    step: 1.4)."""
    tmp = tmp_path_factory.mktemp("adaptive")
    s = scene(tmp, "warm.h5")
    sim = Simulation(scene(tmp, "warm.h5", dt=s.time.dt / 2), cache_dir=tmp / "cache").build()
    sim.stepper.run(10)
    st = sim.stepper
    state = (st.q(), st.fiber(), st.tracers())
    sim.close()
    # the next step's velocity is that of the current state
    probe = Simulation(scene(tmp, "probe.h5", dt=s.time.dt / 2), cache_dir=tmp / "cache").build()
    probe.stepper.set_state(0, 0.0, *state)
    probe.stepper.run(1)
    u = float(np.abs(probe.stepper.velocity()).max())
    probe.close()
    return u * (s.time.dt / 2) / s.domain.h / 0.7, state, tmp


@pytest.mark.parametrize("field, value", [("adaptive_levels", 0), ("adaptive_levels", 9), ("cfl", 0.0),
                                          ("max_dstretch", -1e-3)])
def test_adaptive_fields_out_of_range_are_refused_naming_the_field(field, value):
    d = Scene.builtin("quickstart").to_dict()
    d["time"].update(adaptive=True, **{field: value})
    with pytest.raises(SceneError, match=f"time.{field}"):
        Scene.from_dict(d).validate()


def test_a_sphere_step_rejected_to_half_steps_is_the_fixed_step_of_half_the_size(warm):
    cfl, state, tmp = warm
    a = Simulation(scene(tmp, "adaptive.h5", adaptive=True, adaptive_levels=2, cfl=cfl), cache_dir=tmp / "cache").build()
    assert set(a.stepper.info) >= {"helmholtz", "helmholtz_dt/2"}  # one Q factor per level
    dt = a.scene.time.dt
    b = Simulation(scene(tmp, "half.h5", dt=dt / 2), cache_dir=tmp / "cache").build()
    for sim in (a, b):
        sim.stepper.set_state(0, 0.0, *state)
    a.stepper.run(STEPS)
    b.stepper.run(2 * STEPS)
    np.testing.assert_array_equal(a.stepper.fiber(), b.stepper.fiber())
    np.testing.assert_array_equal(a.stepper.q(), b.stepper.q())
    assert abs(a.stepper.time - b.stepper.time) < 1e-12
    d = a.stepper.diagnostics()
    assert (d["dt"], d["dt_min"], d["substeps"], d["rejected_steps"]) == (dt / 2, dt / 2, 2 * STEPS, 1)
    assert "dt" not in b.stepper.diagnostics()
    a.close(), b.close()


def test_an_adaptive_run_stores_the_step_per_frame(warm):
    cfl, _, tmp = warm
    path = Simulation(scene(tmp, "frames.h5", adaptive=True, adaptive_levels=3, cfl=cfl / 2), cache_dir=tmp / "cache").run()
    with open_run(path) as run:
        dt = run.scene.time.dt
        np.testing.assert_allclose(run.times, run.steps * dt, rtol=0, atol=1e-12)
        steps, dt_min = run.diagnostic("substeps")[1:], run.diagnostic("dt_min")[1:]
        # each frame's substeps, none shorter than dt_min nor longer than dt, add up to 2 dt
        assert np.all(steps * dt_min <= 2 * dt + 1e-12) and np.all(steps >= 2), (steps, dt_min)
        assert dt_min.min() < dt and steps.max() > 2
        assert run.diagnostic("rejected_steps")[1:].sum() >= 1
        assert set(run.diagnostic("dt")) <= {dt, dt / 2, dt / 4}


@pytest.mark.parametrize("scheme", ["explicit", "sbdf2"])
def test_an_adaptive_run_resumes_bitwise_at_its_level(warm, scheme):
    # with SBDF2 the carried state holds its history too, restarted at every change of level
    cfl, _, tmp = warm
    kw = dict(adaptive=True, adaptive_levels=3, cfl=cfl / 2, fiber_scheme=scheme)
    full = Simulation(scene(tmp, f"full-{scheme}.h5", **kw), cache_dir=tmp / "cache").run()
    part = tmp / f"part-{scheme}.h5"
    Simulation(scene(tmp, part.name, **kw), cache_dir=tmp / "cache").run(until=5)
    Simulation(scene(tmp, part.name, **kw), resume=True, cache_dir=tmp / "cache").run()
    with open_run(full) as a, open_run(part) as b:
        np.testing.assert_array_equal(a.steps, b.steps)
        np.testing.assert_array_equal(a.fiber[-1], b.fiber[-1])
        np.testing.assert_array_equal(a.field("Q_mid")[-1], b.field("Q_mid")[-1])
        # resumed at its level: no rejection the uninterrupted run did not have
        rejected = a.diagnostic("rejected_steps")[1:].sum()
        assert rejected >= 1 and b.diagnostic("rejected_steps")[1:].sum() == rejected
