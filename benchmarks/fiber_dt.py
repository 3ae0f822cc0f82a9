"""Stability of the coupled step against dt: the paper's sphere scene at n = 48 and 64.

Runs the scene (β = 0.2, φ = 0.15, fiber relaxed 200 steps) for `--steps` steps at several
dt, given in units of h²/K, with each fiber scheme, and reports whether the run stays finite and
the fiber's largest stretch. This is the measurement behind the stretching constants 50
(`activefiber_fiber::BKP6_STRETCH`, explicit) and 400 (`IMPLICIT_STRETCH`). Writes
results/fiber_dt.md.

Usage: python benchmarks/fiber_dt.py [--steps 40]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from _common import header, table, write

CASES = [("explicit", 48, 45.0), ("explicit", 48, 72.0), ("explicit", 64, 53.0), ("explicit", 64, 71.0),
         ("implicit", 48, 600.0), ("implicit", 48, 1000.0), ("implicit", 64, 500.0), ("implicit", 64, 800.0)]


def run(scheme: str, n: int, c: float, steps: int):
    import activefiber
    from activefiber import Scene, Simulation

    d = Scene.builtin("paper-beta0.2").to_dict()
    length = max(2.4, round(2.0 / (1 - 8.0 / n) + 0.01, 2))
    d["domain"].update(n=n, length=length)
    h = length / n
    d["time"].update(dt=c * h**2 / d["fiber"]["K"], steps=10**6, t_end=0.0, allow_unstable_dt=True, fiber_scheme=scheme)
    d["fiber"]["relax_steps"] = 200
    tmp = Path(tempfile.mkdtemp())
    d["output"].update(path=str(tmp / "x.h5"), every=10**6, checkpoint_every=10**6, fields="none")
    sim = Simulation(Scene.from_dict(d), cache_dir=str(Path.home() / ".cache" / "activefiber")).build()
    worst = 0.0
    for k in range(steps):
        try:
            sim.stepper.run(1)
            worst = max(worst, sim.stepper.diagnostics()["stretch_max"])
        except activefiber.errors.NumericalError:
            return "blew up", k + 1, worst
    return "finite", steps, worst


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=40)
    args = ap.parse_args()
    rows = []
    for scheme, n, c in CASES:
        state, k, worst = run(scheme, n, c, args.steps)
        rows.append([scheme, n, c, state, k, worst])
        print(rows[-1], flush=True)
    notes = ("The paper's sphere scene (β = 0.2), dt = C h²/K. 'blew up': the run stopped with a non-finite or "
             "unbounded field at that step; otherwise the largest fiber stretch over the run (explicit: it grows "
             "from about 0.03 to order 1 within 10-20 steps before a blow-up; implicit: Q leaves its feasible set "
             "first, then the fiber follows). At n = 40 the explicit scheme was stable at C = 82 and blew up at 102.")
    write("fiber_dt", header("Fiber time-step threshold of the coupled step", notes) + "\n"
          + table(["scheme", "n", "C = dt K / h²", "run", "steps", "max stretch"], rows))


if __name__ == "__main__":
    main()
