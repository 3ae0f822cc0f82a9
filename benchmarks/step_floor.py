"""The sphere step's constrained solves against their floor: the transforms they contain and
the bytes of the factors they stream.

A step of the paper's sphere scene makes one constrained Stokes solve and one constrained
Helmholtz solve (six Q components sharing one factor pass). Each constrained solve is two
periodic solves of its kind, a spread, an interpolation and a forward and back substitution
with its dense Cholesky factor (docs/sphere.md). This script measures, on the same machine and
thread count, back to back:

- the step's phases (the stepper's timers, best of 5 batches),
- one periodic Stokes solve (6 transforms) and one periodic 6-field Helmholtz solve (12),
- one constrained Stokes and one constrained Helmholtz solve (``SphereDomain``),
- the machine's read bandwidth (NumPy sums of a 1 GB array, one half per thread),

and reports the floor of the constrained phase: its 36 transforms at the isolated periodic
solves' speed plus the factors' bytes (each substitution pass reads the lower triangle,
``dim²/2`` doubles, twice per solve) at the measured bandwidth.

Usage: python benchmarks/step_floor.py [--n 32 48 64] [--threads 2] [--steps 10]
Writes results/step_floor.md.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from _common import best_time as best, header, table, write


def read_bandwidth(threads: int) -> float:
    """Bytes per second of summing a 1 GB array split among ``threads`` Python threads (NumPy
    releases the GIL in its reductions)."""
    a = np.ones(1 << 27)  # 1 GiB
    parts = np.array_split(a, threads)
    with ThreadPoolExecutor(threads) as pool:
        t = best(lambda: list(pool.map(np.sum, parts)), repeats=5)
    return a.nbytes / t


def measure(n: int, steps: int):
    from activefiber import Scene, Simulation
    from activefiber.grid import PeriodicGrid, SphereDomain

    d = Scene.builtin("paper-beta0.2").to_dict()
    length = 2.4 if n >= 48 else 2.8
    d["domain"].update(n=n, length=length)
    d["fiber"]["relax_steps"] = 100
    d["time"].update(steps=10**6, t_end=0.0, dt=0.9 * 50 * (length / n) ** 2 / 10)
    d["output"].update(path="/tmp/activefiber-step-floor.h5", fields="none", every=10**6, checkpoint_every=10**6)
    scene = Scene.from_dict(d)
    sim = Simulation(scene, overwrite=True).build()
    info = sim.stepper.info
    sim.stepper.run(3)
    sim.stepper.diagnostics()
    batches = []
    for _ in range(5):
        t0 = time.perf_counter()
        sim.stepper.run(steps)
        wall = (time.perf_counter() - t0) / steps
        timings = sim.stepper.diagnostics()["timings"]
        batches.append((wall, timings["constrained"] / steps))
    sim.writer.close()
    step, constrained = min(batches)
    grid = PeriodicGrid(n, length)
    rng = np.random.default_rng(0)
    f3, g6 = rng.standard_normal((3, n, n, n)), rng.standard_normal((6, n, n, n))
    kappa = scene.suspension.D_T * scene.time.dt
    periodic_stokes = best(lambda: grid.solve_stokes(f3, check_finite=False))
    periodic_helmholtz = best(lambda: grid.solve_helmholtz(g6, kappa, check_finite=False))
    dom = SphereDomain(grid, radius=1.0, marker_spacing=scene.domain.marker_spacing, kernel=scene.domain.kernel,
                       inset=scene.domain.marker_inset, cache_dir=sim.cache_dir)
    dom.prepare([kappa])
    nb = len(dom.markers)
    sphere_stokes = best(lambda: dom.solve_stokes(f3, check_finite=False))
    sphere_helmholtz = best(lambda: dom.solve_helmholtz(g6, kappa, np.zeros((nb, 6)), check_finite=False))
    factor_bytes = 8.0 * (info["stokes"]["dim"] ** 2 + info["helmholtz"]["dim"] ** 2)  # 2 passes of dim²/2
    return dict(step=step, constrained=constrained, ps=periodic_stokes, ph=periodic_helmholtz, ss=sphere_stokes,
                sh=sphere_helmholtz, bytes=factor_bytes, dims=(info["stokes"]["dim"], info["helmholtz"]["dim"]))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, nargs="+", default=[32, 48, 64])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=10)
    args = ap.parse_args()
    import activefiber

    activefiber.set_num_threads(args.threads)
    bandwidth = read_bandwidth(args.threads)
    rows = []
    for n in args.n:
        m = measure(n, args.steps)
        transforms = 2 * m["ps"] + 2 * m["ph"]  # the periodic solves inside the two constrained ones
        traffic = m["bytes"] / bandwidth
        floor = transforms + traffic
        rows.append([n, f"{m['dims'][0]}, {m['dims'][1]}", f"{1e3 * m['step']:.1f}", f"{1e3 * m['constrained']:.1f}",
                     f"{1e3 * (m['ss'] + m['sh']):.1f}", f"{1e3 * transforms:.1f}", f"{m['bytes'] / 1e6:.0f}",
                     f"{1e3 * traffic:.1f}", f"{1e3 * floor:.1f}", f"{m['constrained'] / floor:.2f}"])
        print(rows[-1], flush=True)
    import os

    notes = (f"The paper's sphere scene (β = 0.2; box 2.8 at n = 32, 2.4 above), {args.threads} threads, dt at 0.9 of "
             f"the explicit limit. Read bandwidth measured in the same run: {bandwidth / 1e9:.1f} GB/s "
             f"({args.threads} threads summing halves of a 1 GiB array). Step and constrained: the stepper's wall "
             "time per step and its constrained phase (best of 5 batches). Isolated: one constrained Stokes plus "
             "one constrained 6-field Helmholtz solve through SphereDomain (best of 5). Transforms: twice the "
             "isolated periodic Stokes solve plus twice the periodic 6-field Helmholtz solve (36 transforms). "
             "Factor bytes: both factors' lower triangles read twice (forward and back substitution). Floor = "
             f"transforms + bytes / bandwidth. Load average at the end: {os.getloadavg()[0]:.1f}.")
    write("step_floor", header("The sphere step's constrained solves against their floor", notes) + "\n" + table(
        ["n", "factor dims (Stokes, Helmholtz)", "step ms", "constrained ms", "isolated solves ms", "transforms ms",
         "factor MB read", "traffic floor ms", "floor ms", "constrained / floor"], rows))


if __name__ == "__main__":
    main()
