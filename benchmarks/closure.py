"""Bingham closure benchmark: work-precision of evaluator designs and throughput of `contract`.

Writes benchmarks/results/closure.md. Errors are max |S_iijj - truth| over the check set of
`activefiber.closure.fit.check_points` (the whole feasible set, edges, near-uniaxial lines);
costs are the engine's `contract` on 64³ points (eigen-decomposition, projection, table,
contraction, rotation back). Baseline in the same run: the NumPy reference evaluator
(`numpy.linalg.eigh` + `Table.moments` + einsum contraction) on the same points.

Usage: python benchmarks/closure.py [--quick] [--runs RUN.h5 ...]

`--runs` adds throughput rows on the Q of real runs (the latest checkpoint of each run file), e.g.
`activefiber run periodic-suspension` and `activefiber run quickstart`: on those the patches of
neighbouring points, which decide between the shared and the per-point table paths, are what a
simulation sees.
"""

from __future__ import annotations

import argparse
import datetime
import os
import subprocess
import time
from pathlib import Path

import numpy as np

import activefiber
from activefiber import _engine
from activefiber.closure import TOLERANCE, Table, fit, truth
from activefiber.closure.table import graded_breaks
from _common import cpu_model

N = 64
PASSES = 5
OUT = Path(__file__).resolve().parent / "results" / "closure.md"


def random_q_field(rng, n):
    """A (6, n, n, n) field of feasible Q with eigenvalues spread over the triangle, and A."""
    m = n**3
    mu = -np.sort(-rng.dirichlet([0.7, 0.7, 0.7], m), axis=1)
    rot, _ = np.linalg.qr(rng.normal(size=(m, 3, 3)))
    q = np.einsum("mia,ma,mja->mij", rot, mu, rot)
    a = rng.normal(size=(m, 3, 3))
    a = a + np.swapaxes(a, 1, 2)
    rows, cols = [0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]
    q6 = np.ascontiguousarray(q[:, rows, cols].T.reshape(6, n, n, n))
    a6 = np.ascontiguousarray(a[:, rows, cols].T.reshape(6, n, n, n))
    return q6, a6, q, a


