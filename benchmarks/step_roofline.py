"""Every phase of the periodic and the sphere step against its floor (a roofline table).

For each scene and grid size the step runs in its own process (batches of steps, the phases
from the stepper's timers, median and best over the batches). Measured in the same run, between
the scenes:

- the memory bandwidth: NumPy copies of 256 MB arrays split among the threads (read + write
  bytes per second) and sums (read bytes per second);
- the transforms' isolated speed: the engine's own forward + inverse real 3-D FFT pair
  (`cargo run --release -p activefiber-grid --example solver_timing`, median of 40 pairs, best
  of 3 runs);
- the closure kernel's isolated speed on the step's own Q (`closure.contract_fields` into a
  preallocated output, best of 5; in the step's process).

Each phase gets the bytes it must move and the flops it must do (counted from the formulas of
the code, see `PHASES`), its floor `max(bytes / bandwidth, compute floor)` and the ratio of the
measured time to the floor. The compute floor is the transforms' count times the isolated
transform, the isolated closure kernel, or the flops at the rate of a NumPy matrix product
(the machine's peak double-precision rate within a few tens of percent). Bytes are counted
twice: as the code moves them (one read or write of a field per pass that touches it) and the
minimum the data dependencies allow (inputs read once, outputs written once).

Usage: python benchmarks/step_roofline.py [--periodic 32 64] [--sphere 32 64] [--threads 2]
Writes results/step_roofline.md.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from _common import best_time, header, table, write
from step import scene_for  # the scenes of results/step.md

ROOT = Path(__file__).resolve().parents[1]
BATCHES = 7
FIELD = 8  # bytes per value


def bandwidth(threads: int) -> tuple[float, float]:
    """(copy, read) bytes per second over ``threads`` threads (NumPy releases the GIL)."""
    a, b = np.ones(1 << 25), np.empty(1 << 25)  # 256 MiB each
    pa, pb = np.array_split(a, threads), np.array_split(b, threads)
    with ThreadPoolExecutor(threads) as pool:
        copy = best_time(lambda: list(pool.map(np.copyto, pb, pa)), repeats=7)
        read = best_time(lambda: list(pool.map(np.sum, pa)), repeats=7)
    return 2 * a.nbytes / copy, a.nbytes / read


def matmul_rate() -> float:
    """Double-precision flops per second of a 1024² matrix product (NumPy's BLAS, all cores)."""
    m = np.random.default_rng(0).standard_normal((1024, 1024))
    return 2 * 1024**3 / best_time(lambda: m @ m, repeats=5)


def fft_pair(n: int, threads: int) -> float:
    """Seconds of one forward + inverse real 3-D transform of n³ in the engine (best of 3 runs
    of the median of 40 pairs)."""
    cmd = ["cargo", "run", "--quiet", "--release", "-p", "activefiber-grid", "--example", "solver_timing", "--",
           str(n), str(threads), "40"]
    runs = [float(subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()[2])
            for _ in range(3)]
    return min(runs)


def one(kind: str, n: int, threads: int, steps: int, cache: str) -> dict:
    """The step's phases per batch, and the closure kernel alone on the step's Q (in-process)."""
    import activefiber
    from activefiber import Simulation, closure

    activefiber.set_num_threads(threads)
    sim = Simulation(scene_for(kind, n, Path(tempfile.mkdtemp())), cache_dir=cache).build()
    sim.stepper.run(2)
    sim.stepper.diagnostics()
    batches = []
    for _ in range(BATCHES):
        t0 = time.perf_counter()
        sim.stepper.run(steps)
        wall = (time.perf_counter() - t0) / steps
        phases = {k: v / steps for k, v in sim.stepper.diagnostics()["timings"].items()}
        batches.append({"step": wall, **phases})
    q = np.ascontiguousarray(sim.stepper.q())
    a = np.random.default_rng(1).standard_normal(q.shape)
    out = np.empty_like(a)
    kernel = best_time(lambda: closure.contract_fields(q, a, out), repeats=5)
    info = sim.stepper.info or {}
    dims = {k: v["dim"] for k, v in info.items() if isinstance(v, dict) and "dim" in v}
    sim.close()
    return {"batches": batches, "kernel": kernel, "dims": dims}


# Work per phase: fields of n³ doubles moved ("coded": one read or write of a whole field per
# pass that touches it, as crates/engine/src/stepper.rs, qrhs.rs, domain.rs and the grid
# operators do it; "minimum": each input of the phase read once and each output written once),
# dense-factor bytes, flops per grid point counted from the formulas (a stencil difference 2, a
# product-sum 2 per term), and the real 3-D transforms the phase makes.
def phase_work(kind: str, dims: dict) -> dict:
    if kind == "periodic":
        return {
            # u: Stokes symbol on the 3 carried force spectra, 3 inverse; Q: 6 forward, the
            # Helmholtz symbol (visiting: σ_a D(k) Q̂ into the next force spectra), 6 inverse;
            # minimum: the force spectra (3) and H (6) read, u (3), Q (6), the next spectra (3) written
            # as coded: each transform's three passes (z, y, x) read and write the field, each
            # symbol pass reads and writes its spectra
            "transforms": dict(coded=15 * 6 + 2 * 3 + 2 * 6 + 2 * 3, minimum=3 + 6 + 3 + 6 + 3, transforms=15, flops=0),
            # velocity gradient u→G (3+9), advection u,Q→adv (3+6+6), A = sym G (9+6),
            # q_rhs Q,G,adv,SA→H (6+9+6+6+6); minimum: u, Q, SA read, A and H written
            "pointwise": dict(coded=12 + 15 + 15 + 33, minimum=3 + 6 + 6 + 6 + 6, flops=18 + 108 + 12 + 110),
            "closure": dict(coded=18, minimum=18, kernel=True),
        }
    ds, dh = dims.get("stokes", 0), dims.get("helmholtz", 0)
    return {
        # two constrained solves (docs/sphere.md): 36 periodic transforms, and both factors'
        # lower triangles read twice (forward and back substitution)
        "constrained": dict(coded=36 * 2, minimum=3 + 3 + 6 + 6, transforms=36, factor_bytes=8.0 * (ds * ds + dh * dh), flops=0),
        # χQ (6+6), ∇·(χQ) (6+3), scaling (3+3); velocity gradient (3+9), advection (3+6+6),
        # A = sym G + βT (9+6+6), q_rhs with T (6+9+6+6+6+6), exterior anchoring (6+6+6);
        # minimum: Q, u, T, SA read, force, A and H written
        "pointwise": dict(coded=12 + 9 + 6 + 12 + 15 + 21 + 39 + 18, minimum=6 + 3 + 6 + 6 + 3 + 6 + 6,
                          flops=30 + 18 + 108 + 24 + 130),
        "closure": dict(coded=18, minimum=18, kernel=True),
    }


def floors(w: dict, size: int, m: dict) -> tuple[float, float, float]:
    """(traffic floor, compute floor, floor) in seconds of one phase's work ``w`` at the
    machine's measured rates ``m``."""
    traffic = w["minimum"] * size * FIELD / m["copy"] + w.get("factor_bytes", 0.0) / m["read"]
    if w.get("kernel"):
        compute = m["kernel"]
    else:
        compute = w.get("transforms", 0) * m["transform"] + w["flops"] * size / m["peak"]
    if "factor_bytes" in w:  # the substitutions stream the factors between the transforms
        return traffic, compute, compute + w["factor_bytes"] / m["read"]
    return traffic, compute, max(traffic, compute)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periodic", type=int, nargs="*", default=[32, 64])
    ap.add_argument("--sphere", type=int, nargs="*", default=[32, 64])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--one", nargs=5, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:  # the child process of one scene: kind, n, threads, steps, cache
        print(json.dumps(one(args.one[0], *map(int, args.one[1:4]), args.one[4])))
        return
    cache = tempfile.mkdtemp(prefix="afcache-roofline-")
    peak = matmul_rate()
    loads, rows, fft_rows = [os.getloadavg()[0]], [], []
    copy_bw, read_bw = bandwidth(args.threads)
    for kind, sizes in (("periodic", args.periodic), ("sphere", args.sphere)):
        for n in sizes:
            out = subprocess.run([sys.executable, __file__, "--one", kind, str(n), str(args.threads), str(args.steps), cache],
                                 capture_output=True, text=True)
            if out.returncode != 0:
                print(out.stderr, file=sys.stderr)
                continue
            r = json.loads(out.stdout.strip().splitlines()[-1])
            # the machine state just after the scene: bandwidth and transforms again
            cb, rb = bandwidth(args.threads)
            copy_bw, read_bw = max(copy_bw, cb), max(read_bw, rb)
            pair = fft_pair(n, args.threads)
            loads.append(os.getloadavg()[0])
            batches = r["batches"]
            med = {k: float(np.median([b.get(k, 0.0) for b in batches])) for k in batches[0]}
            best = {k: min(b.get(k, 0.0) for b in batches) for k in batches[0]}
            rates = dict(copy=copy_bw, read=read_bw, peak=peak, transform=pair / 2, kernel=r["kernel"])
            rows.append([kind, n, "step", f"{1e3 * med['step']:.1f}", f"{1e3 * best['step']:.1f}", "", "", "", "", "", ""])
            size, accounted = n**3, 0.0
            for phase, w in phase_work(kind, r["dims"]).items():
                traffic, compute, floor = floors(w, size, rates)
                accounted += med.get(phase, 0.0)
                extra = w.get("factor_bytes", 0.0)
                rows.append([kind, n, phase, f"{1e3 * med.get(phase, 0.0):.1f}", f"{1e3 * best.get(phase, 0.0):.1f}",
                             f"{(w['coded'] * size * FIELD + extra) / 1e6:.0f}", f"{(w['minimum'] * size * FIELD + extra) / 1e6:.0f}",
                             "kernel" if w.get("kernel") else f"{w['flops'] * size / 1e6:.0f}" + (f" + {w['transforms']} FFT" if w.get("transforms") else ""),
                             f"{1e3 * traffic:.1f}", f"{1e3 * compute:.1f}", f"{best.get(phase, 0.0) / floor:.2f}"])
                if w.get("transforms"):
                    fft_rows.append([kind, n, phase, w["transforms"], f"{1e3 * pair / 2:.2f}", f"{1e3 * w['transforms'] * pair / 2:.1f}",
                                     f"{1e3 * best.get(phase, 0.0):.1f}", f"{best.get(phase, 0.0) / (w['transforms'] * pair / 2):.2f}"])
            rest = med["step"] - accounted
            rows.append([kind, n, "rest (fiber, spreading, untimed)", f"{1e3 * rest:.1f}", "", "", "", "", "", "", ""])
            print(rows[-5:], file=sys.stderr, flush=True)
    notes = (
        f"**The machine is shared and was loaded (1-minute load average {min(loads):.1f}–{max(loads):.1f} during the "
        f"run on 2 cores): a rerun on a quiet machine is due.** {args.threads} threads. Scenes: the `periodic-suspension` "
        "scene (box 2π, no fiber, σ_b = 0) and the paper's sphere scene (β = 0.2, fiber), as `step.py` builds "
        f"them. Step and phases: the stepper's timers, {BATCHES} batches of "
        f"{args.steps} steps, median and best batch. Measured in the same run: copy bandwidth {copy_bw / 1e9:.1f} GB/s "
        f"(read + written bytes), read bandwidth {read_bw / 1e9:.1f} GB/s (both the best over the run), matrix-product "
        f"rate {peak / 1e9:.1f} GFlop/s, the engine's isolated transform (half a forward + inverse pair, best of 3 runs). "
        "Bytes: as coded / the minimum the phase's inputs and outputs need (fields of n³ doubles; the "
        "constrained phase adds both dense factors' lower triangles, read twice). Traffic floor: minimum bytes / "
        "copy bandwidth (read bandwidth for the constrained factors). Compute floor: transforms × the isolated "
        "transform (plus the substitutions' flops at the matrix-product rate), the closure kernel alone on the "
        "step's Q (random A, best of 5), or the counted flops at the matrix-product rate. Ratio: the best batch's "
        "phase over max(traffic, compute) (for the constrained phase: transforms + factor traffic, which do not "
        "overlap). 'rest': the step minus the phases listed (fiber, spreading, checks).")
    text = header("The step's phases against their floors (roofline)", notes) + "\n" + table(
        ["scene", "n", "phase", "median ms", "best ms", "MB as coded", "MB minimum", "MFlop", "traffic floor ms",
         "compute floor ms", "best / floor"], rows)
    text += "\n## The transforms: isolated against in the step\n\n" + table(
        ["scene", "n", "phase", "transforms", "isolated ms each", "isolated × count ms", "phase best ms", "phase / isolated"], fft_rows)
    write("step_roofline", text)


if __name__ == "__main__":
    main()
