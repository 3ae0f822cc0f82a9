"""The simulator end to end: built-in scenes, linear growth, relaxation, resume, crashes."""

import io
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import activefiber
from activefiber import NumericalError, Scene, Simulation, open_run
from engine_scenes import engine_scene
from activefiber.output import carried_flat
from activefiber.scene import builtin_names

SPHERE_TINY = {"n": 16, "length": 4.0}


def tiny(name, tmp_path, steps=6, **sections):
    """A built-in scene shrunk to run in seconds."""
    data = Scene.builtin(name).to_dict()
    if data["domain"]["kind"] == "sphere":
        data["domain"].update(SPHERE_TINY)
    else:
        data["domain"]["n"] = 16
    data["time"].update(steps=steps, t_end=0.0)
    data["fiber"]["relax_steps"] = min(data["fiber"]["relax_steps"], 50)
    data["tracers"]["count"] = min(data["tracers"]["count"], 50)
    data["output"].update(path=str(tmp_path / f"{name}.h5"), every=2, checkpoint_every=4)
    for section, values in sections.items():
        data[section].update(values)
    return Scene.from_dict(data, name=name)


@pytest.mark.parametrize("name", builtin_names())
def test_tiny_version_of_every_builtin_scene_runs_end_to_end(name, tmp_path):
    scene = tiny(name, tmp_path)
    path = Simulation(scene, cache_dir=tmp_path / "cache").run()
    with open_run(path) as run:
        assert run.frames == 4  # initial + every 2 steps of 6
        np.testing.assert_array_equal(run.steps, [0, 2, 4, 6])
        assert np.all(np.isfinite(run.diagnostic("max_u")))
        if scene.fiber.enabled:
            assert run.fiber.shape[0] == 4 and np.all(np.isfinite(run.fiber))
        if scene.suspension.enabled:
            assert np.all(np.isfinite(run.diagnostic("order_mean")))
    assert path.with_suffix(".xdmf").exists()


def periodic_mode_rate(sigma_a, tmp_path, D_R=1e-3, D_T=5e-3, dt=0.02, steps=150):
    """Growth rate of max|u| for a periodic suspension perturbed by one shear mode."""
    n = 16
    scene = Scene.from_dict({
        "domain": {"kind": "periodic", "n": n, "length": 2 * np.pi},
        "suspension": {"sigma_a": sigma_a, "D_R": D_R, "D_T": D_T, "perturbation": 0.0},
        "fiber": {"enabled": False},
        "time": {"dt": dt, "steps": steps},
        "output": {"path": str(tmp_path / f"mode{sigma_a}.h5"), "every": steps, "fields": "none"},
    })
    sim = Simulation(scene, cache_dir=False).build()
    h = scene.domain.h
    x = (np.arange(n) + 0.5) * h - np.pi
    q = sim.stepper.q()
    q[1] += 1e-6 * np.cos(x)[:, None, None]  # Q_xy = ε cos x: the shear mode
    sim.stepper.set_state(0, 0.0, np.ascontiguousarray(q))
    amp0 = np.sum(sim.stepper.q()[1] * np.cos(x)[:, None, None])
    sim.stepper.run(steps)
    amp1 = np.sum(sim.stepper.q()[1] * np.cos(x)[:, None, None])
    sim.close()
    k2 = 4 * np.sin(h / 2) ** 2 / h**2
    return np.log(amp1 / amp0) / (steps * dt), -sigma_a / 5 - 6 * D_R - D_T * k2


def test_periodic_extensile_suspension_grows_at_the_linear_rate(tmp_path):
    rate, theory = periodic_mode_rate(-1.0, tmp_path)
    assert theory > 0.18
    assert abs(rate - theory) < 0.05 * theory


def test_periodic_contractile_suspension_decays(tmp_path):
    rate, theory = periodic_mode_rate(1.0, tmp_path)
    assert rate < 0 and abs(rate - theory) < 0.05 * abs(theory)


def test_passive_fiber_in_passive_fluid_loses_energy_monotonically(tmp_path):
    scene = tiny("passive-relaxation", tmp_path, steps=40, output={"every": 4})
    path = Simulation(scene, cache_dir=tmp_path / "cache").run()
    with open_run(path) as run:
        e = run.diagnostic("fiber_energy")
    assert len(e) == 11
    assert np.all(np.diff(e) <= 1e-15 * abs(e[0]))
    assert e[-1] < e[0]


