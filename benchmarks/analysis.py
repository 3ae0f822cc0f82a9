"""Speed and accuracy of activefiber.analysis.displacement_correlation.

Times the exact blocked sum at M = 1e3 and 1e4 points next to a naive baseline that holds every
pair in memory (scipy pdist, a dense dot-product matrix, np.histogram), and the sampled estimator
at M = 1e5 next to the exact sum at the same M (the reference for its error). Points are uniform
in the unit ball (tracers); the displacement is a rigid rotation plus a smooth swirl plus noise.
Writes ``benchmarks/results/analysis.md``.

Usage: ``python benchmarks/analysis.py [--big 100000]``
"""

from __future__ import annotations

import argparse
import os
import time
import tracemalloc

import numpy as np
from scipy.spatial.distance import pdist

from activefiber import analysis as an

from _common import header, table, write

NBINS = 40
EDGES = np.linspace(0.0, 2.0, NBINS + 1)


def points(m, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((m, 3))
    x *= (rng.uniform(0, 1, m) ** (1 / 3) / np.linalg.norm(x, axis=1))[:, None]
    swirl = 0.2 * np.stack([np.sin(np.pi * x[:, 1]), np.sin(np.pi * x[:, 2]),
                            np.sin(np.pi * x[:, 0])], axis=1)
    d = np.cross([0.0, 0.0, 0.3], x) + swirl + 0.05 * rng.standard_normal((m, 3))
    return x, x + d


def naive(x0, x1, edges):
    """Every pair in memory: condensed distances, the dense dot matrix, one weighted histogram."""
    d = x1 - x0
    r = pdist(x0)
    dots = (d @ d.T)[np.triu_indices(len(d), 1)]
    num, _ = np.histogram(r, edges, weights=dots)
    cnt, _ = np.histogram(r, edges)
    with np.errstate(invalid="ignore", divide="ignore"):
        return 0.5 * (edges[1:] + edges[:-1]), num / cnt / np.mean(np.sum(d * d, axis=1))


def measure(fn, repeats):
    """Result, best wall time over ``repeats`` calls, and peak traced memory (MiB) of the first
    call (tracemalloc follows NumPy's allocations)."""
    tracemalloc.start()
    t0 = time.perf_counter()
    out = fn()
    best = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    for _ in range(repeats - 1):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return out, best, peak


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--big", type=int, default=100_000, help="points for the sampled estimator")
    big = ap.parse_args().big
    load = os.getloadavg()[0]
    rows = []

    def row(method, m, pairs, secs, mem, err="", z=""):
        rows.append([method, f"{m:,}", f"{pairs:,}", secs, pairs / secs / 1e6, f"{mem:.0f}", err, z])

    for m in (1_000, 10_000):
        x0, x1 = points(m)
        pairs = m * (m - 1) // 2
        (_, c_naive), t_naive, mem_naive = measure(lambda: naive(x0, x1, EDGES), 2)
        row("naive (all pairs in memory)", m, pairs, t_naive, mem_naive)
        (_, c_exact), t_exact, mem_exact = measure(
            lambda: an.displacement_correlation(x0, x1, EDGES, method="exact"), 3)
        row("exact, blocked", m, pairs, t_exact, mem_exact,
            f"{np.nanmax(np.abs(c_exact - c_naive)):.1e} (vs naive)")
    naive_mib_per_pair = mem_naive / pairs

    x0, x1 = points(big, seed=1)
    pairs = big * (big - 1) // 2
    (_, c_exact), t_exact, mem_exact = measure(
        lambda: an.displacement_correlation(x0, x1, EDGES, method="exact"), 1)
    row("exact, blocked (reference)", big, pairs, t_exact, mem_exact)
    for n_pairs in (10**6, an.DEFAULT_SAMPLED_PAIRS):
        (_, c, se), t, mem = measure(lambda: an.displacement_correlation(
            x0, x1, EDGES, method="sampled", n_pairs=n_pairs, seed=3, return_stderr=True), 2)
        z = (c - c_exact) / se
        row(f"sampled, {n_pairs:.0e} pairs", big, n_pairs, t, mem,
            f"{np.nanmax(np.abs(c - c_exact)):.1e} (SE {np.nanmedian(se):.1e})",
            f"{np.nanmax(np.abs(z)):.2f} / {np.sqrt(np.nanmean(z**2)):.2f}")

    threads = ", ".join(f"{k}={os.environ.get(k, 'unset')}" for k in
                        ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"))
    notes = (
        f"Threads: one (single-threaded NumPy/SciPy; BLAS unused; {threads}). Load average at "
        f"start {load:.1f} (shared machine: times are upper bounds). Points uniform in "
        f"the unit ball, {NBINS} equal bins on [0, 2]. Times: best of 3 (2 for naive and sampled, "
        "1 for the reference). Memory: peak traced by tracemalloc in one call. The naive baseline "
        "is not run beyond 1e4: at its measured memory per pair it would need about "
        f"{naive_mib_per_pair * pairs / 1024:.0f} GiB at M = {big:,}. Error: max |C - C_exact| "
        "over bins (sampled rows: and the median stated standard error SE); z = (C - C_exact)/SE, "
        "max and rms over bins (rms near 1: the stated error is the actual one)."
    )
    cols = ["method", "M", "pairs", "time s", "Mpairs/s", "peak MiB", "error", "max / rms z"]
    write("analysis", header("displacement_correlation: exact blocked sum and sampled estimator",
                             notes) + "\n" + table(cols, rows))


if __name__ == "__main__":
    main()
