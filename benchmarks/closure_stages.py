"""Per-stage cost of the closure kernel and of the pointwise Q right side, on synthetic Q and on
the Q of real runs; writes results/closure_stages.md.

Runs the crates' `timing` example on the shipped table (scalar eigen-decomposition and table,
`contract` with one A field on 1 and 2 threads, best of 30 batches) and `pointwise_timing` (q_rhs
at n = 64).

Usage: python benchmarks/closure_stages.py [--runs RUN.h5 ...]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from _common import header, table, write
from closure import latest_q

from activefiber.closure import Table

ROOT = Path(__file__).resolve().parents[1]


def cargo(example: str, crate: str, args=(), env=None) -> str:
    cmd = ["cargo", "run", "--release", "-q", "-p", crate, "--example", example, "--", *args]
    return subprocess.run(cmd, cwd=ROOT, env={**os.environ, **(env or {})}, capture_output=True, text=True, check=True).stdout


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", nargs="*", default=[])
    args = ap.parse_args()
    fields = [("synthetic (random eigenvalues, 2^14 points)", None)]
    tmp = Path(tempfile.mkdtemp())
    shipped = Table.load()
    table_file = tmp / "table.bin"  # the raw layout the `timing` example reads (TABLEFILE)
    np.concatenate([[len(shipped.r_breaks), len(shipped.s_breaks), shipped.degree], shipped.r_breaks,
                    shipped.s_breaks, shipped.coeffs.ravel()]).astype("<f8").tofile(table_file)
    for r in args.runs:
        q = latest_q(r)
        path = tmp / (Path(r).stem + ".bin")
        q.astype("<f8").tofile(path)
        fields.append((f"latest checkpoint of `{Path(r).name}` ({q.shape[1]}³)", path))
    rows = []
    for name, path in fields:
        env = {"TABLEFILE": str(table_file), **({"QFILE": str(path)} if path else {})}
        out = cargo("timing", "activefiber-closure", env=env)
        one = re.search(r"scalar eigen ([\d.]+), scalar table ([\d.]+), contract ([\d.]+)", out)
        two = re.search(r"2 threads: contract ([\d.]+)", out)
        rows.append([name, float(one[1]), float(one[2]), float(one[3]), float(two[1])])
        print(rows[-1], flush=True)
    qrhs = float(re.search(r"([\d.]+) ms", cargo("pointwise_timing", "activefiber-engine", ["64", "20"]))[1])
    notes = ("ns per point; 'contract' is the whole field kernel (AVX2 lanes where available) with one A field; "
             "the scalar columns are the one-point functions. The shipped table is used (since session 5; "
             "before, a synthetic table of its size with uniform breakpoints). "
             f"q_rhs (the pointwise right side of the Q step) at n = 64 on all threads: {qrhs:.1f} ms "
             "(27 ms before the rewrite of c49c0d1, same example).")
    write("closure_stages", header("Closure kernel: cost per stage", notes) + "\n" + table(
        ["Q field", "scalar eigen", "scalar table", "contract, 1 thread", "contract, 2 threads"], rows))


if __name__ == "__main__":
    main()
