"""Reproduce the paper's numerical section: the run set at three resolutions, and its status.

``activefiber reproduce DIR`` runs or resumes every run of :data:`RUNS` into ``DIR/NAME.h5``
(scene files in ``DIR/scenes/``, logs in ``DIR/logs/``), skipping finished ones; it never
overwrites a finished run unless ``--overwrite`` names it. Runs execute as separate
``activefiber run`` processes, ``--jobs`` at a time with the machine's cores shared between them
(two single-thread runs use two cores better than one run on two threads: the step's
transforms and triangular solves do not scale perfectly, and two runs overlap each other's
serial parts).

The run set (``docs/reproduction.md`` gives scale and wall time per run):

- n = 64, the built-in paper scenes unchanged but for the frame cadence (a frame every Δt = 1):
  ``paper-beta0``, ``paper-beta0.1``, ``paper-beta0.2``, ``tracers``;
- n = 48 (box 2.4, dt = 0.01, 10 000 steps to t = 100): β = 0, 0.1, 0.2, seeds 0 and 1;
- n = 32 (box 2.8, dt = 0.025, 4000 steps): β = 0, 0.1, 0.2, seeds 0 and 1, and the tracers.

The seed of a run sets both the fiber's initial walk and the suspension's perturbation.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from .scene import Scene

BETAS = (0.0, 0.1, 0.2)


@dataclass(frozen=True)
class RunSpec:
    """One run: a built-in scene and the fields changed from it."""

    name: str
    base: str
    n: int
    changes: dict = field(default_factory=dict, hash=False, compare=False)

    def scene(self, directory: Path, tiny: bool = False) -> Scene:
        """The run's scene, writing to ``DIR/NAME.h5``; ``tiny`` shrinks it to a pipeline check
        (n = 16 in a box of 4, 12 steps, a frame every 3, 50 tracers, 20 relaxation steps)."""
        data = Scene.builtin(self.base).to_dict()
        for section, values in self.changes.items():
            data[section].update(values)
        if tiny:
            data["domain"].update(n=16, length=4.0)
            data["time"].update(dt=min(data["time"]["dt"], 0.1), t_end=0.0, steps=12)
            data["output"].update(every=3, checkpoint_every=6)
            data["fiber"]["relax_steps"] = min(data["fiber"]["relax_steps"], 20)
            data["tracers"]["count"] = min(data["tracers"]["count"], 50)
        data["output"]["path"] = str(Path(directory) / f"{self.name}.h5")
        return Scene.from_dict(data, name=self.name)


def _beta_name(beta: float) -> str:
    return f"paper-beta{beta:g}"


def _runs() -> tuple[RunSpec, ...]:
    runs = []
    # n = 32 and 48: dt at 33 and 40 h²/K, below the measured stretching threshold (45 at n = 48)
    # with the margin of the paper scenes (36 h²/K at n = 64); a frame every Δt = 1
    for n, length, dt, every in ((32, 2.8, 0.025, 40), (48, 2.4, 0.01, 100)):
        for seed in (0, 1):
            for b in BETAS:
                changes = {"domain": {"n": n, "length": length}, "time": {"dt": dt},
                           "suspension": {"seed": seed}, "fiber": {"seed": seed},
                           "output": {"every": every, "checkpoint_every": 5 * every}}
                runs.append(RunSpec(f"n{n}-{_beta_name(b)}-seed{seed}", _beta_name(b), n, changes))
        if n == 32:
            runs.append(RunSpec("n32-tracers", "tracers", 32, {
                "domain": {"n": 32, "length": 2.8}, "time": {"dt": 0.05}, "tracers": {"count": 5000},
                "output": {"every": 20, "checkpoint_every": 100}}))
    # n = 64: the built-in paper scenes (dt = 0.005), a frame every Δt = 1; tracers dt = 0.015
    runs += [RunSpec(f"n64-{_beta_name(b)}", _beta_name(b), 64, {"output": {"every": 200, "checkpoint_every": 1000}})
             for b in BETAS]
    runs.append(RunSpec("n64-tracers", "tracers", 64, {"output": {"every": 200, "checkpoint_every": 1000}}))
    return tuple(runs)


#: Every run of the reproduction, coarsest first: the resolution ladder fills from the bottom.
RUNS: tuple[RunSpec, ...] = _runs()


def run_status(path: Path, total_steps: int) -> str:
    """``"missing"``, ``"finished"`` (a frame at the last step), ``"partial"`` or ``"unreadable"``."""
    from .output import open_run

    path = Path(path)
    if not path.exists():
        return "missing"
    try:
        with open_run(path) as run:
            if run.frames and int(run.steps[-1]) >= total_steps:
                return "finished"
            return "partial"
    except (OSError, ValueError, KeyError):
        return "unreadable"


def _chosen(names):
    return [r for r in RUNS if names is None or r.name in names]


def status(directory, names=None, tiny: bool = False) -> list[tuple[RunSpec, str]]:
    """The status of each run (of ``names``, default all) in ``directory``."""
    directory = Path(directory)
    return [(r, run_status(directory / f"{r.name}.h5", r.scene(directory, tiny).time.total_steps()))
            for r in _chosen(names)]


def write_scenes(directory, tiny: bool = False) -> dict[str, Path]:
    """Write every run's scene file under ``DIR/scenes`` (unchanged files are left alone)."""
    scenes = Path(directory) / "scenes"
    scenes.mkdir(parents=True, exist_ok=True)
    out = {}
    for r in RUNS:
        text = r.scene(directory, tiny).to_toml()
        p = scenes / f"{r.name}.toml"
        if not p.exists() or p.read_text() != text:
            p.write_text(text)
        out[r.name] = p
    return out