def smooth_q_field(n):
    """A (6, n, n, n) field of feasible Q varying smoothly over the periodic box (neighbouring
    points share table patches, as in a resolved simulation)."""
    from activefiber.closure.table import from_square

    x = 2 * np.pi * np.arange(n) / n
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    r = 0.5 + 0.49 * np.sin(X) * np.cos(Y)
    s = 0.5 + 0.5 * np.sin(Z + X)
    mu = np.stack(from_square(r.ravel(), s.ravel()), 1)
    axis = np.stack([np.cos(Y), np.sin(Y) * np.cos(Z), np.sin(Y) * np.sin(Z)], -1).reshape(-1, 3)
    ang = (X + 0.5 * Z).ravel()
    k = np.zeros((axis.shape[0], 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k = k - np.swapaxes(k, 1, 2)
    rot = np.eye(3) + np.sin(ang)[:, None, None] * k + (1 - np.cos(ang))[:, None, None] * (k @ k)
    q = np.einsum("mia,ma,mja->mij", rot, mu, rot)
    rows, cols = [0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]
    return np.ascontiguousarray(q[:, rows, cols].T.reshape(6, n, n, n))


def latest_q(path) -> np.ndarray:
    """Q of the newer checkpoint slot of a run file, shape (6, n, n, n)."""
    import h5py

    with h5py.File(path, "r") as f:
        meta = f["checkpoint/meta"][...]
        slot = int(np.argmax(meta[:, 1]))
        return np.ascontiguousarray(f[f"checkpoint/slot{slot}/q"][...])


def best_time(f, repeat):
    """Best wall time and best process CPU time of `repeat` calls (CPU time is robust to other
    processes on a shared machine for 1-thread runs; wall time is what a step sees)."""
    wall = cpu = np.inf
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        f()
        wall = min(wall, time.perf_counter() - t)
        cpu = min(cpu, time.process_time() - c)
    return wall, cpu


def engine(table: Table):
    return _engine.BinghamClosure(table.r_breaks, table.s_breaks, np.ascontiguousarray(table.coeffs), TOLERANCE)


def numpy_contract(table: Table, q, a):
    lam, vec = np.linalg.eigh(q)
    lam, vec = lam[:, ::-1], vec[:, :, ::-1]
    s = table.moments(lam[:, 0], lam[:, 1], lam[:, 2])
    ap = np.einsum("mka,mkl,mlb->mab", vec, a, vec)
    bp = 2 * s * ap
    idx = np.arange(3)
    bp[:, idx, idx] = np.einsum("mij,mjj->mi", s, ap)
    return np.einsum("mia,mab,mjb->mij", vec, bp, vec)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="skip the global-Chebyshev designs")
    ap.add_argument("--runs", nargs="*", default=[], help="run files whose latest checkpoint Q to time")
    args = ap.parse_args()
    rng = np.random.default_rng(2026)
    q6, a6, q, a = random_q_field(rng, N)
    m = N**3
    pts = fit.check_points(np.random.default_rng(20221), 2000)
    exact = truth.eigenframe_moments(pts[0], pts[1])

    shipped = Table.load()
    designs = []
    if not args.quick:
        for deg in (16, 32):  # one global tensor Chebyshev on the mapped square (Weady et al.-like)
            designs.append((f"global Chebyshev, degree {deg}", fit.build_on(deg, np.array([0.0, 1.0]), np.array([0.0, 1.0]))))
        designs.append(("graded patches 16x16, degree 9",
                        fit.build_on(9, graded_breaks(4, 11), graded_breaks(4, 11))))
    patches = f"{shipped.coeffs.shape[0]}x{shipped.coeffs.shape[1]}"
    shipped_d = shipped.metadata.get("total_degree", 2 * shipped.degree)
    for d in (6, 7):
        designs.append((f"shipped patches {patches}, terms i + j <= {d}", fit.triangle(shipped, d)))
    designs.append((f"shipped: patches {patches}, degree {shipped.degree}, terms i + j <= {shipped_d}", shipped))

    # Outputs allocated once, as the time step does (a fresh 64³ result costs its page faults).
    out6 = np.empty_like(a6)
    activefiber.set_num_threads(1)
    t_np = best_time(lambda: numpy_contract(shipped, q[: m // 8], a[: m // 8]), 2)[1] * 8
    rows = []
    for name, table in designs:
        err = float(np.abs(table.moments(*pts) - exact).max())
        core = engine(table)
        core.contract(q6, a6, out6)
        wall, cpu = best_time(lambda: core.contract(q6, a6, out6), 5)
        rows.append((name, table.degree, err, 1e9 * cpu / m, 1e9 * wall / m, m / cpu / 1e6))
        print(rows[-1])

    core = engine(shipped)
    a2 = np.ascontiguousarray(np.stack([a6, a6[::-1]]))
    out2 = np.empty_like(a2)
    q6s = smooth_q_field(N)
    run_fields = [(Path(r).name, latest_q(r)) for r in args.runs]
    cases = [("random", q6, a6, out6, 1), ("pair", q6, a2, out2, 2), ("smooth", q6s, a6, out6, 1)]
    for name, qr in run_fields:
        ar = np.ascontiguousarray(rng.normal(size=qr.shape))
        cases.append((name, qr, ar, np.empty_like(ar), 1))
    # Best over PASSES passes a few seconds apart: this machine's speed drifts by tens of percent
    # over minutes, and the capacity, not a slow spell, is what a row should report.
    best = {}
    # A fixed reference workload timed in the same passes, so that tables from different runs
    # can be compared across the machine's drift: NumPy's FFT of a 64³ complex array (1 thread).
    ref_field = np.exp(1j * np.arange(N**3).reshape(N, N, N) * 0.001)
    ref_ms = np.inf
    for p in range(PASSES):
        time.sleep(2.0 if p else 0.0)
        ref_ms = min(ref_ms, 1e3 * best_time(lambda: np.fft.fftn(ref_field), 5)[0])
        for threads in (1, 2):
            activefiber.set_num_threads(threads)
            for name, qc, ac, oc, fields in cases:
                core.contract(qc, ac, oc)
                wall, cpu = best_time(lambda: core.contract(qc, ac, oc), 5)
                rate = fields * qc[0].size / wall / 1e6
                if rate > best.get((name, threads), (0.0,))[0]:
                    best[(name, threads)] = (rate, cpu / wall)
    through = {t: best[("random", t)] for t in (1, 2)}
    pair = {t: best[("pair", t)] for t in (1, 2)}
    smooth = {t: best[("smooth", t)] for t in (1, 2)}
    from_runs = {name: {t: best[(name, t)] + (qr.shape[1],) for t in (1, 2)} for name, qr in run_fields}
    # Accuracy of the engine against the NumPy reference on the same field (same table).
    b6, _ = core.contract(q6, a6)
    ref = numpy_contract(shipped, q[:4096], a[:4096])
    rows_, cols_ = [0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]
    dev = float(np.abs(b6.reshape(6, -1)[:, :4096].T - ref[:, rows_, cols_]).max())
    load = os.getloadavg()

    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    nproc = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
    lines = [
        "# Bingham closure: work-precision and throughput",
        "",
        f"Machine: {nproc} cores, {cpu_model()}; date {date}; load average at the end "
        f"{load[0]:.1f} (the machine is shared; each throughput row is the best of {PASSES} passes of 5 "
        "calls, the passes a few seconds apart).",
        f"Machine-speed reference in the same passes: `numpy.fft.fftn` of a {N}³ complex array took "
        f"{ref_ms:.1f} ms (a slower machine state raises it and lowers every row below).",
        f"Check set: {pts[0].size} eigenvalue triples over the feasible set (random, r clustered to "
        "μ3 = 3e-6, oblate and prolate edges, isotropic neighbourhood, μ1 = 0.98 and 0.995 lines).",
        f"Cost: `contract` of {N}³ random feasible Q (eigenvalues Dirichlet(0.7)) with symmetric A, 1 thread, into an output allocated once (as the time step does).",
        "",
        "## Work-precision (1 thread)",
        "",
        "| evaluator | degree | max error of S | CPU ns / point | wall ns / point | M contractions / CPU s |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, deg, err, ns, wns, mps in rows:
        lines.append(f"| {name} | {deg} | {err:.1e} | {ns:.0f} | {wns:.0f} | {mps:.2f} |")
    lines.append(f"| baseline: NumPy reference (eigh + table + einsum), shipped table | {shipped.degree} | same | "
                 f"{1e9 * t_np / m:.0f} | | {m / t_np / 1e6:.2f} |")
    lines += [
        "",
        f"## Throughput of `contract` on {N}³ points, shipped table",
        "",
        "| threads | Q field | A fields per Q | M contractions / s (wall) | CPU time / wall time |",
        "|---:|---|---:|---:|---:|",
        f"| 1 | random per point | 1 (as the time step uses it) | {through[1][0]:.2f} | {through[1][1]:.2f} |",
        f"| 2 | random per point | 1 | {through[2][0]:.2f} | {through[2][1]:.2f} |",
        f"| 1 | random per point | 2 (stacked) | {pair[1][0]:.2f} | {pair[1][1]:.2f} |",
        f"| 2 | random per point | 2 (stacked) | {pair[2][0]:.2f} | {pair[2][1]:.2f} |",
        f"| 1 | smooth over the box | 1 | {smooth[1][0]:.2f} | {smooth[1][1]:.2f} |",
        f"| 2 | smooth over the box | 1 | {smooth[2][0]:.2f} | {smooth[2][1]:.2f} |",
    ]
    for name, by_threads in from_runs.items():
        for threads, (rate, ratio, n_run) in by_threads.items():
            lines.append(f"| {threads} | latest checkpoint of `{name}` ({n_run}³) | 1 | {rate:.2f} | {ratio:.2f} |")
    lines += [
        "",
        "Target 20 M/s on 2 threads at max error 1e-10, one A field: "
        + "; ".join(f"{label} {rate:.1f} M/s ({'met' if rate >= 20 else 'not met'})" for label, rate in
                    [("random per point", through[2][0]), ("smooth", smooth[2][0])]
                    + [(f"`{name}`", by[2][0]) for name, by in from_runs.items()]) + ".",
        f"Engine vs NumPy reference on the same points: max difference {dev:.1e}.",
        "CPU time / wall time well below the thread count means the other core was busy with other "
        "processes (shared machine). Per-stage cost: `cargo run --release -p activefiber-closure "
        "--example timing`.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(text)


if __name__ == "__main__":
    main()
