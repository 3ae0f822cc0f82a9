"""The XDMF sidecar opened by real ParaView (``pvpython``), with both of its XDMF readers.

Runs where ``pvpython`` is installed (Debian: ``apt-get install python3-paraview``; ``.ci/run``
installs it); skipped elsewhere, but never when the ``CI`` environment variable is set.
"""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from activefiber import Scene, Simulation, open_run
from activefiber.xdmf import path_to_open

PROBE = Path(__file__).with_name("paraview_probe.py")
PVPYTHON = shutil.which("pvpython")
if PVPYTHON is None and not os.environ.get("CI"):
    pytest.skip("ParaView is not installed: apt-get install python3-paraview", allow_module_level=True)

from activefiber.tensors import SYM_NAMES as SYM


def tiny_run(tmp_path, fields):
    d = Scene.builtin("quickstart").to_dict()
    d["domain"].update(n=16, length=4.0)
    d["time"].update(steps=4, t_end=0.0)
    d["fiber"]["relax_steps"] = 10
    d["tracers"]["count"] = 20
    d["output"].update(path=str(tmp_path / f"run_{fields}.h5"), every=2, checkpoint_every=4, fields=fields)
    return Simulation(Scene.from_dict(d, name="quickstart"), cache_dir=tmp_path / "cache").run()


def run_probe(name, reader, cells, cwd=None):
    """Run the probe on the sidecar named ``name`` (as given to ParaView) from folder ``cwd``."""
    assert PVPYTHON, "pvpython not found although CI is set: .ci/run installs python3-paraview"
    targets = ";".join(",".join(f"{v:.17g}" for v in c) for c in cells)
    return subprocess.run([PVPYTHON, "--force-offscreen-rendering", str(PROBE), str(name), reader, targets],
                          capture_output=True, text=True, timeout=300, cwd=cwd)


def probe(path, reader, cells, name=None, cwd=None):
    out = run_probe(name or path.with_suffix(".xdmf"), reader, cells, cwd)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    line = next(l for l in out.stdout.splitlines() if l.startswith("PROBE "))
    return json.loads(line[len("PROBE "):])


@pytest.mark.parametrize("reader", ["legacy", "xdmf3"])
@pytest.mark.parametrize("fields", ["full", "midplane"])
def test_both_readers_show_every_array_in_place_with_times_fiber_and_tracers(tmp_path, fields, reader):
    path = tiny_run(tmp_path, fields)
    with open_run(path) as run:
        d = run.scene.domain
        lo, h = -d.length / 2, d.h
        # cells with distinct x, y, z indices: a transposed lattice would put other values there
        index = [(10, 7, 13), (2, 11, 5)]
        cells = [[lo + (i + 0.5) * h, lo + (j + 0.5) * h, (lo + (k + 0.5) * h) if fields == "full" else 0.0]
                 for i, j, k in index]
        seen = probe(path, reader, cells)
        np.testing.assert_allclose(seen["times"], run.times, rtol=0, atol=1e-12)
        grid = seen["blocks"]["fields"]
        expected_bounds = [lo, -lo, lo, -lo] + ([lo, -lo] if fields == "full" else [0.0, 0.0])
        np.testing.assert_allclose(grid["bounds"], expected_bounds, atol=1e-12)
        assert grid["arrays"] == [f"Q_{c}" for c in SYM] + ["u_x", "u_y", "u_z"]
        np.testing.assert_allclose(grid["centres"], cells, atol=1e-12)
        q = run.field("Q" if fields == "full" else "Q_mid")[-1]
        u = run.field("u" if fields == "full" else "u_mid")[-1]
        for c, name in enumerate(SYM):
            want = [q[c][i, j, k] if fields == "full" else q[c][i, j] for i, j, k in index]
            np.testing.assert_allclose(grid["values"][f"Q_{name}"], want, rtol=0, atol=1e-15)
        for c, name in enumerate("xyz"):
            want = [u[c][i, j, k] if fields == "full" else u[c][i, j] for i, j, k in index]
            np.testing.assert_allclose(grid["values"][f"u_{name}"], want, rtol=0, atol=1e-15)
        np.testing.assert_allclose(seen["blocks"]["fiber"]["xyz"], run.fiber[-1], atol=1e-12)
        np.testing.assert_allclose(seen["blocks"]["tracers"]["xyz"], run.tracers[-1], atol=1e-12)
        # one polyline through all fiber points, in order
        assert seen["blocks"]["fiber"]["cell_points"] == [list(range(run.fiber.shape[1]))]


@pytest.mark.parametrize("reader", ["legacy", "xdmf3"])
def test_several_fibers_show_as_one_polyline_each(tmp_path, reader):
    d = Scene.builtin("quickstart").to_dict()
    d["domain"].update(n=16, length=4.0)
    d["time"].update(steps=2, t_end=0.0)
    d["fiber"].update(relax_steps=10, count=3, lengths=[0.5, 1.0, 0.75])
    d["output"].update(path=str(tmp_path / "fibers.h5"), every=1, checkpoint_every=2, fields="none")
    path = Simulation(Scene.from_dict(d), cache_dir=tmp_path / "cache").run()
    with open_run(path) as run:
        o = run.fiber_offsets
        # ds = h/2 = 0.125: 4, 8 and 6 segments
        assert list(np.diff(o)) == [5, 9, 7]
        seen = probe(path, reader, [[0.0, 0.0, 0.0]])
        fiber = seen["blocks"]["fiber"]
        assert fiber["cell_points"] == [list(range(a, b)) for a, b in zip(o[:-1], o[1:])]
        np.testing.assert_allclose(fiber["xyz"], run.fiber[-1], atol=1e-12)


def test_run_opens_from_its_own_folder_by_the_printed_path_and_bare_name_fails_as_documented(tmp_path):
    """A user in the run's folder: the path the CLI prints (``path_to_open``) and ``./RUN.xdmf``
    open with ParaView's default reader and show the run's last fiber and tracers; the legacy
    reader opens the bare name too. The bare name with the default reader aborts, joining the
    names as docs/output.md says; if this part fails, ParaView fixed it and the note can go."""
    path = tiny_run(tmp_path, "midplane")
    bare = path.with_suffix(".xdmf").name
    printed = path_to_open(path)
    assert printed.is_absolute() and printed == (tmp_path / bare).resolve()
    with open_run(path) as run:
        fiber, tracers, times = run.fiber[-1], run.tracers[-1], run.times
    for name, reader in ((printed, "default"), (f"./{bare}", "default"), (bare, "legacy")):
        seen = probe(path, reader, [[0.0, 0.0, 0.0]], name=name, cwd=tmp_path)
        np.testing.assert_allclose(seen["times"], times, rtol=0, atol=1e-12)
        np.testing.assert_allclose(seen["blocks"]["fiber"]["xyz"], fiber, atol=1e-12)
        np.testing.assert_allclose(seen["blocks"]["tracers"]["xyz"], tracers, atol=1e-12)
    out = run_probe(bare, "default", [[0.0, 0.0, 0.0]], cwd=tmp_path)
    assert out.returncode != 0
    assert f"{bare}{path.with_suffix('.view').name}" in out.stdout + out.stderr
