"""Parameter sweeps on dask.distributed: validation, a 2 x 2 sweep, skip, resume after a kill."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("distributed")  # in the test extra: never skipped under the README command

from activefiber import SceneError, open_run
from activefiber.sweep import Sweep, _run_point, run

SWEEP = """
base = "periodic-suspension"
mode = "product"
[parameters]
"suspension.D_R" = [0.001, 0.002]
"suspension.seed" = [0, 1]
[set]
"domain.n" = 16
"time.t_end" = 0.0
"time.steps" = {steps}
"output.every" = 5
"output.checkpoint_every" = 10
"output.fields" = "none"
"""


def test_every_problem_of_every_point_is_reported_before_anything_runs():
    with pytest.raises(SceneError) as err:
        Sweep.from_dict({"base": "periodic-suspension", "mode": "zip",
                         "parameters": {"suspension.D_R": [0.001, -1.0], "domain.nope": [1, 2], "time.dt": [0.1]}})
    text = str(err.value)
    assert "zip" in text  # lists of different lengths
    with pytest.raises(SceneError) as err:
        Sweep.from_dict({"base": "periodic-suspension", "parameters": {"suspension.D_R": [0.001, -1.0, -2.0]}})
    fields = [p[0] for p in err.value.problems]
    assert len(fields) == 2 and all("suspension.D_R" in f for f in fields)  # both bad points, named


def test_sweep_runs_names_points_skips_finished_runs_and_writes_its_summary(tmp_path):
    (tmp_path / "s.toml").write_text(SWEEP.format(steps=20))
    sweep = Sweep.load(tmp_path / "s.toml")
    assert [p.name for p in sweep.points] == ["D_R0.001_seed0", "D_R0.001_seed1", "D_R0.002_seed0", "D_R0.002_seed1"]
    states = run(sweep, tmp_path / "out", workers=2)
    assert set(states.values()) == {"finished"}
    with open_run(tmp_path / "out" / "D_R0.002_seed1.h5") as r:
        assert r.steps[-1] == 20 and r.scene.suspension.D_R == 0.002 and r.scene.suspension.seed == 1
    rows = (tmp_path / "out" / "summary.csv").read_text().splitlines()
    assert len(rows) == 5 and rows[0].startswith("name,suspension.D_R,suspension.seed,state")
    before = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "out").glob("*.h5")}
    log = __import__("io").StringIO()
    run(sweep, tmp_path / "out", workers=2, stream=log)
    assert log.getvalue().count("finished, skipped") == 4
    assert before == {p.name: p.stat().st_mtime_ns for p in (tmp_path / "out").glob("*.h5")}


def test_a_killed_sweep_resumes_its_interrupted_runs(tmp_path):
    (tmp_path / "s.toml").write_text(SWEEP.format(steps=1000))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "activefiber", "sweep", str(tmp_path / "s.toml"), "-o", str(out), "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 120
    try:
        while time.time() < deadline:  # wait for a checkpointed, unfinished run
            time.sleep(0.5)
            files = list(out.glob("*.h5"))
            if files:
                try:
                    with open_run(files[0]) as r:
                        if 30 < r.steps[-1] < 1000:
                            break
                except (OSError, ValueError, IndexError):
                    pass
        else:
            pytest.fail("no run got going within two minutes")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    record = json.loads((out / "sweep.json").read_text())["points"]
    assert any(e["state"] != "finished" for e in record.values())
    states = run(Sweep.load(tmp_path / "s.toml"), out, workers=2)
    assert set(states.values()) == {"finished"}
    for p in out.glob("*.h5"):
        with open_run(p) as r:
            assert list(r.steps[-2:]) == [995, 1000]
    assert len((out / "summary.csv").read_text().splitlines()) == 5


def test_a_failing_point_is_reported_with_its_error_not_raised(tmp_path):
    result = _run_point("this is = not [ a scene", str(tmp_path / "x.h5"), 1)
    assert result["state"] == "failed" and "SceneError" in result["error"]


def test_a_worker_lost_mid_point_is_retried_and_the_summary_is_complete(tmp_path):
    import threading

    from distributed import Client, LocalCluster

    from activefiber import Scene, Simulation

    (tmp_path / "s.toml").write_text(SWEEP.format(steps=600))
    sweep = Sweep.load(tmp_path / "s.toml")
    out = tmp_path / "out"
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    result = {}
    try:
        thread = threading.Thread(target=lambda: result.update(states=run(sweep, out, scheduler=cluster.scheduler_address)))
        thread.start()
        victim, deadline = None, time.time() + 180
        while victim is None and time.time() < deadline:  # a run past its first checkpoint, unfinished
            time.sleep(0.3)
            for worker, keys in client.processing().items():
                for key in keys:
                    name = key.split("-", 1)[1].rsplit("-", 1)[0]
                    try:
                        with open_run(out / f"{name}.h5") as r:
                            if 100 < r.steps[-1] < 500:
                                victim = (worker, name)
                    except (OSError, ValueError, IndexError):
                        pass
        assert victim is not None, "no point got going within three minutes"
        pid = client.run(os.getpid, workers=[victim[0]])[victim[0]]
        os.kill(pid, signal.SIGKILL)  # the worker dies mid-point; its nanny starts a new one
        thread.join(timeout=600)
        assert not thread.is_alive()
    finally:
        client.close()
        cluster.close()
    assert set(result["states"].values()) == {"finished"}
    rows = (out / "summary.csv").read_text().splitlines()
    assert len(rows) == 5 and all(",finished," in row for row in rows[1:])
    # the retried point resumed from its checkpoint: equal to an uninterrupted run bit for bit
    point = next(p for p in sweep.points if p.name == victim[1])
    reference = Simulation(Scene.from_toml(sweep.scene(point, out).to_toml()), output=tmp_path / "ref.h5",
                           cache_dir=False).run()
    with open_run(out / f"{victim[1]}.h5") as a, open_run(reference) as b:
        assert a.frames == b.frames == 121
        for name in ("diagnostics/order_mean", "diagnostics/max_u", "time", "frames/step"):
            assert a.f[name][...].tobytes() == b.f[name][...].tobytes(), name
