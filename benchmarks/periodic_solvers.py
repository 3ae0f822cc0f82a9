"""Periodic Stokes and Helmholtz solves: engine vs its FFT floor vs a SciPy implementation.

Writes ``benchmarks/results/periodic_solvers.md``. The FFT floor and the engine's own solve
times come from the Rust example ``solver_timing`` (no Python in the loop); the Python API
times include argument checks and output allocation. The SciPy baseline implements the same
discrete MAC solve with ``scipy.fft.rfftn`` using the same number of workers, and its answer
is checked against the engine's in the same run.

Usage: ``python benchmarks/periodic_solvers.py [--sizes 32 64 128] [--threads 1 2]``
"""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path

import numpy as np
import scipy.fft as sfft

import activefiber
from activefiber.grid import PeriodicGrid

from _common import header, median_time, table, write

ROOT = Path(__file__).resolve().parents[1]


def mac_symbols(n, h):
    theta = 2 * np.pi * np.fft.fftfreq(n)
    grad = (1 - np.exp(-1j * theta)) / h
    lap = 4 * np.sin(theta / 2) ** 2 / h**2
    m = n // 2 + 1
    gx, gy, gz = grad[:, None, None], grad[None, :, None], grad[None, None, :m]
    lam = lap[:, None, None] + lap[None, :, None] + lap[None, None, :m]
    return (gx, gy, gz), lam


def scipy_stokes(f, h, workers):
    n = f.shape[1]
    g, lam = mac_symbols(n, h)
    fh = sfft.rfftn(f, axes=(1, 2, 3), workers=workers)
    lam0 = lam.copy()
    lam0[0, 0, 0] = 1.0
    qh = (np.conj(g[0]) * fh[0] + np.conj(g[1]) * fh[1] + np.conj(g[2]) * fh[2]) / lam0
    uh = np.stack([(fh[d] - g[d] * qh) / lam0 for d in range(3)])
    uh[:, 0, 0, 0] = 0
    qh[0, 0, 0] = 0
    u = sfft.irfftn(uh, s=(n, n, n), axes=(1, 2, 3), workers=workers)
    q = sfft.irfftn(qh, s=(n, n, n), workers=workers)
    return u, q


def scipy_helmholtz(g, h, kappa, workers):
    n = g.shape[0]
    _, lam = mac_symbols(n, h)
    return sfft.irfftn(sfft.rfftn(g, workers=workers) / (1 + kappa * lam), s=(n, n, n), workers=workers)


def rust_timing(n, threads, repeats):
    out = subprocess.run(
        ["cargo", "run", "--release", "-q", "-p", "activefiber-grid", "--example", "solver_timing",
         str(n), str(threads), str(repeats)],
        cwd=ROOT, capture_output=True, text=True, check=True,
    ).stdout.split()
    return float(out[2]), float(out[3]), float(out[4])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[32, 64, 128])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()
    rows = []
    kappa = 0.01
    for n in args.sizes:
        grid = PeriodicGrid(n, 2.4)
        rng = np.random.default_rng(0)
        f = rng.standard_normal((3, n, n, n))
        repeats = 20 if n <= 64 else 5
        for t in args.threads:
            activefiber.set_num_threads(t)
            pair, rust_stokes, rust_helm = rust_timing(n, t, repeats)
            api_stokes = median_time(lambda: grid.solve_stokes(f), repeats)
            api_helm = median_time(lambda: grid.solve_helmholtz(f[0], kappa), repeats)
            sp_stokes = median_time(lambda: scipy_stokes(f, grid.h, t), repeats)
            sp_helm = median_time(lambda: scipy_helmholtz(f[0], grid.h, kappa, t), repeats)
            u, q = grid.solve_stokes(f)
            us, qs = scipy_stokes(f, grid.h, t)
            diff = max(np.abs(u - us).max(), np.abs(q - qs).max()) / np.abs(u).max()
            floor = 3.5 * pair  # 3 forward + 4 inverse transforms
            rows.append([n, t, 1e3 * floor, 1e3 * rust_stokes, rust_stokes / floor, 1e3 * api_stokes,
                         1e3 * sp_stokes, sp_stokes / api_stokes, 1e3 * pair, 1e3 * rust_helm,
                         1e3 * api_helm, 1e3 * sp_helm, sp_helm / api_helm, diff])
    cols = ["n", "threads", "Stokes FFT floor ms", "Stokes engine ms", "engine/floor",
            "Stokes API ms", "Stokes SciPy ms", "SciPy/API", "Helmholtz floor ms", "Helmholtz engine ms",
            "Helmholtz API ms", "Helmholtz SciPy ms", "SciPy/API", "max rel diff vs SciPy"]
    notes = ("Stokes floor = 3 forward + 4 inverse real 3-D FFTs (velocity and pressure); Helmholtz "
             "floor = one forward + one inverse. 'engine' is the Rust solve without Python; 'API' is "
             "`PeriodicGrid.solve_*` from Python including output allocation. Medians of repeated calls.")
    write("periodic_solvers", header("Periodic solvers: time per solve", notes) + "\n" + table(cols, rows))


if __name__ == "__main__":
    main()
