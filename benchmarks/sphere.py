"""Spherical confinement benchmark: accuracy, conditioning, slip, formation cost and solve time
of the constrained Stokes and Helmholtz solves (docs/model.md §2.6, docs/sphere.md).

Run: ``python benchmarks/sphere.py [--n 32 48 64] [--part inset spacing timing]``. Each
measured row is appended to ``benchmarks/results/sphere_runs.jsonl`` (so the heavy n = 64 rows
run once, e.g. in the background) and the table ``benchmarks/results/sphere.md`` is rebuilt
from every row recorded so far (the latest row of each configuration wins).

Problems (``tests/sphere_cases.py``): the no-slip rotating flow ``u = (1 - r²) ω × x`` and
the Dirichlet problem ``(I - 0.01Δ)φ = g`` with ``φ = eˣ cos y + z²``; errors are the max over
nodes with ``r < 0.8`` relative to the max of the exact solution there. Slip is the largest
velocity interpolated at the midpoints between neighbouring markers, relative to ``max |u|``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))  # the analytic cases
from _common import RESULTS, header, table, write  # noqa: E402

import activefiber  # noqa: E402
import sphere_cases as cases  # noqa: E402
from activefiber import _engine  # noqa: E402
from activefiber.grid import DEFAULT_MARKER_INSET_H, PeriodicGrid, SphereDomain  # noqa: E402

BOXES = {32: 2.8, 48: 2.4, 64: 2.4}
KAPPA = 0.01
INSETS = {32: [-1.2, -0.9, -0.6, -0.45, -0.3, 0.0, 0.3, 0.6, 0.9, 1.2], 48: [-0.9, -0.6, -0.45, -0.3, 0.0, 0.3, 0.6, 0.9, 1.2], 64: [-0.45, 0.0, 0.6]}
DEFAULT_INSET = DEFAULT_MARKER_INSET_H
SPACINGS = [1.25, 1.5, 1.75, 2.0, 2.5]
RUNS = RESULTS / "sphere_runs.jsonl"
ROOT = Path(__file__).resolve().parent.parent


def measure(n: int, spacing_h: float, inset: float, solves: int = 3) -> dict:
    grid = PeriodicGrid(n, BOXES[n])
    dom = SphereDomain(grid, marker_spacing=spacing_h, inset=inset)
    dom.prepare(kappas=[KAPPA])
    info = dom.info
    st, hm = info["stokes"], info["helmholtz"][KAPPA]
    f, exact, inside = cases.rotating_flow(grid)
    times = []
    for _ in range(solves):
        t0 = time.perf_counter()
        u, _q = dom.solve_stokes(f)
        times.append(time.perf_counter() - t0)
    umax = np.abs(exact).max()
    at = grid.interpolate(u, dom.markers, kind="faces")
    between = grid.interpolate(u, cases.between_markers(dom.markers), kind="faces")
    g, b, hexact, hinside = cases.helmholtz(grid, KAPPA, dom.markers)
    t0 = time.perf_counter()
    phi = dom.solve_helmholtz(g, KAPPA, b)
    th = time.perf_counter() - t0
    return {
        "n": n, "length": BOXES[n], "spacing_h": spacing_h, "inset_h": inset, "nb": info["nb"],
        "cond_stokes": st["condition"], "cond_helmholtz": hm["condition"],
        "err_stokes": cases.relative_error(u, exact, inside),
        "err_helmholtz": cases.relative_error(phi, hexact, hinside),
        "slip_markers": float(np.abs(at).max() / umax), "slip_between": float(np.abs(between).max() / umax),
        "form_stokes_s": st["seconds"], "form_helmholtz_s": hm["seconds"],
        "bytes": st["bytes"] + hm["bytes"], "solve_stokes_s": min(times), "solve_helmholtz_2fields_s": th,
        "threads": _engine.get_num_threads(),
    }


def timing(n: int, spacing_h: float = 1.5, markers: int = 60) -> dict:
    """Per-column formation cost, baseline against spectral, and the triangular solves against
    a dense mat-vec (the explicit-inverse option), from the Rust example ``sphere_timing``."""
    exe = ROOT / "target" / "release" / "examples" / "sphere_timing"
    if not exe.exists():
        subprocess.run(["cargo", "build", "--release", "-p", "activefiber-sphere", "--example", "sphere_timing"], cwd=ROOT, check=True)
    out = subprocess.run([str(exe), "formation", str(n), str(BOXES[n]), str(spacing_h), str(markers)], capture_output=True, text=True, check=True).stdout
    rows = [json.loads(line) for line in out.splitlines()]
    nb = rows[0]["nb"]
    res = {"n": n, "spacing_h": spacing_h, "nb": nb, "kind": "timing"}
    for r in rows:
        res[f"{r['op']}_{r['method']}_col_s"] = r["seconds_per_column"]
    dim = 3 * nb
    out = subprocess.run([str(exe), "solve", str(dim)], capture_output=True, text=True, check=True).stdout
    s = json.loads(out)
    res.update({"dim": dim, "triangular_pair_s": s["triangular_pair"], "dense_matvec_s": s["dense_matvec"]})
    return res


def record(row: dict) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    with RUNS.open("a") as fh:
        fh.write(json.dumps(row) + "\n")
    print(row, flush=True)


def load() -> list[dict]:
    if not RUNS.exists():
        return []
    latest = {}
    for line in RUNS.read_text().splitlines():
        r = json.loads(line)
        key = (r.get("kind", "run"), r["n"], r["spacing_h"], r.get("inset_h"))
        latest[key] = r
    return list(latest.values())


def report() -> str:
    rows = load()
    runs = sorted((r for r in rows if r.get("kind", "run") == "run"), key=lambda r: (r["n"], r["spacing_h"], r["inset_h"]))
    tim = sorted((r for r in rows if r.get("kind") == "timing"), key=lambda r: r["n"])
    notes = (f"Kernel bkp6, κ = {KAPPA}, boxes {BOXES} (n: side). Errors: max over r < 0.8, relative to "
             "the max exact value there; plain IB is first order near the wall, with a large constant. "
             "Slip: max |u| at the markers / between neighbouring markers, relative to max |u exact|. "
             "cond: 1-norm estimate (Hager). Formation = forming M (closed-form point spectra, inverse FFTs "
             "only) + Cholesky; bytes: both factors. Solve: one constrained Stokes solve (best of 3). "
             f"Threads: {sorted({r['threads'] for r in runs}) if runs else '?'}. The machine is shared: wall times "
             "(formation, solve) were taken at load averages of 3-8 on 2 cores (load at writing: "
             f"{os.getloadavg()[0]:.1f}), so they are upper bounds; the per-column baseline and spectral "
             "times below are measured back to back.")
    text = header("Spherical confinement", notes) + "\n"
    cols = ["n", "h", "spacing/h", "inset/h", "Nb", "cond M_S", "cond M_H", "err Stokes", "err Helmholtz",
            "slip markers", "slip between", "form S [s]", "form H [s]", "factors [MB]", "solve S [s]"]

    def line(r):
        return [r["n"], r["length"] / r["n"], r["spacing_h"], r["inset_h"], r["nb"], r["cond_stokes"], r["cond_helmholtz"],
                r["err_stokes"], r["err_helmholtz"], r["slip_markers"], r["slip_between"], r["form_stokes_s"],
                r["form_helmholtz_s"], r["bytes"] / 1e6, r["solve_stokes_s"]]

    text += "\n## Marker inset (spacing 1.5h): markers on radius 1 - inset·h\n\n"
    text += table(cols, [line(r) for r in runs if r["spacing_h"] == 1.5])
    text += f"\n## Marker spacing (default inset {DEFAULT_INSET})\n\n"
    text += table(cols, [line(r) for r in runs if r["inset_h"] == DEFAULT_INSET])
    order_rows = []
    for sp, inset in sorted({(r["spacing_h"], r["inset_h"]) for r in runs if r["inset_h"] in (0.0, DEFAULT_INSET)}):
        sel = sorted((r for r in runs if r["spacing_h"] == sp and r["inset_h"] == inset), key=lambda r: r["n"])
        if len(sel) >= 2:
            h = [r["length"] / r["n"] for r in sel]
            order_rows.append([sp, inset, " → ".join(str(r["n"]) for r in sel),
                               cases.observed_order(h, [r["err_stokes"] for r in sel]),
                               cases.observed_order(h, [r["err_helmholtz"] for r in sel])])
    if order_rows:
        text += "\n## Observed order of the interior errors (least-squares slope in h)\n\n"
        text += table(["spacing/h", "inset/h", "n", "order Stokes", "order Helmholtz"], order_rows)
    if tim:
        text += ("\n## Formation per column and solve kernels (baseline measured in the same run)\n\n"
                 "Per-column seconds on the first 60 markers (the cost of a column does not depend on Nb); "
                 "\"whole\" = per column × number of columns. Triangular pair: forward and back substitution "
                 "with the 3Nb Cholesky factor; dense mat-vec: the same-size product an explicit inverse would need.\n\n")
        trows = []
        for r in tim:
            dim = 3 * r["nb"]
            trows.append([r["n"], r["nb"], r["stokes_solves_col_s"], r["stokes_spectral_col_s"],
                          r["stokes_solves_col_s"] * dim, r["stokes_spectral_col_s"] * dim,
                          r["helmholtz_solves_col_s"] * r["nb"], r["helmholtz_spectral_col_s"] * r["nb"],
                          r["triangular_pair_s"], r["dense_matvec_s"]])
        text += table(["n", "Nb", "S baseline [s/col]", "S spectral [s/col]", "S baseline whole [s]", "S spectral whole [s]",
                       "H baseline whole [s]", "H spectral whole [s]", "triangular pair [s]", "dense mat-vec [s]"], trows)
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, nargs="*", default=[32, 48, 64])
    ap.add_argument("--part", nargs="*", default=["inset", "spacing", "timing"])
    ap.add_argument("--spacings", type=float, nargs="*", default=SPACINGS)
    args = ap.parse_args()
    for n in args.n:
        if "timing" in args.part:
            record(timing(n))
        if "inset" in args.part:
            for inset in INSETS[n]:
                record(measure(n, 1.5, inset))
        if "spacing" in args.part:
            for sp in args.spacings:
                if sp != 1.5 or "inset" not in args.part:
                    record(measure(n, sp, DEFAULT_INSET))
        write("sphere", report())
    if not args.n:
        write("sphere", report())


if __name__ == "__main__":
    main()
