"""Cost of the full suspension model's stresses: the σ_b fixed point and the ζ steric term.

Runs the `full-model-periodic` example scene (n = 32, periodic, with a fiber) and the built-in
`quickstart` scene (n = 40, sphere, with a fiber; its factors cached under /tmp and formed before
the timing) on one thread with σ_b and ζ switched on and off, for 20 steps after 20 warm-up
steps, and reports the wall time per step, the Stokes solves per step of the constraint stress's
fixed point (the stepper's `flow_iterations` diagnostic; docs/model.md §2.5) and the 1-minute
load average after each row (the machine is shared).

With `--baseline PYTHON` every row is also measured with another build (an interpreter whose
`activefiber` is that build, e.g. the relaxed fixed-point iteration of an earlier commit), the
two alternating row by row, `--rounds` times each; the wall time is the median over the rounds.
The solve counts do not depend on the machine's load.

Usage: python benchmarks/constraint_stress.py [--steps 20] [--baseline PYTHON] [--rounds 3]
Writes results/constraint_stress.md.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from _common import header, table, write

ROOT = Path(__file__).resolve().parent.parent
CASES = [(0.0, 0.0), (0.0, 0.5), (0.1421, 0.5), (1.0, 0.5), (2.0, 0.5)]
CACHE = "/tmp/activefiber-constraint-bench-cache"


def scene_data(domain: str) -> dict:
    from activefiber import Scene

    if domain == "periodic":
        return Scene.from_toml(ROOT / "scenes" / "full-model-periodic.toml").to_dict()
    d = Scene.builtin("quickstart").to_dict()
    d["fiber"]["relax_steps"] = 100  # the conformation hardly changes the cost; the build is not timed
    return d


def measure(domain: str, sigma_b: float, zeta: float, steps: int):
    from activefiber import Scene, Simulation

    d = scene_data(domain)
    d["suspension"].update(sigma_b=sigma_b, zeta=zeta)
    d["output"].update(path="/tmp/activefiber-constraint-bench.h5", fields="none")
    sim = Simulation(Scene.from_dict(d), overwrite=True, cache_dir=CACHE if domain == "sphere" else False).build()
    sim.stepper.run(steps)  # warm-up: the fixed point starts from the previous u
    sim.stepper.diagnostics()  # the solve count is taken per call: drop the warm-up's
    solves = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.stepper.run(1)
        solves += sim.stepper.diagnostics().get("flow_iterations", 1)
    wall = (time.perf_counter() - t0) / steps
    sim.writer.close()
    return wall, solves / steps


def build_of(python: str) -> str:
    """The git commit of the activefiber that ``python`` imports."""
    code = "import activefiber, pathlib; print(pathlib.Path(activefiber.__file__).resolve().parents[2])"
    root = subprocess.run([python, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True).stdout.strip()


def run_one(python: str, domain: str, sigma_b: float, zeta: float, steps: int) -> tuple[float, float]:
    out = subprocess.run([python, __file__, "--one", domain, str(sigma_b), str(zeta), str(steps)],
                         capture_output=True, text=True, check=True)
    wall, solves = json.loads(out.stdout.strip().splitlines()[-1])
    return wall, solves


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--baseline", help="an interpreter whose activefiber is the build to compare with")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--one", nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        import activefiber

        activefiber.set_num_threads(1)
        domain, sb, z, steps = args.one
        print(json.dumps(measure(domain, float(sb), float(z), int(steps))))
        return
    builds = [("this", sys.executable)] + ([("baseline", args.baseline)] if args.baseline else [])
    commits = {name: build_of(py) for name, py in builds}
    rows = []
    for domain in ("periodic", "sphere"):
        for sb, z in CASES:
            if args.baseline and sb == 0.0:
                continue  # no fixed point: nothing to compare
            walls = {name: [] for name, _ in builds}
            solves = {}
            for _ in range(args.rounds):
                for name, py in builds:
                    wall, s = run_one(py, domain, sb, z, args.steps)
                    walls[name].append(wall)
                    solves[name] = s
            row = [domain, sb, z]
            for name, _ in builds:
                row += [f"{1e3 * sorted(walls[name])[len(walls[name]) // 2]:.1f}",
                        f"{solves[name]:.2f}" if sb else "1 (no fixed point)"]
            rows.append(row + [f"{os.getloadavg()[0]:.1f}"])
            print(rows[-1], flush=True)
    notes = (f"periodic: the full-model-periodic example scene (n = 32, fiber); sphere: the quickstart scene "
             f"(n = 40, box 2.8, fiber, relax_steps = 100, factors cached). One thread, {args.steps} steps after "
             f"{args.steps} warm-up steps. Solves: Stokes solves per step of the σ_b fixed point (tolerance 1e-8 on "
             "the relative change of the last update, at most 10; in the sphere each is a constrained solve). Load: "
             "the 1-minute load average after the row (other work on these 2 cores slows the wall times, not the "
             "solve counts).")
    cols = ["domain", "σ_b", "ζ"]
    for name, _ in builds:
        label = f"{name} (git {commits[name]})" if args.baseline else ""
        cols += [f"ms per step {label}".strip(), f"Stokes solves per step {label}".strip()]
    if args.baseline:
        notes += (f" 'this' is the Krylov (GMRES) fixed point, 'baseline' the relaxed iteration it replaced; both "
                  f"builds alternate row by row, {args.rounds} rounds, median wall time.")
    write("constraint_stress", header("Cost of the constraint stress σ_b and the steric term ζ", notes) + "\n"
          + table(cols + ["load"], rows))


if __name__ == "__main__":
    main()