def test_tracers_in_a_quiescent_suspension_do_not_move(tmp_path):
    # isotropic anchoring (nu = 1/3) and no perturbation: Q = I/3 everywhere, no active flow
    scene = tiny("tracers", tmp_path, steps=6, suspension={"nu": 1.0 / 3.0, "perturbation": 0.0})
    path = Simulation(scene, cache_dir=tmp_path / "cache").run()
    with open_run(path) as run:
        X = run.tracers
        assert np.abs(X[-1] - X[0]).max() < 1e-12
        assert run.diagnostic("max_u").max() < 1e-12


def coupled_final_state(tmp_path, dt, t_end):
    scene = Scene.from_dict({
        "domain": {"kind": "periodic", "n": 16, "length": 2.0},
        "suspension": {"beta": 0.5, "perturbation": 0.05, "D_T": 1e-3},
        "fiber": {"length": 1.0, "E": 1e-3, "K": 1.0, "relax_steps": 20, "ds_over_h": 1.0},
        "time": {"dt": dt, "t_end": t_end},
        "output": {"path": str(tmp_path / f"conv{dt}.h5"), "every": 1000, "fields": "none"},
    })
    sim = Simulation(scene, cache_dir=False)
    sim.run()
    with open_run(sim.path) as run:
        return run.fiber[-1], run.diagnostic("order_mean")[-1]


def test_coupled_step_is_first_order_in_dt(tmp_path):
    t_end = 0.8
    states = [coupled_final_state(tmp_path, dt, t_end) for dt in (0.04, 0.02, 0.01)]
    e1 = np.abs(states[0][0] - states[1][0]).max()
    e2 = np.abs(states[1][0] - states[2][0]).max()
    order = np.log2(e1 / e2)
    assert 0.8 < order < 1.25, (e1, e2, order)


# Both resume bitwise: the sphere's state is Q, X and the tracers; a periodic active
# suspension also carries the active force spectra its last Q solve formed, which the checkpoint
# saves ("carried").
PERIODIC_FIBER = {"fiber": {"enabled": True, "length": 3.0, "relax_steps": 0},
                  "suspension": {"beta": 0.2}, "time": {"dt": 0.002}}
# with the constraint stress the carried state is the last velocity (the fixed point's start)
FULL_MODEL = PERIODIC_FIBER | {"suspension": {"beta": 0.2, "sigma_b": 0.5, "zeta": 0.5}}
SPHERE_FULL_MODEL = {"suspension": {"sigma_b": 0.5, "zeta": 0.5}}


@pytest.mark.parametrize("name, sections", [("quickstart", {}), ("quickstart", {"time": {"fiber_scheme": "implicit"}}),
                                            ("periodic-suspension", {}), ("periodic-suspension", PERIODIC_FIBER),
                                            ("periodic-suspension", FULL_MODEL), ("quickstart", SPHERE_FULL_MODEL)])
def test_resume_equals_an_uninterrupted_run(tmp_path, name, sections):
    def scene(path, steps):
        s = tiny(name, tmp_path, steps=steps, **sections)
        d = s.to_dict()
        d["output"].update(path=str(path), checkpoint_every=4, fields="midplane")
        return Scene.from_dict(d)

    full = Simulation(scene(tmp_path / "full.h5", 8), cache_dir=tmp_path / "cache").run()
    # the same scene stopped after 4 steps (its checkpoint), then resumed to 8
    half = tmp_path / "half.h5"
    Simulation(scene(half, 8), cache_dir=tmp_path / "cache").run(until=5)
    with open_run(half) as b:
        assert b.frames == 3  # steps 0, 2, 4; step 5 is past the checkpoint at 4
    Simulation(scene(half, 8), resume=True, cache_dir=tmp_path / "cache").run()
    with open_run(full) as a, open_run(half) as b:
        np.testing.assert_array_equal(a.steps, b.steps)
        if a.fiber is not None:
            np.testing.assert_array_equal(a.fiber[-1], b.fiber[-1])
        qa, qb = a.field("Q_mid")[-1], b.field("Q_mid")[-1]
        assert np.abs(qa - qa.mean(axis=(1, 2), keepdims=True)).max() > 1e-4  # Q is not uniform
        np.testing.assert_array_equal(qa, qb)


