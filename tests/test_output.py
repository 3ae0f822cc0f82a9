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


def test_run_file_has_named_dimensions_for_netcdf_tools_and_converts_to_xarray(tmp_path):
    xr = pytest.importorskip("xarray")  # in the test extra: never skipped under the README command
    pytest.importorskip("h5netcdf")
    from activefiber import Scene, Simulation, open_run

    d = Scene.builtin("periodic-suspension").to_dict()
    d["domain"]["n"] = 16
    d["time"].update(steps=4, t_end=0.0)
    d["output"].update(path=str(tmp_path / "run.h5"), every=2, checkpoint_every=4, fields="full")
    path = Simulation(Scene.from_dict(d), cache_dir=False).run()
    with xr.open_dataset(path, engine="h5netcdf", group="fields", cache=False) as fields:
        assert fields["Q"].dims == ("time", "sym", "x", "y", "z") and fields["u"].dims[:2] == ("time", "component")
    h = 2 * np.pi / 16
    with xr.open_dataset(path, engine="h5netcdf", cache=False) as root:
        np.testing.assert_allclose(root["x"], -np.pi + (np.arange(16) + 0.5) * h)
        assert list(root["sym"].values) == ["xx", "xy", "xz", "yy", "yz", "zz"]
    with open_run(path) as run:
        ds = run.to_xarray()
        np.testing.assert_array_equal(ds["time"], run.times)
        np.testing.assert_array_equal(ds["Q"].sel(sym="xy").isel(time=-1), run.field("Q")[-1, 1])
        np.testing.assert_array_equal(ds["order_mean"], run.diagnostic("order_mean"))
        assert float(ds["x"][3]) == pytest.approx(-np.pi + 3.5 * h)
        assert "fiber" not in ds and ds.attrs["format_version"] == 2


def _as_format_1(path):
    """Rewrite a run file in the layout of format 1: frame times in /frames/time, no coordinates."""
    import h5py

    with h5py.File(path, "r+", libver="latest") as f:
        times = f["time"][...]
        for name in ("time", "x", "y", "z", "component", "sym", "point", "tracer"):
            if name in f:
                del f[name]
        f.create_dataset("frames/time", data=times, maxshape=(None,), chunks=(256,))
        f.attrs["format_version"] = 1


def test_format_1_run_files_are_read_and_resumed_in_their_layout(tmp_path):
    from activefiber import Scene, Simulation

    d = Scene.builtin("periodic-suspension").to_dict()
    d["domain"]["n"] = 16
    d["time"].update(steps=8, t_end=0.0)
    d["output"].update(path=str(tmp_path / "old.h5"), every=2, checkpoint_every=4, fields="none")
    scene = Scene.from_dict(d)
    Simulation(scene, cache_dir=False).run(until=5)  # stops as an interrupted run would
    _as_format_1(tmp_path / "old.h5")
    with open_run(tmp_path / "old.h5") as run:
        assert run.format_version == 1
        np.testing.assert_allclose(run.times, scene.time.dt * np.array([0, 2, 4]))
    Simulation(scene, resume=True, cache_dir=False).run()
    with open_run(tmp_path / "old.h5") as run:
        assert run.format_version == 1
        np.testing.assert_array_equal(run.steps, [0, 2, 4, 6, 8])
        np.testing.assert_allclose(run.times, scene.time.dt * run.steps)


def test_a_file_of_a_newer_format_is_refused_with_a_message(tmp_path):
    import h5py

    w = RunWriter(tmp_path / "new.h5", {"state": {}}, "x = 1", "0.0")
    w.close()
    with h5py.File(tmp_path / "new.h5", "r+") as f:
        f.attrs["format_version"] = 99
    with pytest.raises(ValueError, match="newer activefiber"):
        open_run(tmp_path / "new.h5")


def test_resume_follows_the_scene_content_not_its_name_and_names_the_fields_that_differ(tmp_path):
    from activefiber import Scene, Simulation

    d = Scene.builtin("periodic-suspension").to_dict()
    d["domain"]["n"] = 16
    d["time"].update(steps=8, t_end=0.0)
    d["output"].update(path=str(tmp_path / "run.h5"), every=2, checkpoint_every=4, fields="none")
    Simulation(Scene.from_dict(d, name="original"), cache_dir=False).run(until=5)
    renamed = dict(d, output=dict(d["output"], path="elsewhere.h5"))
    Simulation(Scene.from_dict(renamed, name="copy-of-original"), output=tmp_path / "run.h5", resume=True,
               cache_dir=False).run()
    with open_run(tmp_path / "run.h5") as run:
        assert run.steps[-1] == 8
    changed = dict(d, suspension=dict(d["suspension"], D_R=0.002))
    with pytest.raises(ValueError, match=r"suspension\.D_R: stored 0\.001, now 0\.002"):
        Simulation(Scene.from_dict(changed), resume=True, cache_dir=False).build()


@pytest.mark.parametrize("fraction", [0.9999, 0.95, 0.5, 0.005])
def test_a_cut_run_file_is_refused_at_once_by_reader_resume_and_command_line(tmp_path, fraction):
    import time

    from activefiber.output import DamagedRunError

    path = tmp_path / "run.h5"
    w = RunWriter(path, LAYOUT, "name = 'x'\n", "0.1.0")
    for i in range(40):
        w.write_frame(i, 0.1 * i, frame(i))
    w.write_checkpoint(39, 3.9, {"X": np.ones((5, 3)), "Q": np.zeros((6, 4, 4, 4))})
    w.close()
    size = path.stat().st_size
    data = path.read_bytes()
    cut = tmp_path / "cut.h5"
    cut.write_bytes(data[: max(64, int(fraction * size))])  # keeps the superblock
    t0 = time.monotonic()
    with pytest.raises(DamagedRunError, match=rf"damaged: {max(64, int(fraction * size))} bytes on disk of the {size}"):
        open_run(cut)
    with pytest.raises(DamagedRunError):
        RunWriter(cut, LAYOUT, "name = 'x'\n", "0.1.0", resume=True)
    assert time.monotonic() - t0 < 5.0  # no search through the file
    assert cut.stat().st_size == max(64, int(fraction * size))  # left untouched
    with open_run(path) as run:  # the intact original still reads
        assert run.frames == 40


