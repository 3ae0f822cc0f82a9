"""The XDMF sidecar's name as the command line reports it (ParaView itself: test_paraview.py)."""

import re
import subprocess
import sys
from pathlib import Path

from activefiber import Scene
from activefiber.xdmf import path_to_open


def test_run_reports_the_sidecar_by_its_absolute_path_from_a_relative_output(tmp_path):
    # a relative -o from the run's folder: the bare name would abort ParaView's default reader
    d = Scene.builtin("periodic-suspension").to_dict()
    d["domain"]["n"] = 16
    d["time"].update(steps=2, t_end=0.0)
    d["output"].update(every=2, checkpoint_every=2)
    (tmp_path / "s.toml").write_text(Scene.from_dict(d).to_toml())
    out = subprocess.run([sys.executable, "-m", "activefiber", "run", "s.toml", "-o", "cli.h5", "-q"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    shown = Path(re.search(r"in ParaView via (\S+)\)", out.stderr).group(1))
    assert shown == (tmp_path / "cli.xdmf").resolve() and shown.is_file()
    assert path_to_open(tmp_path / "cli.h5") == shown
