"""Time per step and its phase breakdown for the standard scenes; writes ``results/step.md``.

Each configuration runs in its own process (so the peak memory is its own): the scene is built
(sphere matrices formed or loaded from the cache, reported separately), a few warm-up steps run,
then ``--steps`` steps are timed. The periodic suspension is also stepped by a straightforward
NumPy implementation of the same discrete step (``numpy_step``; Bingham closure evaluated with
the shipped table in NumPy), measured in the same run, as the baseline.

Usage: ``python benchmarks/step.py [--periodic 32 64 96] [--sphere 32 48 64] [--threads 1 2]``
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from _common import header, table, write

BATCHES = 5


def scene_for(kind: str, n: int, tmp: Path):
    from activefiber import Scene

    if kind == "periodic":
        d = Scene.builtin("periodic-suspension").to_dict()
        d["domain"]["n"] = n
    else:
        d = Scene.builtin("paper-beta0.2").to_dict()
        h_needed = 2.0 / (1 - 8.0 / n)  # box side holding the sphere, support and a spare cell
        d["domain"].update(n=n, length=max(2.4, round(h_needed + 0.01, 2)))
        h = d["domain"]["length"] / n
        from activefiber import _engine

        d["time"]["dt"] = 0.9 * _engine.FIBER_DT_CONSTANTS["explicit"][0] * h**2 / 10.0
        d["fiber"]["relax_steps"] = 200
    d["time"].update(steps=10**6, t_end=0.0)
    d["output"].update(path=str(tmp / f"{kind}{n}.h5"), every=10**6, checkpoint_every=10**6, fields="none")
    return Scene.from_dict(d)


def one(kind: str, n: int, threads: int, steps: int, cache: str) -> dict:
    import tempfile

    import activefiber
    from activefiber import Simulation

    activefiber.set_num_threads(threads)
    tmp = Path(tempfile.mkdtemp())
    t0 = time.perf_counter()
    sim = Simulation(scene_for(kind, n, tmp), cache_dir=cache).build()
    setup = time.perf_counter() - t0
    sim.stepper.run(2)
    sim.stepper.diagnostics()
    # Best of several batches: on a shared (virtual) machine single batches vary by tens of
    # percent; the best batch is the closest to the code's own cost.
    per_step, phases = np.inf, {}
    for _ in range(BATCHES):
        t0 = time.perf_counter()
        sim.stepper.run(steps)
        batch = (time.perf_counter() - t0) / steps
        timings = sim.stepper.diagnostics()["timings"]
        if batch < per_step:
            per_step, phases = batch, {k: v / steps for k, v in timings.items()}
    info = sim.stepper.info
    sim.close()
    return {"setup": setup, "per_step": per_step, "phases": phases,
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "from_cache": all(v.get("from_cache", False) for v in info.values() if isinstance(v, dict)) if info else None}


def numpy_baseline(n: int, repeats: int = 3) -> float:
    from activefiber.closure.table import Table
    from activefiber.grid import PeriodicGrid
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from reference_step import numpy_step
    from activefiber.simulation import isotropic_q

    grid = PeriodicGrid(n, 2 * np.pi)
    q = isotropic_q(n, 0.01, 0, grid)
    table = Table.load()
    numpy_step(q, grid.h, 0.05, -1.0, 5e-4, 1e-3, table, grid)
    t0 = time.perf_counter()
    for _ in range(repeats):
        q = numpy_step(q, grid.h, 0.05, -1.0, 5e-4, 1e-3, table, grid)
    return (time.perf_counter() - t0) / repeats


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periodic", type=int, nargs="*", default=[32, 64, 96])
    ap.add_argument("--sphere", type=int, nargs="*", default=[32, 48, 64])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--numpy", type=int, nargs="*", default=[32, 64])
    ap.add_argument("--one", nargs=5, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        kind, n, t, steps, cache = args.one
        print(json.dumps(one(kind, int(n), int(t), int(steps), cache)))
        return
    import tempfile

    cache = tempfile.mkdtemp(prefix="afcache-")
    rows = []
    phases = ("transforms", "closure", "spreading", "constrained", "fiber", "pointwise")
    for kind, sizes in (("periodic", args.periodic), ("sphere", args.sphere)):
        for n in sizes:
            for t in args.threads:
                out = subprocess.run([sys.executable, __file__, "--one", kind, str(n), str(t), str(args.steps), cache],
                                     capture_output=True, text=True)
                if out.returncode != 0:
                    print(out.stderr, file=sys.stderr)
                    rows.append([kind, n, t, "failed"] + [""] * (len(phases) + 3))
                    continue
                r = json.loads(out.stdout.strip().splitlines()[-1])
                rows.append([kind, n, t, r["setup"], 1e3 * r["per_step"]] + [1e3 * r["phases"].get(p, 0.0) for p in phases]
                            + [r["peak_mb"], "yes" if r["from_cache"] else "no"])
                print(rows[-1], file=sys.stderr)
    base_rows = []
    for n in args.numpy:
        t_np = numpy_baseline(n)
        eng = next((r for r in rows if r[0] == "periodic" and r[1] == n and r[2] == max(args.threads) and r[3] != "failed"), None)
        base_rows.append([n, 1e3 * t_np, eng[4] if eng else float("nan"), t_np * 1e3 / eng[4] if eng else float("nan")])
    cols = ["scene", "n", "threads", "setup s", "ms/step"] + [f"{p} ms" for p in phases] + ["peak MB", "matrices cached"]
    notes = ("Periodic: the `periodic-suspension` scene (box 2π, no fiber). Sphere: the paper's parameters with "
             "β = 0.2 and φ = 0.15 (fiber, suspension, no-slip and anchoring constraints), box side 2.4 or the "
             "smallest that holds the sphere, dt at 0.9 of the fiber limit. 'setup' includes the fiber relaxation "
             "and forming (or, on the second thread count, loading) the sphere's factors. Times per step are the "
             f"best of {BATCHES} batches of --steps steps, with that batch's phases (the machine is a shared "
             "virtual machine whose single batches vary by tens of percent).")
    text = header("Time per step", notes) + "\n" + table(cols, rows)
    text += "\n## Against a NumPy implementation of the same periodic step\n\n" + table(
        ["n", "NumPy ms/step", f"engine ms/step ({max(args.threads)} threads)", "speed-up"], base_rows)
    write("step", text)


if __name__ == "__main__":
    main()