def run_all(directory, jobs: int = 2, names=None, overwrite=(), tiny: bool = False,
            stream=sys.stderr) -> dict[str, int]:
    """Run or resume every unfinished run of ``names`` (default all), ``jobs`` at a time.

    Each run is ``python -m activefiber run SCENE -o DIR/NAME.h5 --threads T`` with
    ``T = max(1, cores // jobs)``, resumed when a partial file exists; its output (a progress
    line per frame) goes to ``DIR/logs/NAME.log``. Returns each started run's exit code.
    """
    directory = Path(directory)
    scenes = write_scenes(directory, tiny)
    (directory / "logs").mkdir(exist_ok=True)
    threads = max(1, (os.cpu_count() or 1) // max(1, jobs))
    todo = []
    for spec, state in status(directory, names, tiny):
        if state == "finished" and spec.name not in overwrite:
            stream.write(f"{spec.name}: finished, skipped\n")
            continue
        mode = "--overwrite" if state in ("unreadable", "missing") or spec.name in overwrite else "--resume"
        todo.append((spec, mode))
    codes: dict[str, int] = {}
    running: list[tuple[RunSpec, subprocess.Popen, float, object]] = []
    while todo or running:
        while todo and len(running) < jobs:
            spec, mode = todo.pop(0)
            log = open(directory / "logs" / f"{spec.name}.log", "a")
            cmd = [sys.executable, "-m", "activefiber", "run", str(scenes[spec.name]), "-o",
                   str(directory / f"{spec.name}.h5"), "--threads", str(threads), mode]
            stream.write(f"{spec.name}: started ({mode[2:]}, {threads} thread(s), load average "
                         f"{os.getloadavg()[0]:.1f})\n")
            running.append((spec, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT), time.time(), log))
        time.sleep(2)
        stream.flush()
        for item in list(running):
            spec, proc, t0, log = item
            if proc.poll() is not None:
                log.close()
                running.remove(item)
                codes[spec.name] = proc.returncode
                stream.write(f"{spec.name}: exit {proc.returncode} after {time.time() - t0:.0f} s (load average "
                             f"{os.getloadavg()[0]:.1f})\n")
    return codes