def test_a_checkpoint_of_the_flat_carried_layout_resumes_bitwise(tmp_path):
    # files written before the carried pieces were named hold them one after the other in one
    # flat dataset; a resume cuts it by the scene's own sizes
    def scene(path):
        s = tiny("periodic-suspension", tmp_path, steps=8, time={"adaptive": True, "adaptive_levels": 2})
        d = s.to_dict()
        d["output"].update(path=str(path), checkpoint_every=4, fields="midplane")
        return Scene.from_dict(d)

    full = Simulation(scene(tmp_path / "full.h5")).run()
    half = tmp_path / "half.h5"
    Simulation(scene(half)).run(until=5)
    with h5py.File(half, "r+") as f:
        for slot in ("slot0", "slot1"):
            g = f[f"checkpoint/{slot}"]
            pieces = {name: g["carried"][name][...] for name in g["carried"]}
            assert pieces["active_force_spectra"].size and pieces["adaptive_step"].size == 2
            del g["carried"]
            g.create_dataset("carried", data=carried_flat(pieces), maxshape=(None,), chunks=True)
    Simulation(scene(half), resume=True).run()
    with open_run(full) as a, open_run(half) as b:
        np.testing.assert_array_equal(a.steps, b.steps)
        np.testing.assert_array_equal(a.field("Q_mid")[-1], b.field("Q_mid")[-1])
    with h5py.File(half, "r") as f:  # the resumed run keeps writing the file's own layout
        assert isinstance(f["checkpoint/slot0/carried"], h5py.Dataset)


def wait_for_frames(path, count, timeout=120.0):
    """Poll a run file being written by another process until it holds ``count`` frames."""
    deadline = time.time() + timeout
    frames = 0
    while time.time() < deadline and frames < count:
        time.sleep(0.1)
        if path.exists():
            try:
                with open_run(path) as run:
                    frames = run.frames
            except OSError:
                pass
    return frames


def start_long_run(tmp_path, name, every, checkpoint_every, stderr):
    """Start `activefiber run` on a long tiny periodic scene in a subprocess."""
    s = tiny("periodic-suspension", tmp_path, steps=100000, output={"every": every, "checkpoint_every": checkpoint_every})
    toml = tmp_path / "s.toml"
    toml.write_text(s.to_toml())
    out = tmp_path / name
    proc = subprocess.Popen([sys.executable, "-m", "activefiber", "run", str(toml), "-o", str(out), "-q"],
                            stderr=stderr, text=True)
    return toml, out, proc


def test_killed_run_is_readable_and_resumable(tmp_path):
    toml, out, proc = start_long_run(tmp_path, "killed.h5", every=1, checkpoint_every=3, stderr=subprocess.DEVNULL)
    frames = wait_for_frames(out, 8)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    with open_run(out) as run:
        kept = run.frames
        assert kept >= 8 and np.all(run.steps == np.arange(kept))
    sim = Simulation(Scene.from_toml(toml), output=out, resume=True, cache_dir=False)
    sim.run(until=kept + 5)
    with open_run(out) as run:
        assert run.steps[-1] == kept + 5 and np.all(run.steps == np.arange(run.frames))


@pytest.mark.parametrize("threads", ["20000", "-3"])
def test_thread_count_out_of_range_is_a_usage_error_without_traceback(tmp_path, threads):
    rc = subprocess.run([sys.executable, "-m", "activefiber", "run", "periodic-suspension", "-o", str(tmp_path / "x.h5"),
                         "--threads", threads], capture_output=True, text=True)
    assert rc.returncode == 2 and f"--threads {threads}: expected an integer in [1," in rc.stderr
    assert "Traceback" not in rc.stderr and not (tmp_path / "x.h5").exists()


def test_existing_output_is_refused_without_overwrite(tmp_path):
    out = tmp_path / "x.h5"
    out.write_bytes(b"keep me")
    toml = tmp_path / "s.toml"
    toml.write_text(tiny("periodic-suspension", tmp_path).to_toml())
    rc = subprocess.run([sys.executable, "-m", "activefiber", "run", str(toml), "-o", str(out)],
                        capture_output=True, text=True)
    assert rc.returncode == 2 and "--overwrite" in rc.stderr and str(out) in rc.stderr
    assert out.read_bytes() == b"keep me"
    # the same scene with --overwrite runs and replaces the file
    rc = subprocess.run([sys.executable, "-m", "activefiber", "run", str(toml), "-o", str(out), "--overwrite", "-q"],
                        capture_output=True, text=True)
    assert rc.returncode == 0, rc.stderr
    with open_run(out) as run:
        assert run.frames >= 2


