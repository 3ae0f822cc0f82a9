"""Cost of the full suspension model's stresses: the σ_b fixed point and the ζ steric term.

Runs the `full-model-periodic` example scene (n = 32, periodic, with a fiber) and the built-in
`quickstart` scene (n = 40, sphere, with a fiber; its factors cached under /tmp and formed before
the timing) on one thread with σ_b and ζ switched on and off, for 20 steps after 20 warm-up
steps, and reports the wall time per step, the Stokes solves per step of the constraint stress's
fixed point (the stepper's `flow_iterations` diagnostic; docs/model.md §2.5) and the 1-minute
load average after each row (the machine is shared).

Usage: python benchmarks/constraint_stress.py [--steps 20]
Writes results/constraint_stress.md.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from _common import header, table, write

ROOT = Path(__file__).resolve().parent.parent
CASES = [(0.0, 0.0), (0.0, 0.5), (0.1421, 0.5), (1.0, 0.5)]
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


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20)
    args = ap.parse_args()
    import activefiber

    activefiber.set_num_threads(1)
    rows = []
    for domain in ("periodic", "sphere"):
        for sb, z in CASES:
            wall, solves = measure(domain, sb, z, args.steps)
            rows.append([domain, sb, z, f"{1e3 * wall:.1f}", f"{solves:.1f}" if sb else "1 (no fixed point)",
                         f"{os.getloadavg()[0]:.1f}"])
            print(rows[-1], flush=True)
    notes = (f"periodic: the full-model-periodic example scene (n = 32, fiber); sphere: the quickstart scene "
             f"(n = 40, box 2.8, fiber, relax_steps = 100, factors cached). One thread, {args.steps} steps after "
             f"{args.steps} warm-up steps. Solves: Stokes solves per step of the σ_b fixed point (relaxed, tolerance "
             "1e-8, at most 10; in the sphere each is a constrained solve). Load: the 1-minute load average after "
             "the row (another engineer compiles on these 2 cores: a load above 1 slows the row).")
    write("constraint_stress", header("Cost of the constraint stress σ_b and the steric term ζ", notes) + "\n"
          + table(["domain", "σ_b", "ζ", "ms per step", "Stokes solves per step", "load"], rows))


if __name__ == "__main__":
    main()
