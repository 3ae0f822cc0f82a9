"""Benchmark of the immersed-boundary layer; writes benchmarks/results/ib.md.

1. Throughput of spreading and interpolation (3 components, 6-point kernel, 64³ grid) for
   10³..10⁶ points with 1 and 2 engine threads, against a vectorized NumPy implementation
   (weights by the same closed form, ``np.add.at`` to spread, fancy indexing to interpolate)
   timed in the same run.
2. Translation invariance of the pair mobility of each kernel: the velocity at separations
   ``d`` from a unit point force, measured with the code's periodic Stokes solve over random
   sub-cell shifts of the pair; reported is ``max |M - mean M| / mean self-mobility`` over
   the shifts.

Usage: python benchmarks/ib.py [--quick]
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import time
from pathlib import Path

import numpy as np

import activefiber
from activefiber import ib
from activefiber.grid import PeriodicGrid

RESULTS = Path(__file__).with_name("results") / "ib.md"
K = 59 / 60 - np.sqrt(29) / 20


def numpy_bkp6_weights(t):
    """Weights φ(t + 2 - k), k = 0..5, of the 6-point kernel for shifts t of shape (M,)."""
    t2, t3 = t * t, t**3
    b = -(84 * K * t + 18 * K + 28 * t3 + 18 * t2 - 88 * t - 27) / 12
    c = t2 * (180 * K**2 + 120 * K * t2 - 354 * K + 20 * t2**2 - 109 * t2 + 161) / 288
    w5 = -2 * c / (b + np.sqrt(np.maximum(b * b - 112 * c, 0)))
    odd = t3 / 6 + t * (K / 2 - 2 / 3)
    even = K / 8 + t2 / 8 - 1 / 16
    lin = t * (K / 4 - 1 / 12) + t3 / 12
    return np.stack([even - lin + w5, odd - 3 * w5 + 0.25, 0.625 - K / 4 - t2 / 4 + 2 * w5,
                     -odd + 2 * w5 + 0.25, even + lin - 3 * w5, w5], axis=1)


def numpy_stencil(grid, points):
    """Flat node indices (M, 216) and weights (M, 216) of every point, at the cell centres."""
    n = grid.n
    u = (points + 0.5 * grid.length) / grid.h - 0.5
    base = np.floor(u)
    w = [numpy_bkp6_weights(u[:, a] - base[:, a]) for a in range(3)]
    i = [(base[:, a, None].astype(np.int64) - 2 + np.arange(6)) % n for a in range(3)]
    idx = (i[0][:, :, None, None] * n + i[1][:, None, :, None]) * n + i[2][:, None, None, :]
    ww = w[0][:, :, None, None] * w[1][:, None, :, None] * w[2][:, None, None, :]
    return idx.reshape(len(points), -1), ww.reshape(len(points), -1)


def numpy_spread(grid, points, values, block=50_000):
    n = grid.n
    out = np.zeros((values.shape[1], n**3))
    for s in range(0, len(points), block):
        idx, w = numpy_stencil(grid, points[s:s + block])
        w /= grid.h**3
        for c in range(values.shape[1]):
            np.add.at(out[c], idx, w * values[s:s + block, c, None])
    return out.reshape(-1, n, n, n)


def numpy_interpolate(grid, field, points, block=50_000):
    flat = field.reshape(field.shape[0], -1)
    out = np.empty((len(points), field.shape[0]))
    for s in range(0, len(points), block):
        idx, w = numpy_stencil(grid, points[s:s + block])
        for c in range(field.shape[0]):
            out[s:s + block, c] = (flat[c][idx] * w).sum(axis=1)
    return out


def best_time(f, budget=0.3, max_reps=20):
    """Best wall time of repeated calls (at least one; more while within `budget` seconds)."""
    times = []
    while not times or (sum(times) < budget and len(times) < max_reps):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def machine():
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return cpu, os.cpu_count()


def throughput(sizes, n=64):
    grid = PeriodicGrid(n, 1.0)
    rng = np.random.default_rng(0)
    rows = []
    for m, kind in [(m, "center") for m in sizes] + [(100_000, "faces")]:
        if m not in sizes:
            continue
        points = rng.uniform(-0.5, 0.5, (m, 3))
        values = rng.standard_normal((m, 3))
        field = rng.standard_normal((3, n, n, n))
        sp = ib.Spreader(grid, kind, "bkp6", points)
        # Interleave 1- and 2-thread calls and keep the best of each, so both see the same load.
        calls = (lambda: sp.set_points(points), lambda: sp.spread(values), lambda: sp.interpolate(field))
        best = {1: [np.inf] * 3, 2: [np.inf] * 3}
        cpu = {1: 0.0, 2: 0.0}  # CPU time of the spread calls
        wall2 = 0.0  # wall time of the 2-thread spread calls
        t_end = time.perf_counter() + {100_000: 12.0, 1_000_000: 8.0}.get(m, 3.0)
        rounds = 0
        while rounds < 3 or (time.perf_counter() < t_end and rounds < 200):
            for threads in (1, 2):
                activefiber.set_num_threads(threads)
                for j, f in enumerate(calls):
                    c0 = time.process_time()
                    t = best_time(f, budget=0.0)
                    if j == 1:
                        cpu[threads] += time.process_time() - c0
                        wall2 += t if threads == 2 else 0.0
                    best[threads][j] = min(best[threads][j], t)
            rounds += 1
        res = {t: tuple(v) for t, v in best.items()}
        res["cores"] = cpu[2] / wall2
        res["work"] = cpu[2] / cpu[1]
        res["bound"] = partition_bound(grid, points, kernel_width=6)
        if kind == "center":
            budget = 0.0 if m >= 1_000_000 else 0.3  # one call at 10⁶ points
            t_np_s = best_time(lambda: numpy_spread(grid, points, values), budget)
            t_np_i = best_time(lambda: numpy_interpolate(grid, field, points), budget)
            if m <= 10_000:  # correctness of the baseline against the engine
                err = np.abs(numpy_spread(grid, points, values) - sp.spread(values)).max()
                assert err < 1e-9 * np.abs(sp.spread(values)).max(), err
        else:
            t_np_s = t_np_i = float("nan")
        rows.append((m, kind, res, t_np_s, t_np_i))
    return rows


def partition_bound(grid, points, kernel_width):
    """Upper bound on the 2-thread speed-up of spreading allowed by the engine's partition.

    Mirrors the tiling of ``crates/ib/src/spreader.rs``: an even number of x-y tiles per axis,
    each at least one kernel width wide, spread in four colours one after the other. With work
    proportional to the points of a tile and whole tiles per task, each colour's makespan on two
    workers is taken from a longest-first greedy assignment; the bound is total work over the
    sum of the colours' makespans.
    """
    n = grid.n
    tiles = max(2 * (n // (2 * kernel_width)), 1)
    cell = np.floor((points[:, :2] + 0.5 * grid.length) / grid.h).astype(int) % n
    t = cell * tiles // n
    counts = np.zeros((tiles, tiles))
    np.add.at(counts, (t[:, 0], t[:, 1]), 1)
    span = 0.0
    for cx in (0, 1):
        for cy in (0, 1):
            loads = [0.0, 0.0]
            for c in sorted(counts[cx::2, cy::2].ravel(), reverse=True):
                loads[loads.index(min(loads))] += c
            span += max(loads)
    return len(points) / span


def translation_invariance(n=32, shifts=24, separations=(0, 1, 2, 4, 8)):
    grid = PeriodicGrid(n, float(n))  # h = 1
    rng = np.random.default_rng(1)
    out = {}
    for name in ib.kernel_names():
        par, perp = [], []
        for _ in range(shifts):
            x0 = rng.random(3) - 0.5
            d = np.asarray(separations, dtype=float)[:, None]
            targets = np.vstack([x0 + d * [1, 0, 0], x0 + d * [0, 1, 0]])
            u = ib.point_force_velocity(grid, x0, [1, 0, 0], targets, name)
            par.append(u[: len(separations), 0])
            perp.append(u[len(separations):, 0])
        par, perp = np.array(par), np.array(perp)
        self_mob = par[:, 0].mean()
        dev = lambda a: np.abs(a - a.mean(axis=0)).max(axis=0) / self_mob  # noqa: E731
        out[name] = (self_mob, dev(par), dev(perp))
    return out, separations


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="sizes up to 10⁴ only, not written")
    args = ap.parse_args()
    sizes = [1_000, 10_000] if args.quick else [1_000, 10_000, 100_000, 1_000_000]
    load_before = os.getloadavg()[0]
    before = activefiber.get_num_threads()
    try:
        rows = throughput(sizes)
    finally:
        activefiber.set_num_threads(before)
    inv, seps = translation_invariance()
    radii = {name: ib.hydrodynamic_radius(name, PeriodicGrid(64, 64.0)) for name in ib.kernel_names()}

    load_after = os.getloadavg()[0]
    cpu, ncpu = machine()
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# Immersed-boundary layer: spreading/interpolation throughput and kernel invariance",
        "",
        f"Machine: {cpu}, nproc = {ncpu}; engine threads 1 and 2; {now}.",
        f"Load average (1 min) before/after the run: {load_before:.1f} / {load_after:.1f}.",
        "The 2 cores are shared with other jobs and Linux autogroup scheduling gives each session a",
        "fair share of the CPUs whatever its thread count: when other sessions are busy, a 2-thread",
        "call gets about the CPU time of a 1-thread call, and only calls shorter than a scheduler",
        "slice can use idle moments. The `cores used` column (process CPU time / wall time during the",
        "2-thread spread calls; 2.0 means both cores were ours) shows how much of the machine the",
        "2-thread runs actually had; the parallel speed-up is meaningful only where it is near 2.",
        "`CPU time 2T/1T` is the total work of a 2-thread spread over a 1-thread one (parallel",
        "overhead); `partition bound` is the largest 2-thread speed-up the fixed tile partition",
        "allows for these points (`partition_bound` in the script; a model, not a timing).",
        "Produced by `python benchmarks/ib.py`.",
        "",
        "## Throughput (6-point `bkp6` kernel, 3 components, 64³ grid, uniform random points)",
        "",
        "Points per second (Mpt/s). `weights`: `Spreader.set_points` (weights and tiles, once per",
        "point set); `spread`/`interp`: a call on a built `Spreader`. NumPy: vectorized, the same",
        "closed-form weights, `np.add.at` / fancy indexing, blocks of 5·10⁴ points, weights",
        "included (it has no reuse); one call timed at 10⁶ points. Speed-up vs NumPy compares",
        "NumPy to engine weights + spread (resp. + interp) on 2 threads; parallel speed-up is",
        "spread (resp. interp) time on 1 thread over 2 threads (best of interleaved 1- and 2-thread",
        "rounds).",
        "",
        "| points | kind | weights 1T | spread 1T | spread 2T | interp 1T | interp 2T "
        "| NumPy spread | NumPy interp | vs NumPy spread | vs NumPy interp "
        "| parallel spread | parallel interp | cores used, 2T spread | CPU time 2T/1T, spread "
        "| partition bound, spread |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    mpts = lambda m, t: f"{m / t / 1e6:.2f}"  # noqa: E731
    for m, kind, res, tns, tni in rows:
        (w1, s1, i1), (w2, s2, i2) = res[1], res[2]
        vs_s = f"{tns / (w2 + s2):.0f}x" if np.isfinite(tns) else "–"
        vs_i = f"{tni / (w2 + i2):.0f}x" if np.isfinite(tni) else "–"
        np_s = mpts(m, tns) if np.isfinite(tns) else "–"
        np_i = mpts(m, tni) if np.isfinite(tni) else "–"
        lines.append(f"| {m:.0e} | {kind} | {mpts(m, w1)} | {mpts(m, s1)} | {mpts(m, s2)} | {mpts(m, i1)} "
                     f"| {mpts(m, i2)} | {np_s} | {np_i} | {vs_s} | {vs_i} | {s1 / s2:.2f} | {i1 / i2:.2f} "
                     f"| {res['cores']:.2f} | {res['work']:.2f} | {res['bound']:.2f} |")
    lines += [
        "",
        "## Hydrodynamic radius (MAC grid, `PeriodicGrid(64, 64.0)`, h = 1)",
        "",
        "`activefiber.ib.hydrodynamic_radius`: self-mobility averaged over 4 sub-cell positions",
        "and force directions, Hasimoto correction inverted for a.",
        "",
        "| kernel | r_h / h | published (MAC) |",
        "|---|---:|---:|",
    ]
    published = {"bkp6": 1.4685, "peskin4": 1.255}
    for name, a in radii.items():
        lines.append(f"| {name} | {a:.4f} | {published.get(name, float('nan'))} |")
    lines += [
        "",
        "## Translation invariance of the pair mobility (32³ grid, h = 1, 24 random sub-cell shifts)",
        "",
        "Unit force along x at a random sub-cell position of the pair; x-velocity M at separation d",
        "along x (parallel) and along y (perpendicular). Entry: max over shifts of |M - mean M|,",
        "divided by the mean self-mobility (d = 0). Published: about 2e-4 (bkp6), 6e-3 (peskin4).",
        "",
        "| kernel | self-mobility | " + " | ".join(f"∥ d={d}h" for d in seps) + " | "
        + " | ".join(f"⊥ d={d}h" for d in seps[1:]) + " |",
        "|---|---:|" + "---:|" * (2 * len(seps) - 1),
    ]
    for name, (m0, vpar, vperp) in inv.items():
        lines.append(f"| {name} | {m0:.5f} | " + " | ".join(f"{v:.1e}" for v in vpar) + " | "
                     + " | ".join(f"{v:.1e}" for v in vperp[1:]) + " |")
    text = "\n".join(lines) + "\n"
    print(text)
    if not args.quick:
        RESULTS.parent.mkdir(exist_ok=True)
        RESULTS.write_text(text)


if __name__ == "__main__":
    main()
