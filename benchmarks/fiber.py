"""Fiber mechanics benchmark: force evaluation against NumPy, paper-size relaxation, and the
explicit-Euler stability limit of a fiber moving with a regularized (RPY) mobility.

Run: ``python benchmarks/fiber.py`` (writes ``benchmarks/results/fiber.md``).
"""

from __future__ import annotations

import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _common import header, median_time, table, write  # noqa: E402

import activefiber  # noqa: E402
from activefiber import _engine, fiber  # noqa: E402
from activefiber.grid import PeriodicGrid  # noqa: E402
from activefiber.ib import hydrodynamic_radius  # noqa: E402

H = 2.4 / 64  # grid spacing of the paper's 64³ scene
#: the 6-point kernel's hydrodynamic radius on that grid, measured with the code's own solver
R_H = hydrodynamic_radius("bkp6", PeriodicGrid(64, 2.4))


def best_time(f, repeats: int = 20) -> float:
    """Fastest of ``repeats`` calls after one warm-up: robust to the other jobs of a shared machine."""
    f()
    return min(median_time(f, repeats=1, warmup=0) for _ in range(repeats))


def numpy_forces(X, E, K, beta, ds, q6=None):
    """Vectorized NumPy forces of the same discrete energy (the baseline)."""
    D = np.diff(X, axis=0) / ds
    ln = np.linalg.norm(D, axis=1)
    tau = D / ln[:, None]
    t = (K * (ln - 1.0))[:, None] * tau
    if q6 is not None:
        Q = q6[:, [0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(-1, 3, 3)
        Qt = np.einsum("mij,mj->mi", Q, tau)
        a = np.einsum("mi,mi->m", Qt, tau)
        t -= (beta / ln)[:, None] * (Qt - a[:, None] * tau)
    F = np.zeros_like(X)
    F[:-1] += t
    F[1:] -= t
    c = np.zeros_like(X)
    c[1:-1] = X[2:] - 2.0 * X[1:-1] + X[:-2]
    b = -2.0 * c
    b[1:] += c[:-1]
    b[:-1] += c[1:]
    F -= (E / ds**3) * b
    return F


def force_rows():
    params = fiber.FiberParams(E=1e-4, K=10.0, beta=0.2, ds=fiber.default_ds(H))
    rows = []
    for M in (10**3, 10**4, 10**5):
        X = fiber.random_conformation(M, params.ds, radius=1.0, seed=1)
        X = X * (1.0 + 0.01 * np.sin(np.arange(M + 1)))[:, None]  # stretched, so K acts
        A = np.random.default_rng(0).standard_normal((M, 3, 3))
        q6 = fiber.sym6(np.einsum("mij,mkj->mik", A, A) / 3.0)
        ref = numpy_forces(X, params.E, params.K, params.beta, params.ds, q6)
        t_np = best_time(lambda: numpy_forces(X, params.E, params.K, params.beta, params.ds, q6))
        for threads in (1, 2):
            activefiber.set_num_threads(threads)
            F = fiber.forces(X, params, q6)
            diff = np.abs(F - ref).max() / np.abs(ref).max()
            t_api = best_time(lambda: fiber.forces(X, params, q6))
            t_eng = best_time(lambda: _engine.fiber_forces(X, q6, params.E, params.K, params.beta, params.ds))
            core = _engine.FiberMechanics(params.E, params.K, params.beta, params.ds)
            out = np.empty_like(X)
            t_el = best_time(lambda: core.forces_into(X, None, out))
            t_re = best_time(lambda: core.forces_into(X, q6, out))
            rows.append([M, threads, 1e3 * t_el, 1e3 * t_re, 1e3 * t_eng, 1e3 * t_api, 1e3 * t_np, t_np / t_re, diff])
    activefiber.set_num_threads(os.cpu_count() or 1)
    return rows


def relax_rows():
    r_h = R_H
    L = fiber.fiber_length(0.15, r_h)
    rows = []
    for frac in (0.5, 1.0):
        ds = frac * H
        M = fiber.n_segments(L, ds)
        params = fiber.FiberParams(E=1e-4, K=10.0, beta=0.0, ds=L / M)
        t0 = time.perf_counter()
        X0 = fiber.random_conformation(M, params.ds, radius=1.0, seed=0)
        t_walk = time.perf_counter() - t0
        d0 = fiber.min_nonneighbour_distance(X0, 2 * params.ds)
        t0 = time.perf_counter()
        X, info = fiber.relax(X0, params, radius=1.0)
        t_relax = time.perf_counter() - t0
        st = fiber.stretch(X, params.ds)
        dmin = fiber.min_nonneighbour_distance(X, 2 * params.ds)
        dmin = 2 * params.ds if dmin is None else dmin
        bend0 = fiber.energy(X0, params, parts=True)["bending"]
        bend1 = fiber.energy(X, params, parts=True)["bending"]
        rows.append([f"{frac} h", M, L, 1e3 * t_walk, t_relax, info.steps, info.rejected,
                     1e3 * t_relax / max(info.steps, 1), d0 / params.ds, dmin / params.ds,
                     info.energies[0], info.energies[-1], bend0, bend1, info.max_force,
                     st["min"], st["max"], float(np.linalg.norm(X, axis=1).max())])
    return rows


def rpy_mobility(X, a):
    """Rotne-Prager-Yamakawa mobility (viscosity 1) of blobs of radius a at X, shape (3N, 3N)."""
    N = len(X)
    R = X[:, None, :] - X[None, :, :]
    r = np.linalg.norm(R, axis=-1)
    np.fill_diagonal(r, 1.0)
    rr = np.einsum("ijk,ijl->ijkl", R, R) / r[..., None, None] ** 2
    eye = np.eye(3)
    far = r >= 2 * a
    # r >= 2a: (1/(8πr))[(1 + 2a²/3r²) I + (1 - 2a²/r²) r̂r̂]; r < 2a: (1/(6πa))[(1 - 9r/32a) I + (3r/32a) r̂r̂]
    near_c1 = (1 - 9 * r / (32 * a))
    near_c2 = 3 * r / (32 * a)
    far_c1 = 3 * a / (4 * r) * (1 + 2 * a**2 / (3 * r**2))
    far_c2 = 3 * a / (4 * r) * (1 - 2 * a**2 / r**2)
    c1 = np.where(far, far_c1, near_c1)
    c2 = np.where(far, far_c2, near_c2)
    Mb = (c1[..., None, None] * eye + c2[..., None, None] * rr) / (6 * math.pi * a)
    for i in range(N):
        Mb[i, i] = eye / (6 * math.pi * a)
    return Mb.transpose(0, 2, 1, 3).reshape(3 * N, 3 * N)


def stability_rows():
    """Largest stable forward-Euler step of dX/dt = M_RPY F(X) about a gently bent fiber.

    Linearization: growth factor of mode v is |1 - Δt λ| with λ the eigenvalues of M·H
    (H = Hessian of ℰ_h, by central differences of the exact forces here, benchmark only), so
    Δt* = 2/λ_max. Checked by iterating a small perturbation at 0.9 Δt* and 1.1 Δt*.
    """
    a = R_H
    rows = []
    for (mode, E, K), frac in [(m, f) for m in (("stretching", 0.0, 10.0), ("bending", 1e-4, 0.0)) for f in (0.5, 0.75, 1.0)]:
        ds = frac * H
        M = 48
        params = fiber.FiberParams(E=E, K=K, beta=0.0, ds=ds)
        s = ds * np.arange(M + 1)
        X = np.stack([s, 0.02 * np.sin(s / 0.3), np.zeros_like(s)], axis=1)  # stretch < 0.3%
        n = X.size
        Hm = np.zeros((n, n))
        eps = 1e-6
        for k in range(n):
            d = np.zeros(n)
            d[k] = eps
            Hm[:, k] = -(fiber.forces(X + d.reshape(-1, 3), params) - fiber.forces(X - d.reshape(-1, 3), params)).ravel() / (2 * eps)
        Mob = rpy_mobility(X, a)
        lam = np.linalg.eigvals(Mob @ Hm).real.max()
        dt_star = 2.0 / lam
        growth = []
        for factor in (0.9, 1.1):
            dt = factor * dt_star
            Y = X + 1e-7 * np.random.default_rng(3).standard_normal(X.shape)
            Z = X.copy()  # the unperturbed fiber evolves too: follow the difference
            amp0 = np.abs(Y - Z).max()
            for _ in range(400):
                Y = Y + dt * (Mob @ fiber.forces(Y, params).ravel()).reshape(-1, 3)
                Z = Z + dt * (Mob @ fiber.forces(Z, params).ravel()).reshape(-1, 3)
            growth.append(np.abs(Y - Z).max() / amp0)
        const = dt_star * K / H**2 if mode == "stretching" else dt_star * E / H**4
        reported = 140.0 if mode == "stretching" else 70.0
        rows.append([mode, f"{frac} h", dt_star, const, reported, growth[0], growth[1]])
    return rows


def main():
    notes = (
        "Forces with alignment (`Q_mid` given) unless marked elastic. `reused` is the time-step path: "
        "`_engine.FiberMechanics.forces_into` (Rust buffers held, output written into a given array, "
        "no allocation); `allocating` is `_engine.fiber_forces` (fresh buffers and output per call); "
        "`API` is `activefiber.fiber.forces` with its argument checks; NumPy is a vectorized "
        "implementation of the same discrete forces (max rel diff against it in the last column). "
        "Fastest of 20 calls. "
        f"Fibers are random walks with Δs = h/2 (h = 2.4/64), stretched by up to 1%. Load average at "
        f"start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (the machine is shared)."
    )
    text = header("Fiber mechanics", notes) + "\n## Force evaluation\n\n"
    text += table(["M", "threads", "elastic reused ms", "reused ms", "allocating ms", "API ms", "NumPy ms",
                   "NumPy/reused", "max rel diff"],
                  force_rows())
    text += (
        "\n## Relaxation of the paper-size fiber (64³ scene)\n\n"
        "h = 2.4/64, r_h = 1.4685 h (6-point kernel), φ = 0.15, so L = φ(4π/3)/(π r_h²); "
        "E = 1e-4, K = 10, β = 0; random walk (seed 0) in the unit sphere, then `fiber.relax` with "
        "its defaults (ε = 0.01 K Δs³, cut-off 2Δs, Δt = 0.9 Δs/(2K), 5000 steps). Distances in "
        "units of Δs; min distance is between points |i-j| ≥ 2 (capped at the cut-off 2Δs).\n\n"
    )
    text += table(["Δs", "M", "L", "walk ms", "relax s", "steps", "rejected", "ms/step", "min dist walk",
                   "min dist relaxed", "energy start", "energy end", "bending start", "bending end",
                   "max force end", "stretch min", "stretch max", "max |X|"], relax_rows())
    text += (
        "\n## Explicit-Euler limit with a regularized mobility\n\n"
        "dX/dt = M F with the RPY mobility of blobs of radius r_h = 1.4685 h (free space, viscosity 1) — "
        "a stand-in for the IB mobility S*L⁻¹S of the 6-point kernel, which lives in the `ib` crate. "
        "Δt* = 2/λ_max(M·H) for a gently bent fiber of 49 points; the growth columns are the "
        "amplification of a 1e-7 perturbation after 400 steps at 0.9 Δt* and 1.1 Δt* (< 1: decays; ≫ 1: "
        "grows). Stretching rows use K = 10, E = 0; bending rows E = 1e-4, K = 0. The published IB limits "
        "are Δt < 140 h²/K and Δt < 70 h⁴/E (docs/model.md §2.9; the coupled step's own stretching "
        "threshold is lower, benchmarks/results/fiber_dt.md).\n\n"
    )
    text += table(["mode", "Δs", "Δt*", "C = Δt* K/h² or Δt* E/h⁴ (RPY)", "C reported (IB)", "growth at 0.9Δt*",
                   "growth at 1.1Δt*"],
                  stability_rows())
    write("fiber", text)


if __name__ == "__main__":
    main()
