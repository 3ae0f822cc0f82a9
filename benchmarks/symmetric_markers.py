"""The reflection-symmetric marker set against the Fibonacci lattice, side by side in one run:
accuracy on the analytic cases, and the cost of the factors and of the constrained solves
(docs/sphere.md, "Symmetric markers and block factors").

Run: ``python benchmarks/symmetric_markers.py accuracy [--n 24 32 48]`` or
``python benchmarks/symmetric_markers.py cost [--n 32 48 64] [--repeats 7]``; each part writes its
table, ``benchmarks/results/symmetric_markers_{accuracy,cost}.md``.

Accuracy (``tests/sphere_cases.py``, the default spacing 1.75h and inset -0.45): the no-slip
rotating flow and ``(I - 0.01Δ)φ = g``, errors at nodes with ``r < 0.8`` relative to the exact
solution's max there; slip is the velocity at the midpoints between neighbouring markers relative
to ``max |u|``. Cost (the Rust example ``sphere_timing sets``): both factors (Stokes and one
Helmholtz κ) formed from scratch per set, then the constrained solves a step asks for (one Stokes
solve and one six-field Helmholtz solve) timed with the two sets interleaved, ``--repeats`` rounds;
the table gives the median and the range.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))  # the analytic cases
from _common import header, table, write  # noqa: E402

import sphere_cases as cases  # noqa: E402

BOXES = {24: 3.6, 32: 2.8, 48: 2.4, 64: 2.4, 96: 2.4, 128: 2.4}
KAPPA = 0.01
SETS = ("fibonacci", "symmetric")
ROOT = Path(__file__).resolve().parent.parent


def spacing_stats(points: np.ndarray) -> tuple[float, float]:
    """Mean and smallest nearest-neighbour distance."""
    from scipy.spatial import cKDTree

    d, _ = cKDTree(points).query(points, k=2)
    return float(d[:, 1].mean()), float(d[:, 1].min())


def accuracy(n: int, markers: str) -> list:
    from activefiber.grid import PeriodicGrid, SphereDomain

    grid = PeriodicGrid(n, BOXES[n])
    dom = SphereDomain(grid, markers=markers)
    dom.prepare(kappas=[KAPPA])
    info = dom.info
    f, exact, inside = cases.rotating_flow(grid)
    u, _q = dom.solve_stokes(f)
    umax = np.abs(exact).max()
    between = grid.interpolate(u, cases.between_markers(dom.markers), kind="faces")
    g, b, hexact, hinside = cases.helmholtz(grid, KAPPA, dom.markers)
    phi = dom.solve_helmholtz(g, KAPPA, b)
    mean, least = spacing_stats(dom.markers)
    return [n, markers, info["nb"], mean / grid.h, least / grid.h,
            100 * cases.relative_error(u, exact, inside), 100 * cases.relative_error(phi, hexact, hinside),
            float(np.abs(between).max() / umax), info["stokes"]["condition"], info["helmholtz"][KAPPA]["condition"]]


def cost(ns: list[int], repeats: int) -> str:
    """Factor bytes, formation and interleaved solve times from the Rust example
    ``sphere_timing sets`` (release build), one process per n."""
    exe = ROOT / "target" / "release" / "examples" / "sphere_timing"
    subprocess.run(["cargo", "build", "--release", "-p", "activefiber-sphere", "--example", "sphere_timing"], cwd=ROOT, check=True)
    rows, threads = [], os.environ.get("RAYON_NUM_THREADS") or str(os.cpu_count())
    load_before = os.getloadavg()
    for n in ns:
        out = subprocess.run([str(exe), "sets", str(n), str(BOXES[n]), str(repeats)], capture_output=True, text=True, check=True).stdout
        found = {r["markers"]: r for r in map(json.loads, out.splitlines())}
        base = float(np.median(found["fibonacci"]["solve_s"]))
        for markers in SETS:
            r = found[markers]
            t = sorted(r["solve_s"])
            med = float(np.median(t))
            rows.append([n, markers, r["nb"], r["bytes"] / 1e6, r["bytes"] / found["fibonacci"]["bytes"], r["form_stokes_s"],
                         r["form_helmholtz_s"], 1e3 * med, f"{1e3 * t[0]:.1f}–{1e3 * t[-1]:.1f}", med / base])
        print(table(COST_COLUMNS, rows[-2:]), flush=True)
    load = os.getloadavg()
    notes = (f"Threads: {threads}; load average {load_before[0]:.1f} at the start, {load[0]:.1f} / {load[1]:.1f} / "
             f"{load[2]:.1f} (1, 5, 15 min) at the end. Factors: Stokes and one Helmholtz (κ = {KAPPA}) at the "
             "default spacing 1.75h and inset -0.45, formed from scratch (no cache), Fibonacci first; formation "
             "seconds include the Cholesky factorization. Solves: one constrained Stokes solve plus one six-field "
             f"Helmholtz solve, the two marker sets interleaved in each of {repeats} rounds; ratio = median "
             "against the Fibonacci median of the same n.")
    return header("Symmetric markers against the Fibonacci lattice: cost", notes) + "\n" + table(COST_COLUMNS, rows)


COST_COLUMNS = ["n", "markers", "Nb", "factors [MB]", "bytes ratio", "form Stokes [s]", "form Helmholtz [s]",
                "solves [ms] (median)", "range [ms]", "time ratio"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("part", choices=("accuracy", "cost"))
    ap.add_argument("--n", type=int, nargs="+")
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    if args.part == "accuracy":
        rows = []
        for n in args.n or [24, 32, 48]:
            for m in SETS:
                rows.append(accuracy(n, m))
                print(rows[-1], flush=True)
        from activefiber import _engine

        notes = (f"Threads: {_engine.get_num_threads()}. Default spacing 1.75h, inset -0.45; box side "
                 + ", ".join(f"{BOXES[n]} at n = {n}" for n in sorted({r[0] for r in rows}))
                 + ". Errors in % of the exact max at r < 0.8.")
        cols = ["n", "markers", "Nb", "mean spacing [h]", "least spacing [h]", "Stokes error [%]",
                "Helmholtz error [%]", "slip between markers", "cond Stokes", "cond Helmholtz"]
        text = header("Symmetric markers against the Fibonacci lattice: accuracy", notes) + "\n" + table(cols, rows)
    else:
        text = cost(args.n or [32, 48, 64], args.repeats)
    print(text)
    write(f"symmetric_markers_{args.part}", text)


if __name__ == "__main__":
    main()