def test_blow_up_stops_with_step_and_field_and_keeps_frames(tmp_path):
    # far beyond the fiber's explicit stability limit: the fiber explodes
    # (without the stretch guard, which would stop it first, after a frame)
    scene = tiny("passive-relaxation", tmp_path, steps=400, fiber={"max_stretch": 0.0},
                 time={"dt": 50.0, "allow_unstable_dt": True}, output={"every": 1})
    sim = Simulation(scene, cache_dir=tmp_path / "cache")
    with pytest.raises(NumericalError, match="step .*fiber|fiber.*step") as err:
        sim.run()
    # the engine's location reaches Python as attributes, not only in the message
    e = err.value
    assert e.field == "fiber" and isinstance(e.step, int) and e.step >= 1
    assert e.time == pytest.approx(e.step * 50.0)
    with open_run(sim.path) as run:
        assert run.frames >= 1 and np.all(np.isfinite(run.fiber))
        assert run.steps[-1] < e.step


def test_version_and_scene_are_stored(tmp_path):
    scene = tiny("periodic-suspension", tmp_path)
    path = Simulation(scene, cache_dir=False).run()
    with open_run(path) as run:
        assert run.code_version == activefiber.__version__
        assert run.scene == scene
        assert run.format_version == 2
    assert os.path.getsize(path) > 0


def test_engine_step_matches_the_numpy_reference_step():
    from activefiber.closure.table import Table
    from activefiber.grid import PeriodicGrid
    from reference_step import numpy_step

    from activefiber import _engine
    from activefiber.closure import engine_closure
    from activefiber.simulation import isotropic_q

    grid = PeriodicGrid(16, 2 * np.pi)
    q = isotropic_q(16, 0.08, 3, grid)
    scene = engine_scene(16, 2 * np.pi, 0.05, suspension=dict(sigma_a=-1.0, D_T=1e-2, D_R=1e-3, beta=0.0))
    st = _engine.Stepper(scene, q, None, None, engine_closure())
    table = Table.load()
    ref = q
    for _ in range(3):
        ref = numpy_step(ref, grid.h, 0.05, -1.0, 1e-2, 1e-3, table, grid)
    st.run(3)
    assert np.abs(ref - q).max() > 1e-4  # the state really changed
    assert np.abs(st.q() - ref).max() < 1e-13


