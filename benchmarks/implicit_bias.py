"""Where the implicit fiber scheme's bias comes from: its early statistics against the time step.

The implicit runs of `benchmarks/results/work_precision_long.md` come out with a smoother fiber
and a faster-ordering suspension than the explicit ones. This script runs the paper's sphere
scene at n = 48 (β = 0.2) with the implicit scheme to t = 20 at several dt and seeds, and
compares two early observables whose seed spread is small, s(20) (the suspension's mean order at
t = 20) and s_f early (the fiber nematic order averaged over t in [0, 10], docs/reproduction.md),
with the explicit runs given as finished run files (their early values are read, not rerun).
A bias that halves with dt is the scheme's first-order time error.

Usage: python benchmarks/implicit_bias.py --explicit RUN.h5 [RUN.h5 ...] [--jobs 2]
Writes results/implicit_bias.md.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

from _common import header, table, write

DTS = (1 / 12, 0.04, 0.02, 0.01)
SEEDS = (0, 1)
OBSERVABLES = ("s(20)", "s_f early")


def observables(path) -> dict:
    from activefiber.output import open_run
    from activefiber.reproduce import _metrics

    metrics = _metrics()
    with open_run(path) as run:
        return {k: float(metrics[k][1](run)) for k in OBSERVABLES} | {
            "dt": float(run.scene.time.dt), "scheme": run.scene.time.fiber_scheme, "seed": run.scene.fiber.seed}


def run_one(dt: float, seed: int, out: Path) -> float:
    """One implicit run to t = 20 on one thread (in its own process); returns its wall time."""
    from activefiber import Scene, Simulation, set_num_threads

    set_num_threads(1)
    d = Scene.builtin("paper-beta0.2").to_dict()
    d["domain"].update(n=48, length=2.4)
    d["time"].update(dt=dt, t_end=20.0, fiber_scheme="implicit")
    d["suspension"]["seed"] = d["fiber"]["seed"] = seed
    every = max(1, round(1.0 / dt))  # a frame every Δt = 1, as the long runs
    d["output"].update(path=str(out), every=every, checkpoint_every=10 * every, fields="midplane")
    t0 = time.perf_counter()
    Simulation(Scene.from_dict(d), overwrite=True).run()
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--explicit", nargs="+", required=True, help="finished explicit runs of the same scene (t >= 20)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--dir", default="/tmp/activefiber-implicit-bias")
    ap.add_argument("--one", nargs=3, help=argparse.SUPPRESS)  # dt seed path: a worker process
    args = ap.parse_args()
    if args.one:
        print(run_one(float(args.one[0]), int(args.one[1]), Path(args.one[2])))
        return
    outdir = Path(args.dir)
    outdir.mkdir(parents=True, exist_ok=True)
    jobs = [(dt, seed, outdir / f"implicit-dt{dt:.4g}-seed{seed}.h5") for dt in DTS for seed in SEEDS]
    walls, running = {}, []
    for dt, seed, path in jobs:
        while len(running) >= args.jobs:
            for p in running:
                if p[0].poll() is not None:
                    walls[p[1]] = float(p[0].stdout.read().split()[-1])
                    running.remove(p)
                    break
            time.sleep(1)
        proc = subprocess.Popen([sys.executable, __file__, "--explicit", "-", "--one", str(dt), str(seed), str(path)],
                                stdout=subprocess.PIPE, text=True)
        running.append((proc, path))
    for proc, path in running:
        proc.wait()
        walls[path] = float(proc.stdout.read().split()[-1])
    rows = []
    results = [observables(p) | {"wall": None} for p in args.explicit]
    results += [observables(path) | {"wall": walls[path]} for _, _, path in jobs]
    ref = {}
    for r in results:
        if r["scheme"] == "explicit" and abs(r["dt"] - 0.01) < 1e-12:
            ref.setdefault(r["seed"], r)
    for r in sorted(results, key=lambda r: (r["scheme"], -r["dt"], r["seed"])):
        base = ref.get(r["seed"])
        diffs = [f"{r[k] - base[k]:+.4f}" if base else "-" for k in OBSERVABLES]
        rows.append([r["scheme"], f"{r['dt']:.4g}", f"{r['dt'] * 10 / (2.4 / 48) ** 2:.0f}", r["seed"],
                     f"{r['s(20)']:.4f}", f"{r['s_f early']:.4f}", *diffs,
                     f"{r['wall']:.0f}" if r["wall"] else "-"])
    notes = ("The paper's sphere scene at n = 48 (box 2.4), β = 0.2, to t = 20. C = dt K/h². Differences: each run "
             "minus the explicit run at dt = 0.01 of the same seed (the long runs' reference). The explicit rows are "
             f"read from finished t = 100 runs. Implicit runs: one thread each, {args.jobs} at a time, with other "
             f"work on the machine (load average {os.getloadavg()[0]:.1f} at the end).")
    write("implicit_bias", header("The implicit scheme's early bias against dt", notes) + "\n" + table(
        ["scheme", "dt", "C", "seed", "s(20)", "s_f early", "Δ s(20)", "Δ s_f early", "wall (s)"], rows))


if __name__ == "__main__":
    main()
