"""A summary of finished run files: how long they stepped, how far their fibers stretched, and
for runs with several fibers each fiber's statistics and how close the fibers came.

Usage: python benchmarks/run_summary.py NAME RUN.h5 [RUN.h5 ...] [--wall-log FILE]
Writes results/NAME.md. ``--wall-log``: a file with a line "wall N s" (the whole command's
wall time, setup included, as the long-run scripts record it).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
from _common import header, table, write


def stretch_and_time(run) -> list:
    worst = np.nanmax(np.maximum(run.diagnostic("stretch_max"), -run.diagnostic("stretch_min")))
    stepping = np.nansum(run.diagnostic("seconds_per_step") * np.r_[0, np.diff(run.steps)])
    return [run.path.stem, run.frames, f"{run.times[-1]:g}", f"{worst:.3f}", f"{stepping:.0f}"]


def fibers(run) -> str:
    """Per-fiber ℓ_p (late mean over t >= 0.75 t_end), centre-of-mass radius, and the closest
    points of two different fibers (in units of Δs) at the first, middle and last frame."""
    from scipy.spatial import cKDTree

    from activefiber import analysis as an, runs

    o = run.fiber_offsets
    late = run.times >= 0.75 * run.times[-1]
    lp = runs.persistence_length(run)
    ds = run.scene.fiber.ds_over_h * run.scene.domain.h
    rows = []
    for c in range(len(o) - 1):
        x = run.fiber[:, o[c]:o[c + 1]]
        rows.append([c, o[c + 1] - o[c], f"{lp['ell_p_per_fiber'][late, c].mean():.3f}",
                     f"{np.linalg.norm(x[0].mean(axis=0)):.2f}", f"{np.linalg.norm(x[-1].mean(axis=0)):.2f}"])
    rows.append(["all", o[-1], f"{lp['ell_p'][late].mean():.3f}", "-", "-"])
    closest = []
    for f in sorted({0, run.frames // 2, run.frames - 1}):
        parts = an.split_fibers(run.fiber[f], o)
        d = min(cKDTree(a).query(b)[0].min() for i, a in enumerate(parts) for b in parts[i + 1:])
        closest.append(f"t = {run.times[f]:g}: {d / ds:.2f} Δs")
    return (f"\n### {run.path.stem}: {len(o) - 1} fibers\n\n"
            + table(["fiber", "points", "ℓ_p late", "centre radius first", "centre radius last"], rows)
            + "\nClosest points of two different fibers: " + "; ".join(closest) + ".\n")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("name")
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--wall-log")
    args = ap.parse_args()
    from activefiber.output import open_run

    rows, extra = [], []
    for p in args.runs:
        with open_run(p) as run:
            if run.fiber is None:
                continue
            rows.append(stretch_and_time(run))
            if len(run.fiber_offsets) > 2:
                extra.append(fibers(run))
    notes = ("max abs(stretch): the largest abs(|X_s| - 1) over all segments and frames. Stepping: the sum of the "
             "run's seconds per step (setup, relaxation and output excluded).")
    if args.wall_log:
        walls = re.findall(r"wall (\d+) s", Path(args.wall_log).read_text())
        notes += f" The whole command, setup included: {walls[-1]} s." if walls else ""
    write(args.name, header(f"Run summary: {args.name}", notes) + "\n"
          + table(["run", "frames", "t end", "max abs(stretch)", "stepping (s)"], rows) + "".join(extra))


if __name__ == "__main__":
    main()
