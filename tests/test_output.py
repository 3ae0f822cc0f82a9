"""The run file: frames, checkpoints, refusal to clobber, and reading after a crash."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from activefiber.output import OutputExistsError, RunWriter, open_run, prepare_path

LAYOUT = {"fiber": 5, "tracers": 0, "fields": {"Q_mid": (6, 4, 4)}, "diagnostics": ["energy"],
          "timings": ["fiber"], "state": {"X": ((5, 3), "f8"), "Q": ((6, 4, 4, 4), "f8")}}


def frame(i):
    return {"fiber/X": np.full((5, 3), float(i)), "fields/Q_mid": np.full((6, 4, 4), i / 10),
            "diagnostics/energy": 1.0 / (i + 1), "timings/fiber": 0.01}


def test_frames_and_checkpoints_round_trip(tmp_path):
    path = tmp_path / "run.h5"
    w = RunWriter(path, LAYOUT, "name = 'x'\n", "0.1.0")
    for i in range(3):
        w.write_frame(10 * i, 0.5 * i, frame(i))
    w.write_checkpoint(20, 1.0, {"X": np.ones((5, 3)), "Q": np.zeros((6, 4, 4, 4))})
    w.write_frame(30, 1.5, frame(3))
    w.close()
    with open_run(path) as run:
        assert run.frames == 4
        np.testing.assert_array_equal(run.steps, [0, 10, 20, 30])
        np.testing.assert_allclose(run.fiber[:, 0, 0], [0, 1, 2, 3])
        np.testing.assert_allclose(run.diagnostic("energy"), [1, 1 / 2, 1 / 3, 1 / 4])
    # resume: frames after the checkpoint are dropped, the state is exact
    w = RunWriter(path, LAYOUT, "name = 'x'\n", "0.1.0", resume=True)
    assert w.checkpoint["step"] == 20 and w.checkpoint["frames"] == 3
    np.testing.assert_array_equal(w.checkpoint["state"]["X"], np.ones((5, 3)))
    assert w.frames == 3
    w.close()


def test_newest_valid_checkpoint_wins_and_slots_alternate(tmp_path):
    w = RunWriter(tmp_path / "r.h5", LAYOUT, "s", "v")
    for step in (1, 2, 3):
        w.write_checkpoint(step, float(step), {"X": np.full((5, 3), step), "Q": np.zeros((6, 4, 4, 4))})
    meta = w.f["checkpoint/meta"][...]
    assert sorted(meta[:, 1]) == [2, 3]
    ck = w._latest_checkpoint()
    assert ck["step"] == 3 and ck["state"]["X"][0, 0] == 3
    w.close()


def test_resume_of_a_different_scene_is_refused(tmp_path):
    w = RunWriter(tmp_path / "r.h5", LAYOUT, "scene A", "v")
    w.write_checkpoint(1, 0.1, {"X": np.zeros((5, 3)), "Q": np.zeros((6, 4, 4, 4))})
    w.close()
    with pytest.raises(ValueError, match="different scene"):
        RunWriter(tmp_path / "r.h5", LAYOUT, "scene B", "v", resume=True)


def test_existing_output_is_never_overwritten_without_permission(tmp_path):
    path = tmp_path / "r.h5"
    path.write_bytes(b"precious")
    with pytest.raises(OutputExistsError, match="--overwrite"):
        prepare_path(path, resume=False, overwrite=False)
    assert path.read_bytes() == b"precious"
    prepare_path(path, resume=False, overwrite=True)
    assert not path.exists()


def test_killed_writer_leaves_a_readable_file_and_a_resumable_checkpoint(tmp_path):
    path = tmp_path / "killed.h5"
    script = textwrap.dedent(f"""
        import os, signal, numpy as np
        from activefiber.output import RunWriter
        layout = {LAYOUT!r}
        w = RunWriter({str(path)!r}, layout, "s", "v")
        for i in range(7):
            w.write_frame(i, 0.1 * i, {{"fiber/X": np.full((5, 3), float(i)), "fields/Q_mid": np.zeros((6, 4, 4)),
                                       "diagnostics/energy": 1.0, "timings/fiber": 0.0}})
            if i == 4:
                w.write_checkpoint(i, 0.4, {{"X": np.full((5, 3), 4.0), "Q": np.zeros((6, 4, 4, 4))}})
        # a frame half written: only the fiber row, then the process dies
        ds = w.f["fiber/X"]; ds.resize(8, axis=0); ds[7] = 99.0
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", script], env=os.environ.copy())
    assert proc.returncode == -9
    with open_run(path) as run:
        assert run.frames == 7
        np.testing.assert_allclose(run.fiber[:, 0, 0], np.arange(7.0))
    w = RunWriter(path, LAYOUT, "s", "v", resume=True)
    assert w.checkpoint["step"] == 4 and w.frames == 5
    w.write_frame(5, 0.5, frame(5))
    w.close()
    with open_run(path) as run:
        assert run.frames == 6


def test_a_reader_polling_a_file_being_written_never_fails(tmp_path):
    # regression: a checkpoint's storage allocated after SWMR mode began lay past the end of file
    # a concurrent reader had cached ("invalid dataset size"), and a reader arriving before SWMR
    # mode found the file locked; CI hit the first through `open_run` polling a live run
    import time

    errors, reads = [], 0
    for trial in range(3):
        path = tmp_path / f"live{trial}.h5"
        script = textwrap.dedent(f"""
            import numpy as np
            from activefiber.output import RunWriter
            w = RunWriter({str(path)!r}, {LAYOUT!r}, "s", "v")
            for i in range(100000):
                w.write_frame(i, 0.1 * i, {{"fiber/X": np.zeros((5, 3)), "fields/Q_mid": np.zeros((6, 4, 4)),
                                            "diagnostics/energy": 1.0, "timings/fiber": 0.0}})
                if i % 3 == 0:
                    w.write_checkpoint(i, 0.1 * i, {{"X": np.zeros((5, 3)), "Q": np.full((6, 4, 4, 4), i)}})
            """)
        proc = subprocess.Popen([sys.executable, "-c", script])
        try:
            deadline = time.time() + 30
            while time.time() < deadline and not path.exists():
                time.sleep(0.001)
            stop = time.time() + 1.5
            while time.time() < stop:
                try:
                    with open_run(path) as run:
                        assert np.all(run.steps == np.arange(run.frames))
                    reads += 1
                except (OSError, KeyError) as e:
                    errors.append(repr(e))
        finally:
            proc.kill()
            proc.wait()
    assert reads > 50 and not errors, (reads, errors[:3])
