"""Numbers quoted in docs/reproduction.md, from the run files of docs/reproduction/*.toml.

Usage: python docs/reproduction/summary.py runs/paper-beta0.h5 ... runs/tracers.h5
Prints markdown tables: per run the grid, fiber, time span and wall time; early and late means of
s, s_f, ℓ_p and mean |X|; C(r) of the fiber and the tracers at matching lags.
"""

import sys

import numpy as np

from activefiber import open_run, runs


def window(t, x, lo, hi):
    keep = (t >= lo) & (t <= hi)
    return float(np.mean(x[keep]))


def main(paths):
    print("| run | β | grid | fiber points, L | frames, t | wall (s) |")
    print("|---|---:|---|---|---|---:|")
    opened = [open_run(p) for p in paths]
    for r in opened:
        d = r.scene.domain
        wall = np.nansum(r.diagnostic("seconds_per_step") * np.r_[0, np.diff(r.steps)])
        fib = "-"
        if r.fiber is not None:
            length = np.linalg.norm(np.diff(r.fiber[0], axis=0), axis=1).sum()
            fib = f"{r.fiber.shape[1]}, {length:.2f}"
        elif r.tracers is not None:
            fib = f"{r.tracers.shape[1]} tracers"
        print(f"| {r.path.stem} | {runs.beta(r):g} | n = {d.n}, box {d.length:g}, h = {d.h:.4f} "
              f"| {fib} | {r.frames}, 0-{r.times[-1]:g} (dt {r.scene.time.dt:g}) | {wall:.0f} |")
    print()
    print("| run | β | s(20) | s late | s_f early | s_f late | ℓ_p early | ℓ_p late | mean abs(X) t=0 | mean abs(X) late |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in opened:
        if r.fiber is None:
            x = r.tracers
            rad = np.linalg.norm(x, axis=2).mean(axis=1)
            print(f"| {r.path.stem} | {runs.beta(r):g} | "
                  f"{np.interp(20, r.times, runs.suspension_order(r)['s']):.3f} | "
                  f"{window(r.times, runs.suspension_order(r)['s'], 75, 100):.3f} | - | - | - | - | "
                  f"{rad[0]:.3f} | {window(r.times, rad, 75, 100):.3f} |")
            continue
        t = r.times
        s = runs.suspension_order(r)["s"]
        sf = runs.fiber_order(r)["s_f"]
        lp = runs.persistence_length(r)["ell_p"]
        ext = runs.fiber_extent(r)["mean_radius"]
        print(f"| {r.path.stem} | {runs.beta(r):g} | {np.interp(20, t, s):.3f} | {window(t, s, 75, 100):.3f} | "
              f"{window(t, sf, 0, 10):.3f} | {window(t, sf, 75, 100):.3f} | {window(t, lp, 0, 10):.3f} | "
              f"{window(t, lp, 75, 100):.3f} | {ext[0]:.3f} | {window(t, ext, 75, 100):.3f} |")
    print()
    print("C(r) at the default lags (bins of width 0.05; r = 0.1, 0.3, 0.5, 0.7, 0.9), and the smallest r where C < 0")
    print()
    print("| run | Δt | C(0.1) | C(0.3) | C(0.5) | C(0.7) | C(0.9) | first r with C < 0 |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in opened:
        which = "fiber" if r.fiber is not None else "tracers"
        corr = runs.displacement_correlation(r, which=which)
        idx = [np.argmin(abs(corr["r"] - v)) for v in (0.1, 0.3, 0.5, 0.7, 0.9)]
        for dt, c in zip(corr["dt"], corr["C"]):
            neg = corr["r"][np.flatnonzero(c < 0)]
            first = f"{neg[0]:.3f}" if len(neg) else "-"
            vals = " | ".join(f"{c[i]:.3f}" for i in idx)
            print(f"| {r.path.stem} ({which}) | {dt:g} | {vals} | {first} |")
    for r in opened:
        r.close()


if __name__ == "__main__":
    main(sys.argv[1:])