# ---- figures and tables ---------------------------------------------------------------------
def groups(directory, names=None, tiny: bool = False) -> dict[int, list[Path]]:
    """Finished run files by grid size n."""
    out: dict[int, list[Path]] = {}
    for spec, state in status(directory, names, tiny):
        if state == "finished":
            out.setdefault(spec.n, []).append(Path(directory) / f"{spec.name}.h5")
    return out


def _window(t, x, lo, hi):
    import numpy as np

    keep = (t >= lo) & (t <= hi)
    return float(np.mean(x[keep])) if keep.any() else float("nan")


def summary(paths, early=(0.0, 10.0), late=(75.0, 100.0)) -> str:
    """Markdown tables of the runs: scale and wall time; early and late means of ``s``, ``s_f``,
    ``ℓ_p`` and the fiber's mean distance from the centre; ``C(r)`` at the default lags.

    ``early`` and ``late`` are time windows (clipped to each run's span: a short run's late
    window is its last quarter).
    """
    import numpy as np

    from . import runs
    from .output import open_run

    opened = [open_run(p) for p in paths]
    try:
        lines = ["| run | β | grid | fiber points, L | frames, t | wall (s) |", "|---|---:|---|---|---|---:|"]
        for r in opened:
            d = r.scene.domain
            wall = np.nansum(r.diagnostic("seconds_per_step") * np.r_[0, np.diff(r.steps)])
            fib = "-"
            if r.fiber is not None:
                length = np.linalg.norm(np.diff(r.fiber[0], axis=0), axis=1).sum()
                fib = f"{r.fiber.shape[1]}, {length:.2f}"
            elif r.tracers is not None:
                fib = f"{r.tracers.shape[1]} tracers"
            lines.append(f"| {r.path.stem} | {runs.beta(r):g} | n = {d.n}, box {d.length:g}, h = {d.h:.4f} | {fib} "
                         f"| {r.frames}, 0-{r.times[-1]:g} (dt {r.scene.time.dt:g}) | {wall:.0f} |")
        lines += ["", "| run | β | s(20) | s late | s_f early | s_f late | ℓ_p early | ℓ_p late | mean abs(X) t=0 "
                  "| mean abs(X) late |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in opened:
            t = r.times
            span = t[-1] if len(t) else 0.0
            lo, hi = (late if span >= late[1] else (0.75 * span, span))
            s = runs.suspension_order(r)["s"]
            s20 = f"{np.interp(20, t, s):.3f}"
            if r.fiber is None:
                rad = np.linalg.norm(r.tracers, axis=2).mean(axis=1)
                lines.append(f"| {r.path.stem} | {runs.beta(r):g} | {s20} | {_window(t, s, lo, hi):.3f} | - | - | - | - "
                             f"| {rad[0]:.3f} | {_window(t, rad, lo, hi):.3f} |")
                continue
            sf = runs.fiber_order(r)["s_f"]
            lp = runs.persistence_length(r)["ell_p"]
            ext = runs.fiber_extent(r)["mean_radius"]
            lines.append(f"| {r.path.stem} | {runs.beta(r):g} | {s20} | {_window(t, s, lo, hi):.3f} "
                         f"| {_window(t, sf, *early):.3f} | {_window(t, sf, lo, hi):.3f} | {_window(t, lp, *early):.3f} "
                         f"| {_window(t, lp, lo, hi):.3f} | {ext[0]:.3f} | {_window(t, ext, lo, hi):.3f} |")
        lines += ["", "C(r) at the default lags (bins of width 0.05; r = 0.1, 0.3, 0.5, 0.7, 0.9), and the smallest r "
                  "where C < 0", "", "| run | Δt | C(0.1) | C(0.3) | C(0.5) | C(0.7) | C(0.9) | first r with C < 0 |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|"]
        for r in opened:
            which = "fiber" if r.fiber is not None else "tracers"
            if r.frames < 2:
                continue
            corr = runs.displacement_correlation(r, which=which)
            idx = [int(np.argmin(abs(corr["r"] - v))) for v in (0.1, 0.3, 0.5, 0.7, 0.9)]
            for dt, c in zip(corr["dt"], corr["C"]):
                neg = corr["r"][np.flatnonzero(c < 0)]
                first = f"{neg[0]:.3f}" if len(neg) else "-"
                vals = " | ".join(f"{c[i]:.3f}" for i in idx)
                lines.append(f"| {r.path.stem} ({which}) | {dt:g} | {vals} | {first} |")
    finally:
        for r in opened:
            r.close()
    return "\n".join(lines) + "\n"


#: The observables of the resolution ladder: name -> (description, function of an open run).
def _metrics():
    import numpy as np

    from . import runs

    def window(name, key, lo, hi):
        def f(run):
            t = run.times
            span = t[-1]
            a, b = (lo, hi) if span >= hi else (0.75 * span, span) if hi > 10 else (lo, hi)
            return _window(t, getattr(runs, name)(run)[key], a, b)
        return f

    def at(name, key, time):
        return lambda run: float(np.interp(time, run.times, getattr(runs, name)(run)[key]))

    def lp_drop(run):
        lp = runs.persistence_length(run)["ell_p"]
        early = lp[run.times <= 10]
        return float(early.min() / lp[0])

    def director_coherence(run):
        # (3 λ_max(<m m>) - 1)/2 of the local directors m of the balls holding fiber (1: one
        # director across the sphere; about 0 for directors in random directions), averaged over
        # up to 6 frames of the late window
        from . import analysis as an

        x = run.fiber
        t = run.times
        lo = 75.0 if t[-1] >= 100 else 0.75 * t[-1]
        frames = np.flatnonzero(t >= lo)
        frames = frames[np.linspace(0, len(frames) - 1, min(6, len(frames))).astype(int)]
        centers = runs.lattice_centers(runs.sphere_radius(run), runs.DEFAULT_LATTICE_SPACING)
        values = []
        for f in frames:
            res = an.fiber_nematic(x[f], centers, an.DEFAULT_NEMATIC_RADIUS)
            m = res["director"][res["count"] > 0]
            values.append(1.5 * np.linalg.eigvalsh(np.einsum("ki,kj->ij", m, m) / len(m))[-1] - 0.5)
        return float(np.mean(values))

    def extent_change(run):
        r = runs.fiber_extent(run)["mean_radius"]
        return _window(run.times, r, 75, 100) - float(r[0])

    return {
        "s(20)": ("suspension order at t = 20", at("suspension_order", "s", 20.0)),
        "s late": ("suspension order, mean over t in [75, 100]", window("suspension_order", "s", 75, 100)),
        "s_f early": ("fiber order, mean over t in [0, 10]", window("fiber_order", "s_f", 0, 10)),
        "s_f late": ("fiber order, mean over t in [75, 100]", window("fiber_order", "s_f", 75, 100)),
        "director coherence late": ("order of the local fiber directors across the sphere, t in [75, 100]",
                                    director_coherence),
        "l_p min/l_p(0)": ("smallest ℓ_p over t <= 10 over its initial value (< 1: an initial drop)", lp_drop),
        "l_p late": ("persistence length, mean over t in [75, 100]", window("persistence_length", "ell_p", 75, 100)),
        "mean|X| change": ("mean distance of the fiber from the centre, late mean minus initial (< 0: condensing)",
                           extent_change),
    }


def ladder(directory, names=None, tiny: bool = False) -> dict:
    """The observables of every finished fiber run: ``{metric: {n: {β: [value per seed]}}}``."""
    from .output import open_run

    metrics = _metrics()
    out: dict = {m: {} for m in metrics}
    for n, paths in sorted(groups(directory, names, tiny).items()):
        for path in paths:
            with open_run(path) as run:
                if run.fiber is None:
                    continue
                beta = float(run.scene.suspension.beta)
                for m, (_, f) in metrics.items():
                    out[m].setdefault(n, {}).setdefault(beta, []).append(f(run))
    return out


def ladder_table(values: dict) -> str:
    """Markdown: per metric and β, the mean over seeds (and the seeds' range) at each n; then the
    effect of β (mean at the largest β minus at β = 0) against the largest spread between seeds."""
    import numpy as np

    sizes = sorted({n for per_n in values.values() for n in per_n})
    descriptions = {m: d for m, (d, _) in _metrics().items()}
    lines = ["| observable | β | " + " | ".join(f"n = {n}" for n in sizes) + " |",
             "|---|---:|" + "---:|" * len(sizes)]
    effects = ["", "| observable | " + " | ".join(f"n = {n}: effect / seed spread" for n in sizes) + " |",
               "|---|" + "---:|" * len(sizes)]
    for m, per_n in values.items():
        betas = sorted({b for per_b in per_n.values() for b in per_b})
        for b in betas:
            cells = []
            for n in sizes:
                v = per_n.get(n, {}).get(b)
                if not v:
                    cells.append("-")
                elif len(v) == 1:
                    cells.append(f"{v[0]:.3f}")
                else:
                    cells.append(f"{np.mean(v):.3f} ({min(v):.3f}-{max(v):.3f})")
            lines.append(f"| {m} | {b:g} | " + " | ".join(cells) + " |")
        row = []
        for n in sizes:
            per_b = per_n.get(n, {})
            if 0.0 in per_b and len(per_b) > 1:
                top = max(per_b)
                effect = np.mean(per_b[top]) - np.mean(per_b[0.0])
                spread = max((max(v) - min(v) for v in per_b.values() if len(v) > 1), default=float("nan"))
                row.append(f"{effect:+.3f} / {spread:.3f}")
            else:
                row.append("-")
        effects.append(f"| {m}: {descriptions[m]} | " + " | ".join(row) + " |")
    return "\n".join(lines + effects) + "\n"


def ladder_figure(values: dict, path) -> Path:
    """One panel per observable: value against β, one colour per n, a dot per seed and a line
    through the seeds' mean. Saves ``path`` (PNG) and the numbers beside it (``.npz``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    path = Path(path)
    metrics = list(values)
    fig, axes = plt.subplots(2, (len(metrics) + 1) // 2, figsize=(4 * ((len(metrics) + 1) // 2), 7), squeeze=False)
    arrays = {}
    for ax, m in zip(axes.flat, metrics):
        for n, per_b in sorted(values[m].items()):
            betas = sorted(per_b)
            means = [np.mean(per_b[b]) for b in betas]
            line, = ax.plot(betas, means, "-", label=f"n = {n}")
            for b in betas:
                ax.plot([b] * len(per_b[b]), per_b[b], "o", color=line.get_color(), ms=4)
            arrays[f"{m}|n{n}|beta"] = np.array(betas)
            arrays[f"{m}|n{n}|mean"] = np.array(means)
        ax.set_title(m)
        ax.set_xlabel("β")
    for ax in axes.flat[len(metrics):]:
        ax.axis("off")
    axes.flat[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    np.savez(path.with_suffix(".npz"), **arrays)
    return path


def figures_and_tables(directory, names=None, tiny: bool = False, stream=sys.stderr) -> list[Path]:
    """For each grid size with finished runs: the figure set in ``DIR/figures/nN`` and the
    tables in ``DIR/summary-nN.md``. Returns the files written."""
    from .figures import make_figures

    directory = Path(directory)
    written = []
    for n, paths in sorted(groups(directory, names, tiny).items()):
        report = make_figures(paths, directory / "figures" / f"n{n}")
        written += list(report.written)
        table = directory / f"summary-n{n}.md"
        table.write_text(f"# Reproduction runs at n = {n}\n\n" + summary(paths))
        written.append(table)
        stream.write(f"n = {n}: {len(paths)} runs, {len(report.written)} figure files, {table}\n")
    values = ladder(directory, names, tiny)
    if any(values[m] for m in values):
        table = directory / "ladder.md"
        table.write_text("# The observables at each resolution (mean over seeds, and their range)\n\n"
                         + ladder_table(values))
        (directory / "figures").mkdir(parents=True, exist_ok=True)
        written += [table, ladder_figure(values, directory / "figures" / "ladder.png")]
        stream.write(f"resolution ladder: {table}\n")
    return written
