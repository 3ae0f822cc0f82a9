"""The reproduction pipeline end to end on tiny runs: run, skip when finished, figures, tables."""

import io

import numpy as np

from activefiber import open_run
from activefiber.cli import main
from activefiber.reproduce import RUNS, figures_and_tables, run_all, status

NAMES = ["n32-paper-beta0.1-seed1", "n32-tracers"]


def test_every_run_of_the_set_validates_at_full_scale(tmp_path):
    for spec in RUNS:
        scene = spec.scene(tmp_path).validate()
        assert scene.domain.n == spec.n
        assert scene.time.total_steps() * scene.time.dt >= 100 - 1e-9  # the paper's horizon


def test_tiny_reproduction_runs_skips_finished_runs_and_draws_figures_and_tables(tmp_path):
    log = io.StringIO()
    codes = run_all(tmp_path, jobs=2, names=NAMES, tiny=True, stream=log)
    assert codes == {name: 0 for name in NAMES}, log.getvalue()
    assert [s for _, s in status(tmp_path, NAMES, tiny=True)] == ["finished", "finished"]
    with open_run(tmp_path / f"{NAMES[0]}.h5") as run:
        assert run.frames == 5 and np.isfinite(run.fiber).all()
    before = (tmp_path / f"{NAMES[0]}.h5").stat().st_mtime_ns
    log = io.StringIO()
    assert run_all(tmp_path, names=NAMES, tiny=True, stream=log) == {}
    assert "finished, skipped" in log.getvalue()
    assert (tmp_path / f"{NAMES[0]}.h5").stat().st_mtime_ns == before
    written = figures_and_tables(tmp_path, NAMES, tiny=True, stream=io.StringIO())
    names = {p.name for p in written}
    assert {"fiber_order.npz", "suspension_order.png", "correlation_fiber_tracers.npz", "summary-n32.md"} <= names
    table = (tmp_path / "summary-n32.md").read_text()
    assert all(name in table for name in NAMES)
    assert {"ladder.md", "ladder.png"} <= names
    ladder = (tmp_path / "ladder.md").read_text()
    assert "| s_f late | 0.1 |" in ladder  # the fiber run's row (the tracer run has no fiber)


def test_cli_reports_status_and_refuses_unknown_runs(tmp_path, capsys):
    assert main(["reproduce", str(tmp_path), "--status", "--only", "n64-tracers"]) == 0
    assert "n64-tracers" in capsys.readouterr().out
    assert main(["reproduce", str(tmp_path), "--only", "no-such-run"]) == 2
    assert "unknown run" in capsys.readouterr().err
