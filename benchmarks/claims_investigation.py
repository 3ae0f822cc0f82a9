"""The numbers behind docs/reproduction.md's "Where a claim fails": tests of candidate causes.

Reads finished run files and tabulates (1) for claim 6, ℓ_p over t ≤ 10 (initial value, minimum,
where, relative drop, value at t = 10) of runs that differ in `fiber.relax_steps`; (2) for
claims 5 and 7, the late observables of `activefiber reproduce`'s ladder for runs that differ in
`suspension.tangent_field`.

Usage: python benchmarks/claims_investigation.py --relaxation RUN.h5 ... --tangent RUN.h5 ...
Writes results/claims_investigation.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from _common import header, table, write


def relaxation_rows(paths):
    from activefiber import open_run, runs

    rows = []
    for p in paths:
        with open_run(p) as r:
            lp = runs.persistence_length(r)["ell_p"]
            keep = r.times <= 10
            lpk, tk = lp[keep], r.times[keep]
            k = int(np.argmin(lpk))
            rows.append([Path(p).stem, r.scene.fiber.relax_steps, f"{r.scene.suspension.beta:g}", f"{lpk[0]:.3f}",
                         f"{lpk[k]:.3f}", f"{tk[k]:g}", f"{lpk[k] / lpk[0] - 1:+.3f}", f"{np.interp(10, tk, lpk):.3f}"])
    return rows


def tangent_rows(paths):
    from activefiber import open_run
    from activefiber.reproduce import _metrics

    metrics = {k: f for k, (_, f) in _metrics().items() if k in ("s late", "s_f late", "director coherence late", "l_p late")}
    rows = []
    for p in paths:
        with open_run(p) as r:
            rows.append([Path(p).stem, r.scene.suspension.tangent_field, f"{r.scene.suspension.beta:g}",
                         r.scene.time.fiber_scheme, f"{r.scene.time.dt:.4g}"] + [f"{f(r):.3f}" for f in metrics.values()])
    return rows, list(metrics)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--relaxation", nargs="+", required=True)
    ap.add_argument("--tangent", nargs="+", required=True)
    args = ap.parse_args()
    t_rows, names = tangent_rows(args.tangent)
    notes = ("n = 48, seed 0. Claim 6: ℓ_p over t ≤ 10 (frames every 0.5 or 1); 'drop' is min/initial − 1. "
             "Claims 5 and 7: late means (t in [75, 100]) for the vector and the tensor tangent field, both with "
             "the implicit fiber scheme at the same dt, so they compare with each other only.")
    text = (header("Tests of the failed claims' candidate causes", notes) + "\n## Claim 6: relaxation length\n\n"
            + table(["run", "relax_steps", "β", "ℓ_p(0)", "min ℓ_p", "at t", "drop", "ℓ_p(10)"], relaxation_rows(args.relaxation))
            + "\n## Claims 5 and 7: tangent field\n\n"
            + table(["run", "tangent field", "β", "scheme", "dt"] + names, t_rows))
    write("claims_investigation", text)


if __name__ == "__main__":
    main()