def test_ctrl_c_writes_a_checkpoint_and_the_run_resumes(tmp_path):
    toml, out, proc = start_long_run(tmp_path, "int.h5", every=5, checkpoint_every=100000, stderr=subprocess.PIPE)
    wait_for_frames(out, 3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err
    import h5py

    with open_run(out) as run:
        last_frame_step = int(run.steps[-1])
    with h5py.File(out, "r") as f:
        meta = f["checkpoint/meta"][...]
    newest = meta[np.argmax(meta[:, 1])]
    assert newest[0] == 1 and newest[1] >= last_frame_step > 0  # checkpoint at the interruption
    resumed_from = int(newest[1])
    Simulation(Scene.from_toml(toml), output=out, resume=True, cache_dir=False).run(until=resumed_from + 10)
    with open_run(out) as run:
        assert run.steps[-1] == (resumed_from + 10) // 5 * 5
        assert np.all(np.diff(run.steps) > 0)


def test_infeasible_q_is_projected_in_the_state_and_the_trace_stays_one():
    from activefiber import _engine
    from activefiber.closure import engine_closure
    from activefiber.grid import PeriodicGrid
    from activefiber.simulation import isotropic_q

    n = 16
    grid = PeriodicGrid(n, 2 * np.pi)
    q = isotropic_q(n, 0.05, 4, grid)
    # a block with eigenvalues (0.6, 0.45, -0.05): outside the feasible set
    q[:, 4:8, 4:8, 4:8] = np.array([0.6, 0.0, 0.0, 0.45, 0.0, -0.05])[:, None, None, None]
    scene = engine_scene(n, 2 * np.pi, 0.05, suspension=dict(sigma_a=-1.0, D_T=1e-3, D_R=1e-3, beta=0.0))
    st = _engine.Stepper(scene, np.ascontiguousarray(q), None, None, engine_closure())
    st.run(10)
    assert st.diagnostics()["closure_projections"] >= 64
    q1 = st.q()
    assert np.abs(q1[0] + q1[3] + q1[5] - 1).max() < 1e-13


EXAMPLES = sorted((__import__("pathlib").Path(__file__).resolve().parents[1] / "scenes").glob("*.toml"))


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_scenes_validate_and_run_shrunk(path, tmp_path):
    data = Scene.from_toml(path).to_dict()
    if data["domain"]["kind"] == "sphere":
        data["domain"].update(SPHERE_TINY)
    else:
        data["domain"]["n"] = 16
    data["time"].update(steps=4, t_end=0.0)
    data["fiber"]["relax_steps"] = min(data["fiber"]["relax_steps"], 30)
    data["output"].update(path=str(tmp_path / f"{path.stem}.h5"), every=2)
    run_path = Simulation(Scene.from_dict(data), cache_dir=tmp_path / "cache").run()
    with open_run(run_path) as run:
        assert run.frames == 3 and np.all(np.isfinite(run.fiber))
        assert np.all(np.isfinite(run.diagnostic("order_mean")))


def final_states_on_one_and_two_threads(data, tmp_path, cache_dir=False):
    """Run the scene ``data`` (a dict) on one thread, then on two: the final fiber and Q of each,
    and how far the fiber moved."""
    before = activefiber.get_num_threads()
    states = []
    try:
        for threads in (1, 2):
            activefiber.set_num_threads(threads)
            data["output"].update(path=str(tmp_path / f"t{threads}.h5"), every=6, fields="full")
            path = Simulation(Scene.from_dict(data), cache_dir=cache_dir).run()
            with open_run(path) as run:
                moved = np.abs(run.fiber[-1] - run.fiber[0]).max()
                states.append((run.fiber[-1], run.field("Q")[-1], moved))
    finally:
        activefiber.set_num_threads(before)
    return states


@pytest.mark.parametrize("scheme", ["explicit", "implicit", "sbdf2"])
def test_coupled_periodic_step_is_identical_on_one_and_two_threads(tmp_path, scheme):
    # the example periodic fiber scene: active force from the Q spectra plus the spread fiber
    # force (StokesSolver::solve_adding), closure, spreading and the fiber, all in parallel
    data = Scene.from_toml(EXAMPLES[[p.stem for p in EXAMPLES].index("periodic-fiber")]).to_dict()
    data["domain"]["n"] = 16
    data["time"]["fiber_scheme"] = scheme
    data["time"].update(steps=6, t_end=0.0)
    data["fiber"]["relax_steps"] = 30
    (x1, q1, moved), (x2, q2, _) = final_states_on_one_and_two_threads(data, tmp_path)
    assert moved > 1e-6 and np.abs(q1 - q1.mean(axis=(1, 2, 3), keepdims=True)).max() > 1e-4
    assert np.array_equal(x1, x2) and np.array_equal(q1, q2)


def test_sphere_full_model_step_is_identical_on_one_and_two_threads(tmp_path):
    # the quickstart scene (fiber, β = 0.2) with σ_b = 1, ζ = 0.5: the constraint stress's fixed
    # point around the no-slip solve; its norms are reductions whose order depends on the thread
    # count, but they only decide when to stop
    data = tiny("quickstart", tmp_path, suspension={"sigma_b": 1.0, "zeta": 0.5}, fiber={"relax_steps": 30}).to_dict()
    (x1, q1, moved), (x2, q2, _) = final_states_on_one_and_two_threads(data, tmp_path, tmp_path / "cache")
    assert moved > 1e-6
    assert np.array_equal(x1, x2) and np.array_equal(q1, q2)


def test_translational_diffusion_decays_a_mode_by_the_implicit_multiplier(tmp_path):
    """Passive suspension (σ_a = 0, D_R = 0): Q' = ε cos(x) in Q_xy decays by exactly
    1 / (1 + Δt D_T k_h²) per step, k_h² = 4 sin²(h/2)/h² the 7-point Laplacian's symbol."""
    n, D_T, dt, steps = 16, 0.05, 0.1, 20
    scene = Scene.from_dict({
        "domain": {"kind": "periodic", "n": n, "length": 2 * np.pi},
        "suspension": {"sigma_a": 0.0, "D_R": 0.0, "D_T": D_T, "perturbation": 0.0},
        "fiber": {"enabled": False},
        "time": {"dt": dt, "steps": steps},
        "output": {"path": str(tmp_path / "diffusion.h5"), "every": steps, "fields": "none"},
    })
    sim = Simulation(scene, cache_dir=False).build()
    h = scene.domain.h
    x = (np.arange(n) + 0.5) * h - np.pi
    q = sim.stepper.q()
    q[1] += 1e-3 * np.cos(x)[:, None, None]
    sim.stepper.set_state(0, 0.0, np.ascontiguousarray(q))
    sim.stepper.run(steps)
    ratio = np.sum(sim.stepper.q()[1] * np.cos(x)[:, None, None]) / np.sum(q[1] * np.cos(x)[:, None, None])
    sim.close()
    k2 = 4 * np.sin(h / 2) ** 2 / h**2
    assert ratio == pytest.approx((1 + dt * D_T * k2) ** -steps, rel=1e-12)


class _Terminal(io.StringIO):
    def isatty(self):
        return True


@pytest.mark.parametrize("stream_type", [io.StringIO, _Terminal])
def test_progress_shows_steps_time_and_stretch_as_a_bar_on_a_terminal_and_lines_elsewhere(tmp_path, stream_type):
    from activefiber.simulation import Progress

    scene = tiny("quickstart", tmp_path, steps=6)
    sim = Simulation(scene, cache_dir=tmp_path / "cache", progress=True)
    stream = stream_type()
    for h in sim.handlers:
        if isinstance(h, Progress):
            h.stream = stream
    sim.run()
    text = stream.getvalue()
    assert "max stretch" in text and "6/6" in text
    if stream_type is _Terminal:
        assert "\r" in text and "step/s" in text  # tqdm redraws one line
    else:
        lines = text.strip().splitlines()
        assert [line.split()[1] for line in lines] == ["2/6", "4/6", "6/6"]  # one line per frame


def test_cli_reports_expected_failures_in_one_line_and_exit_code_2(tmp_path):
    def run(*args):
        return subprocess.run([sys.executable, "-m", "activefiber", "run", "periodic-suspension", *args],
                              capture_output=True, text=True, cwd=tmp_path, timeout=120)

    (tmp_path / "junk.h5").write_text("not a run")
    (tmp_path / "folder.h5").mkdir()
    for args, words in ((["-o", "junk.h5", "--resume"], "not an activefiber run file"),
                        (["-o", "folder.h5", "--overwrite"], "Is a directory")):
        out = run(*args)
        assert out.returncode == 2 and words in out.stderr and "Traceback" not in out.stderr, out.stderr
    assert "Traceback" in run("-o", "junk.h5", "--resume", "--debug").stderr


def test_the_default_scene_is_valid():
    assert Scene().validate().time.dt <= Scene().fiber_dt_limit()


def test_resume_of_a_run_killed_before_its_first_checkpoint_starts_over(tmp_path):
    import h5py

    scene = tiny("periodic-suspension", tmp_path, steps=6)
    path = Simulation(scene, cache_dir=False).run()
    with h5py.File(path, "r+") as f:  # as if killed before the first checkpoint was written
        f["checkpoint/meta"][...] = 0
    (tmp_path / (path.name + ".creating")).write_text("left by a kill during creation")
    with pytest.warns(UserWarning, match="starts from the beginning"):
        Simulation(scene, resume=True, cache_dir=False).run()
    with open_run(path) as run:
        np.testing.assert_array_equal(run.steps, [0, 2, 4, 6])
    assert not (tmp_path / (path.name + ".creating")).exists()


def test_a_run_whose_cache_folder_cannot_be_written_warns_and_runs(tmp_path):
    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder")
    with pytest.warns(UserWarning, match="factor: not cached"):
        path = Simulation(tiny("quickstart", tmp_path, steps=2), cache_dir=blocked).run()
    with open_run(path) as run:
        assert run.frames == 2


def test_a_fiber_stretched_beyond_max_stretch_stops_the_run_which_resumes_with_a_looser_limit(tmp_path):
    def scene(path, limit):
        # an unrelaxed walk: every segment at rest length, stretched by the flow from there
        s = tiny("quickstart", tmp_path, steps=12, fiber={"relax_steps": 0}).to_dict()
        s["fiber"]["max_stretch"] = limit
        s["output"].update(path=str(path), every=2, checkpoint_every=4)
        return Scene.from_dict(s)

    full = Simulation(scene(tmp_path / "full.h5", 0.0), cache_dir=tmp_path / "cache").run()
    with open_run(full) as run:
        worst = np.maximum(run.diagnostic("stretch_max"), -run.diagnostic("stretch_min"))
    # a limit between the initial stretch and the largest one of the run: the first frame past it
    limit = 0.5 * (worst[0] + worst.max())
    first = int(np.argmax(worst > limit))
    assert first > 0
    cut = tmp_path / "cut.h5"
    with pytest.raises(NumericalError, match="fiber.max_stretch") as e:
        Simulation(scene(cut, limit), cache_dir=tmp_path / "cache").run()
    assert e.value.step == 2 * first and e.value.field == "fiber stretch"
    with open_run(cut) as run:
        assert run.frames == first + 1  # the offending frame is kept
    # the guard is not part of the scene's identity: the run resumes with it lifted
    Simulation(scene(cut, 0.0), resume=True, cache_dir=tmp_path / "cache").run()
    with open_run(full) as a, open_run(cut) as b:
        np.testing.assert_array_equal(a.steps, b.steps)
        np.testing.assert_array_equal(a.fiber[-1], b.fiber[-1])


CACHE_FULL = r'''
import os, resource, signal, sys, warnings
from activefiber import Scene, Simulation
from activefiber.output import RunWriter
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG), as on a full disk
created = RunWriter.__init__

def then_limited(self, *args, **kwargs):  # once the run file exists: 300 kB more, less than a factor file
    created(self, *args, **kwargs)
    resource.setrlimit(resource.RLIMIT_FSIZE, (os.path.getsize(self.path) + 300_000, resource.RLIM_INFINITY))

RunWriter.__init__ = then_limited
scene = Scene.from_toml(open(sys.argv[1]).read())
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    sim = Simulation(scene, output=sys.argv[2], cache_dir=sys.argv[3]).build()
    print("\n".join(str(w.message) for w in caught))
    print("dim", sim.stepper.info["stokes"]["dim"])
'''


def test_a_cache_folder_that_cannot_take_the_factors_leaves_them_in_memory_and_says_so(tmp_path):
    # a sphere scene that forms both factors, in seconds; reference: the same run with no cache
    scene = tiny("quickstart", tmp_path, steps=4)
    d = scene.to_dict()
    d["output"].update(every=2, checkpoint_every=2)
    d["domain"]["marker_spacing"] = 1.25  # about 130 markers: a Stokes factor file of some 600 kB
    scene = Scene.from_dict(d)
    reference = Simulation(scene, output=tmp_path / "ref.h5", cache_dir=False).run()
    # read-only in effect (even for root): the cache folder's parent is a regular file
    (tmp_path / "a-file").write_text("")
    with pytest.warns(UserWarning, match=r"sphere stokes factor: not cached: .*cannot create the folder.*"
                                         r"this run goes on with the factor in memory"):
        path = Simulation(scene, output=tmp_path / "ro.h5", cache_dir=tmp_path / "a-file" / "cache").run()
    # full: the factor file (4 dim² bytes, more than 300 kB) does not fit in what the disk has left
    (tmp_path / "s.toml").write_text(scene.to_toml())
    p = subprocess.run([sys.executable, "-c", CACHE_FULL, str(tmp_path / "s.toml"), str(tmp_path / "full.h5"),
                        str(tmp_path / "full")], capture_output=True, text=True, timeout=300)
    out = p.stdout
    assert p.returncode == 0 and "stokes factor: not cached" in out and "cannot write" in out and "in memory" in out, \
        out + p.stderr[-2000:]
    assert 4 * int(out.split("dim ")[1]) ** 2 > 300_000  # the factor file would not have fitted
    assert not list((tmp_path / "full").glob("*.tmp-*"))  # the partial cache file is removed
    with open_run(path) as a, open_run(reference) as b:
        assert a.frames == b.frames == 3
        assert a.field("Q_mid").tobytes() == b.field("Q_mid").tobytes() and a.fiber.tobytes() == b.fiber.tobytes()