# ---- faults a long run meets ----------------------------------------------------------------
CLOCKS = ("timings/", "diagnostics/seconds_per_step")


def fault_scene(path, steps=24):
    """A periodic suspension with a fiber: 13 frames, checkpoints at steps 0, 8, 16, 24."""
    from activefiber import Scene

    d = Scene.builtin("periodic-suspension").to_dict()
    d["domain"]["n"] = 16
    d["time"].update(steps=steps, t_end=0.0, dt=0.002)
    d["fiber"].update(enabled=True, length=3.0, relax_steps=0)
    d["output"].update(path=str(path), every=2, checkpoint_every=8, fields="full")
    return Scene.from_dict(d)


def assert_same_frames(a_path, b_path):
    with open_run(a_path) as a, open_run(b_path) as b:
        assert a.frames == b.frames
        names = []
        a.f.visititems(lambda n, o: names.append(n) if n.split("/")[0] in
                       ("time", "frames", "fiber", "fields", "diagnostics") and hasattr(o, "shape") else None)
        for name in names:
            if not name.startswith(CLOCKS):
                assert a.f[name][: a.frames].tobytes() == b.f[name][: b.frames].tobytes(), name


FULL_DISK = textwrap.dedent(r'''
    import os, resource, signal, sys
    from activefiber import Scene, Simulation
    from activefiber.output import RunWriteError, RunWriter
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG, as on a full disk
    scene, path, where, at = Scene.from_toml(open(sys.argv[1]).read()), sys.argv[2], sys.argv[3], int(sys.argv[4])
    method = "write_frame" if where == "frame" else "write_checkpoint"
    original, calls = getattr(RunWriter, method), [0]

    def limited(self, *args, **kwargs):
        calls[0] += 1
        if calls[0] == at:  # from this write on the file cannot grow by one byte
            resource.setrlimit(resource.RLIMIT_FSIZE, (os.path.getsize(self.path), resource.RLIM_INFINITY))
        return original(self, *args, **kwargs)

    setattr(RunWriter, method, limited)
    try:
        Simulation(scene, output=path, cache_dir=False).run()
    except RunWriteError as e:
        print(e)
        sys.exit(5)
''')


@pytest.mark.parametrize("where, at", [("frame", 7), ("checkpoint", 2)])
def test_no_space_left_stops_the_run_naming_the_file_keeps_every_frame_and_resumes_bitwise(tmp_path, where, at):
    from activefiber import Simulation

    reference = Simulation(fault_scene(tmp_path / "ref.h5"), cache_dir=False).run()
    path = tmp_path / "full.h5"
    (tmp_path / "s.toml").write_text(fault_scene(path).to_toml())
    p = subprocess.run([sys.executable, "-c", FULL_DISK, str(tmp_path / "s.toml"), str(path), where, str(at)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 5, (p.returncode, p.stderr[-3000:])  # a clean error, not a crash
    message = p.stdout
    assert str(path) in message and "no space to write" in message and "--resume" in message
    assert (f"write frame {at - 1} " in message) if where == "frame" else ("checkpoint at step 8" in message)
    with open_run(path) as run:
        # every frame before the fault: frames 0..at-2 (the at-th frame write failed); the
        # checkpoint fault (the second checkpoint, at step 8, the first to grow its slot) comes
        # after frame 4
        kept = at - 1 if where == "frame" else 5
        assert run.frames == kept, (run.frames, message)
    with open_run(reference) as ref, open_run(path) as run:
        assert run.fiber.tobytes() == ref.fiber[:kept].tobytes()
    Simulation(fault_scene(path), output=path, resume=True, cache_dir=False).run()  # space is back
    assert_same_frames(path, reference)


def test_a_second_writer_is_refused_at_once_and_the_first_run_is_unharmed(tmp_path):
    import time

    from activefiber import Simulation
    from activefiber.output import RunInUseError

    path = tmp_path / "run.h5"
    scene = fault_scene(path, steps=400)
    (tmp_path / "s.toml").write_text(scene.to_toml())
    first = subprocess.Popen([sys.executable, "-m", "activefiber", "run", str(tmp_path / "s.toml"), "-q"],
                             cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (path.exists() and path.with_name("run.h5.lock").exists()):
            assert time.monotonic() < deadline and first.poll() is None, "the first run did not start"
            time.sleep(0.05)
        for mode in ({"resume": True}, {"overwrite": True}):
            t0 = time.monotonic()
            with pytest.raises(RunInUseError, match=rf"{path}: process {first.pid} is writing it"):
                Simulation(scene, **mode, cache_dir=False).run()
            assert time.monotonic() - t0 < 5  # at once, not after building anything
            assert path.exists()
        cli = subprocess.run([sys.executable, "-m", "activefiber", "run", str(tmp_path / "s.toml"), "--resume"],
                             cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert cli.returncode == 2 and "is writing it" in cli.stderr and "Traceback" not in cli.stderr, cli.stderr
    finally:
        _, err = first.communicate(timeout=600)
    assert first.returncode == 0, err
    with open_run(path) as run:
        assert run.frames == 201 and run.steps[-1] == 400
    assert not path.with_name("run.h5.lock").exists()
