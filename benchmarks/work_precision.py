"""Speed against error of the whole coupled step, for both fiber schemes.

The paper's sphere scene (β = 0.2, φ = 0.15, the n = 32 reproduction grid: box 2.8) is run to a
short horizon (t = 2 by default: long enough for the stretch to reach its quasi-static balance,
short enough that trajectories have not decorrelated) at several dt, given as C = dt K / h²,
with the explicit and the implicit fiber scheme. Each run is compared with a reference run at a
much smaller dt (explicit, C = 2.5) in the fiber positions, Q and the velocity; the reference's
own error is estimated by Richardson from a second run at twice its dt (first order: error of
the reference ≈ its distance to the C = 5 run).

Errors are relative: rms over points (or cells) of the difference divided by the rms of the
reference's field (for X, of its displacement since t = 0). Wall time is the stepping only (no
build), on one thread.

The adaptive cases (`time.adaptive`, docs/time.md) take C as the ladder's largest step and the
stretch tolerance `max_dstretch` given in the row; the substeps column counts the steps taken
(and rejected). Past C = 50 the explicit scheme is unstable, and there the stretch control is
what keeps the run going.

Usage: python benchmarks/work_precision.py [--n 32] [--t-end 2] [--threads 1]
Writes results/work_precision.md and results/work_precision.png.

Long runs: python benchmarks/work_precision.py --long RUN.h5 ... compares the paper's statistics
(the observables of `activefiber reproduce`'s resolution ladder) of finished t = 100 runs grouped
by fiber scheme and dt: per β, the mean over seeds and their range, and the difference from the
explicit runs against the explicit seeds' spread. Writes results/work_precision_long.md
(`--long-name NAME`: results/NAME.md).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import RESULTS, header, table, write

REFERENCE_C = 2.5
#: (fiber scheme, C, adaptive stretch tolerance or None for a fixed step)
CASES = ([("explicit", c, None) for c in (5.0, 10.0, 20.0, 40.0)]
         + [("implicit", c, None) for c in (10.0, 20.0, 40.0, 100.0, 200.0, 400.0)]
         + [("explicit", 40.0, tol) for tol in (1e-3, 1e-4)] + [("explicit", 160.0, tol) for tol in (1e-3, 1e-4)]
         + [("implicit", 400.0, tol) for tol in (1e-3, 3e-4, 1e-4)])
ADAPTIVE_LEVELS = 5


def scene(n: int, c: float, scheme: str, t_end: float, max_dstretch: float | None = None):
    from activefiber import Scene

    d = Scene.builtin("paper-beta0.2").to_dict()
    length = 2.8 if n == 32 else 2.4
    d["domain"].update(n=n, length=length)
    h = length / n
    steps = math.ceil(t_end / (c * h**2 / d["fiber"]["K"]))
    d["time"].update(dt=t_end / steps, steps=steps, t_end=0.0, allow_unstable_dt=True, fiber_scheme=scheme)
    if max_dstretch is not None:
        d["time"].update(adaptive=True, adaptive_levels=ADAPTIVE_LEVELS, max_dstretch=max_dstretch)
    d["fiber"]["relax_steps"] = 2000
    d["output"].update(path=str(Path(tempfile.mkdtemp()) / "wp.h5"), fields="none")
    return Scene.from_dict(d), steps


def run(n: int, c: float, scheme: str, t_end: float, max_dstretch: float | None = None):
    """Final (X, X0, Q, u), the stepping wall time, steps, dt and the substeps taken and
    rejected (adaptive only) of one case."""
    from activefiber import Simulation

    sc, steps = scene(n, c, scheme, t_end, max_dstretch)
    sim = Simulation(sc, cache_dir=str(Path.home() / ".cache" / "activefiber")).build()
    x0 = np.array(sim.stepper.fiber())
    t0 = time.perf_counter()
    sim.stepper.run(steps)
    wall = time.perf_counter() - t0
    d = sim.stepper.diagnostics()
    taken = (d["substeps"], d["rejected_steps"]) if "substeps" in d else None
    return (np.array(sim.stepper.fiber()), x0, np.array(sim.stepper.q()), np.array(sim.stepper.velocity()), wall, steps,
            sc.time.dt, taken)


def rel(a, b, scale):
    return float(np.sqrt(np.mean((a - b) ** 2)) / scale)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=32)
    ap.add_argument("--t-end", type=float, default=2.0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--long", nargs="+", metavar="RUN", help="finished t = 100 run files to compare instead")
    ap.add_argument("--long-name", default="work_precision_long", help="results file of --long (without .md)")
    args = ap.parse_args()
    import activefiber

    if args.long:
        notes = ("The paper's sphere scenes to t = 100, grouped by fiber scheme and dt; per β the mean over seeds "
                 "(range in parentheses). Last column: each other group's mean minus the explicit one, against the "
                 "explicit seeds' range. Observables as in docs/reproduction.md. Wall: each run's stepping time as it "
                 "recorded it, with one or two threads and loads of 1 to 5 across the runs (docs/time.md says which), so "
                 "walls of different groups compare only roughly; steps evaluated: the fixed step's steps, the adaptive step's substeps "
                 "taken plus undone, each about one step's cost (docs/time.md), independent of the load; per run, the wall per step evaluated and the part of it the step's phase timers account for (the rest: output, and the adaptive step's snapshot and controls). 'explicit "
                 "adaptive 0.001': time.adaptive with max_dstretch = 0.001, dt the ladder's largest step.")
        write(args.long_name, header("Long runs: the paper's statistics by fiber scheme and dt", notes) + "\n"
              + long_runs(args.long))
        return

    activefiber.set_num_threads(args.threads)
    ref = run(args.n, REFERENCE_C, "explicit", args.t_end)
    half = run(args.n, 2 * REFERENCE_C, "explicit", args.t_end)
    xr, x0, qr, ur = ref[:4]
    scales = (np.sqrt(np.mean((xr - x0) ** 2)), np.sqrt(np.mean((qr - qr.mean(axis=(1, 2, 3), keepdims=True)) ** 2)), np.sqrt(np.mean(ur**2)))

    def errors(case):
        x, _, q, u = case[:4]
        return [rel(x, xr, scales[0]), rel(q, qr, scales[1]), rel(u, ur, scales[2])]

    rows = [["explicit (reference)", REFERENCE_C, ref[6], ref[5], "", *["≈ %.2e" % e for e in errors(half)], f"{ref[4]:.1f}"]]
    results = []
    for scheme, c, tol in CASES:
        label = scheme if tol is None else f"{scheme}, adaptive {tol:g}"
        try:
            case = run(args.n, c, scheme, args.t_end, tol)
        except activefiber.errors.NumericalError as e:
            rows.append([label, c, "-", "-", "", "blew up", "", "", str(e)[:60]])
            print(rows[-1], flush=True)
            continue
        err = errors(case)
        results.append((scheme if tol is None else f"{scheme}, adaptive", c, case[4], err))
        taken = "" if case[7] is None else f"{case[7][0]} ({case[7][1]})"
        rows.append([label, c, f"{case[6]:.4g}", case[5], taken, *[f"{e:.2e}" for e in err], f"{case[4]:.1f}"])
        print(rows[-1], flush=True)
    notes = (f"The paper's sphere scene (β = 0.2), n = {args.n}, to t = {args.t_end:g}, one seed; dt = C h²/K rounded so "
             f"the steps end at t = {args.t_end:g}. Errors against the explicit run at C = {REFERENCE_C:g}: relative rms of "
             "the fiber positions (scaled by the reference's rms displacement), of Q (scaled by its rms deviation from "
             "the mean) and of u; the reference row gives its own error estimate (distance to the run at 2× its dt, "
             f"first order). Wall: stepping only, {args.threads} thread(s). Explicit runs past C = 50 blow up "
             "(benchmarks/results/fiber_dt.md). Adaptive rows: C is the largest step of a ladder of "
             f"{ADAPTIVE_LEVELS} levels, the number after 'adaptive' the stretch tolerance time.max_dstretch "
             "(time.cfl at its default); substeps: steps taken (rejected).")
    write("work_precision", header("Work against precision of the coupled step, both fiber schemes", notes) + "\n"
          + table(["scheme", "C = dt K/h²", "dt", "steps", "substeps (rejected)", "err X", "err Q", "err u", "wall (s)"], rows))
    figure(results, RESULTS / "work_precision.png")


def long_runs(paths) -> str:
    """Markdown table of the ladder observables per (scheme, dt) and β, against the explicit runs
    with a seed spread."""
    from activefiber.output import open_run
    from activefiber.reproduce import _metrics

    metrics = _metrics()
    groups: dict = {}
    walls: dict = {}
    evaluated: dict = {}
    per_step: dict = {}
    for p in paths:
        with open_run(p) as run:
            t = run.scene.time
            key = (t.fiber_scheme + (f" adaptive {t.max_dstretch:g}" if t.adaptive else ""), float(t.dt))
            beta = float(run.scene.suspension.beta)
            values = {m: f(run) for m, (_, f) in metrics.items()}
            groups.setdefault(key, {}).setdefault(beta, []).append(values)
            wall = np.nansum(run.diagnostic("seconds_per_step") * np.r_[0, np.diff(run.steps)])
            walls.setdefault(key, []).append(wall)
            # the work of a run independent of the machine's load: steps of the fixed step, or
            # substeps taken plus undone of the adaptive one
            names = run.names("diagnostics")
            work = (np.nansum(run.diagnostic("substeps")[1:]) + np.nansum(run.diagnostic("rejected_steps")[1:])
                    if "substeps" in names else run.steps[-1])
            evaluated.setdefault(key, []).append(int(work))
            from activefiber.simulation import PHASES

            phases = sum(np.nansum(run.timing(p)) for p in PHASES)
            per_step.setdefault(key, []).append((1e3 * wall / work, 1e3 * phases / work))
    # the reference: the explicit group with the most runs (a seed spread), then the largest dt
    explicit = sorted((k for k in groups if k[0] == "explicit"),
                      key=lambda k: (-sum(len(v) for v in groups[k].values()), -k[1]))
    ref = groups[explicit[0]] if explicit else {}
    keys = sorted(groups, key=lambda k: (k[0] != "explicit", k[1]))
    lines = ["| scheme, dt | wall per run (s) | steps evaluated per run | ms per step evaluated | of which the step's phases |",
             "|---|---:|---:|---:|---:|"]
    lines += [f"| {k[0]}, {k[1]:.4g} | {min(walls[k]):.0f}–{max(walls[k]):.0f} | {min(evaluated[k])}–{max(evaluated[k])} | "
              + ", ".join(f"{w:.0f}" for w, _ in per_step[k]) + " | " + ", ".join(f"{p:.0f}" for _, p in per_step[k]) + " |"
              for k in keys]
    lines += ["", "| observable | β | " + " | ".join(f"{k[0]}, dt {k[1]:.3g}" for k in keys) + " | difference / explicit seed spread |",
              "|---|---:|" + "---:|" * (len(keys) + 1)]
    for m in metrics:
        for beta in sorted({b for g in groups.values() for b in g}):
            cells, means = [], {}
            for k in keys:
                vals = [v[m] for v in groups[k].get(beta, [])]
                if vals:
                    means[k] = float(np.mean(vals))
                    cells.append(f"{means[k]:.3f} ({min(vals):.3f}–{max(vals):.3f})" if len(vals) > 1 else f"{vals[0]:.3f}")
                else:
                    cells.append("-")
            diff = "-"
            if explicit and explicit[0] in means and beta in ref:
                spread = float(np.ptp([v[m] for v in ref[beta]]))
                others = [f"{means[k] - means[explicit[0]]:+.3f} / {spread:.3f}" for k in keys if k != explicit[0] and k in means]
                diff = "; ".join(others) or "-"
            lines.append(f"| {m} | {beta:g} | " + " | ".join(cells) + f" | {diff} |")
    return "\n".join(lines) + "\n"


def figure(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4), constrained_layout=True)
    for ax, k, name in zip(axes, range(3), ("fiber X", "Q", "u")):
        for scheme, marker in (("explicit", "o"), ("implicit", "s"), ("explicit, adaptive", "^"), ("implicit, adaptive", "v")):
            pts = sorted((w, e[k]) for s, c, w, e in results if s == scheme)
            if pts:
                w, e = zip(*pts)
                ax.loglog(w, e, marker=marker, label=scheme)
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel(f"relative error, {name}")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    os.environ.setdefault("RAYON_NUM_THREADS", "1")
    main()
