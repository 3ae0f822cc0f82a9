"""Why the implicit fiber step is biased: the true mobility against the local model, mode by mode,
and the one-step error of the implicit step and of its variants against a converged explicit
reference, per mode along the arclength.

On a fiber state of the paper's sphere scene at n = 48 (β = 0.2, seed 0, an explicit run to
t = T0):

1. **Mobility.** For cosine modes `f_p = cos(k s_p) e_p` along the arclength on a window of the
   fiber (`e_p` the local tangent or a local normal), the true mobility is the Rayleigh quotient
   `<f, M f>/<f, f>` with `M f = S*[L_c⁻¹ S[f]]` (spread on faces, the constrained Stokes solve
   through the sphere, interpolate), and the local model's is `<f, M_loc f>/<f, f>` with the
   engine's `M_loc⁻¹ = (Δs/a)(I + (ℓ/Δs)² G)` (a and ℓ measured as the engine does, times its
   packing margin 2). Windows: the most isolated and the most packed stretch of 128 points
   (neighbours of other strands within 3h counted), and the whole fiber.
2. **One-step error.** From the state, one step of Δt: the engine's implicit step; its numpy
   replica (checked against it); the same linearly implicit step with the *true* mobility
   (`(I + Δt M H) ΔX = Δt v`, by GMRES right-preconditioned with the local step: "exact M");
   Crank-Nicolson variants of both (`Δt/2` in the matrix); and the frozen-flow motion
   `dX/dt = vⁿ + Mⁿ (F(X) − Fⁿ)` integrated in 32 explicit substeps (the error of freezing the
   active flow and the geometry, which any one-solve-per-step scheme makes). Reference: the
   engine's explicit step at Δt/32 (its own error estimated against Δt/16). Errors are
   projected on cosine modes of the whole fiber, tangential and normal parts.

If the true-mobility step is close to the reference where the local one is far, the bias is the
mismatch `M − M_loc`; if both are equally far, it is the backward-Euler filter itself.

Usage: python benchmarks/implicit_diagnosis.py [--t0 2] [--dir /work/runs/fibersteps/diagnosis]
Writes results/implicit_diagnosis.md and results/implicit_diagnosis.png.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from _common import RESULTS, header, table, write

N_GRID, LENGTH = 48, 2.4
DTS = (1 / 12,)
REFERENCE_SUBSTEPS = (16, 32)
WINDOW = 128
MODES = (2, 4, 8, 16, 24, 32, 48, 64, 96)
PACKING_MARGIN = 2.0  # activefiber_engine::line_mobility::PACKING_MARGIN
BANDS = (0.0, 0.1, 0.2, 0.4, 0.8, 1.6, 7.0)  # kh


def scene(dt: float, scheme: str, t_end: float, path: str):
    from activefiber import Scene

    d = Scene.builtin("paper-beta0.2").to_dict()
    d["domain"].update(n=N_GRID, length=LENGTH)
    d["time"].update(dt=dt, t_end=t_end, fiber_scheme=scheme)
    every = max(1, round(1.0 / dt))
    d["output"].update(path=path, every=every, checkpoint_every=10 * every, fields="none")
    return Scene.from_dict(d).validate()


def initial_state(t0: float, outdir: Path, cache: Path) -> dict:
    """The state of an explicit run (dt = 0.01) at t0, kept in outdir/state-t0.npz."""
    path = outdir / f"state-t{t0:g}.npz"
    if not path.exists():
        from activefiber import Simulation

        sim = Simulation(scene(0.01, "explicit", t0, str(outdir / f"explicit-t{t0:g}.h5")), overwrite=True,
                         cache_dir=cache).build()
        sim.run()
        np.savez(path, x=sim.stepper.fiber(), q=sim.stepper.q(), r_h=sim.r_h)
        sim.close()
    z = np.load(path)
    return {"x": z["x"], "q": z["q"], "r_h": float(z["r_h"])}


class Steps:
    """Engine steppers started from the state (one per dt and scheme)."""

    def __init__(self, state: dict, cache: Path):
        from activefiber import _engine
        from activefiber.closure import engine_closure

        self.state, self.cache, self.closure, self.engine = state, cache, engine_closure(), _engine

    def run(self, dt: float, scheme: str, steps: int, first=None):
        st = self.engine.Stepper(scene(dt, scheme, 1.0, "/dev/null"), self.state["q"], self.state["x"], None,
                                 self.closure, r_h=self.state["r_h"], cache_dir=str(self.cache))
        st.run(1)
        if first is not None:
            first.append(st.fiber().copy())
        if steps > 1:
            st.run(steps - 1)
        return st.fiber().copy()


class Mobility:
    """The true mobility of the fiber's points, `M f = S*[L_c⁻¹ S[f]]`, at fixed positions."""

    def __init__(self, x: np.ndarray, cache: Path):
        from activefiber.grid import PeriodicGrid, SphereDomain
        from activefiber.ib import Spreader

        self.grid = PeriodicGrid(N_GRID, LENGTH)
        self.domain = SphereDomain(self.grid, radius=1.0, cache_dir=str(cache))
        self.spreader = Spreader(self.grid, "faces", points=x)
        self.solves = 0

    def __call__(self, f: np.ndarray) -> np.ndarray:
        u, _ = self.domain.solve_stokes(self.spreader.spread(np.ascontiguousarray(f.reshape(-1, 3))))
        self.solves += 1
        return self.spreader.interpolate(u).reshape(f.shape)


def local_model(h: float) -> tuple[float, float]:
    """(a, ℓ) of the engine's local mobility (`activefiber_engine::local_mobility`), measured the
    same way: a line of points in a periodic box of side 32 h, modes 1 and 3."""
    from activefiber.grid import PeriodicGrid

    box, ds = 32, 0.5
    g = PeriodicGrid(box, float(box))
    p = np.arange(int(box / ds)) * ds + 0.3 - 0.5 * box
    x = np.stack([p, np.full_like(p, 0.37), np.full_like(p, -0.21)], axis=1)
    mu = []
    for j in (1, 3):
        k = 2 * np.pi * j / box
        f = np.zeros_like(x)
        f[:, 0] = np.cos(k * x[:, 0])
        u, _ = g.solve_stokes(g.spread(x, f, kind="faces"))
        v = g.interpolate(u, x, kind="faces")
        mu.append((k, ds * np.dot(f[:, 0], v[:, 0]) / np.dot(f[:, 0], f[:, 0])))
    (k1, m1), (k2, m2) = mu
    r = m1 / m2
    ell2 = (r - 1) / (k2 * k2 - r * k1 * k1)
    return PACKING_MARGIN * m1 * (1 + k1 * k1 * ell2), np.sqrt(ell2) * h


def inverse_local_mobility(n: int, ds: float, a: float, ell: float) -> np.ndarray:
    """Dense `M_loc⁻¹ = (Δs/a)(I + (ℓ/Δs)² G)` on the flat `[x0 y0 z0 x1 …]` layout."""
    c2 = (ell / ds) ** 2
    g = np.diag(np.r_[1.0, np.full(n - 2, 2.0), 1.0]) - np.eye(n, k=1) - np.eye(n, k=-1)
    return np.kron((ds / a) * (np.eye(n) + c2 * g), np.eye(3))


def hessian(x: np.ndarray, e: float, k: float, ds: float) -> np.ndarray:
    """Dense Hessian of the implicit step (`crates/fiber/src/implicit.rs`): stretching with the
    transverse part of compressed segments dropped, plus the exact bending Hessian."""
    n = len(x)
    h = np.zeros((3 * n, 3 * n))
    d = x[1:] - x[:-1]
    length = np.linalg.norm(d, axis=1)
    t = d / length[:, None]
    tension = np.maximum(0.0, 1 - ds / length)
    tt = t[:, :, None] * t[:, None, :]
    b = (k / ds) * (tt + tension[:, None, None] * (np.eye(3) - tt))
    m = np.arange(n - 1)
    for i in range(3):
        for j in range(3):
            for (ro, co, sign) in ((0, 0, 1), (1, 1, 1), (0, 1, -1), (1, 0, -1)):
                h[3 * (m + ro) + i, 3 * (m + co) + j] += sign * b[:, i, j]
    w = np.array([1.0, -2.0, 1.0])
    bend = np.zeros((n, n))
    for a in range(3):
        for c in range(3):
            kk = np.arange(1, n - 1)
            bend[kk - 1 + a, kk - 1 + c] += (e / ds**3) * w[a] * w[c]
    return h + np.kron(bend, np.eye(3))


class BandedSPD:
    """Cholesky factor of a symmetric positive definite matrix of half-bandwidth `w` (the implicit
    step's matrix has w = 8), so the preconditioner costs O(M) per application."""

    def __init__(self, a: np.ndarray, w: int = 8):
        size = len(a)
        self.w, self.l = w, np.zeros((size, w + 1))  # l[i, d] = L(i, i - d)
        for i in range(size):
            for j in range(max(0, i - w), i + 1):
                k = np.arange(max(0, i - w), j)
                s = a[i, j] - np.dot(self.l[i, i - k], self.l[j, j - k])
                self.l[i, i - j] = s / self.l[j, 0] if j < i else np.sqrt(s)

    def solve(self, b: np.ndarray) -> np.ndarray:
        size, w, l = len(b), self.w, self.l
        y = np.array(b, dtype=float)
        for i in range(size):
            k = np.arange(max(0, i - w), i)
            y[i] = (y[i] - np.dot(l[i, i - k], y[k])) / l[i, 0]
        for i in range(size - 1, -1, -1):
            k = np.arange(i + 1, min(size, i + w + 1))
            y[i] = (y[i] - np.dot(l[k, k - i], y[k])) / l[i, 0]
        return y


def gmres(apply, b: np.ndarray, precondition, tol: float = 1e-10, maxiter: int = 200):
    """Right-preconditioned GMRES (no restart): solves `A P y = b`, returns `x = P y` and the
    iterations and relative residual."""
    beta = np.linalg.norm(b)
    v = [b / beta]
    hess = np.zeros((maxiter + 1, maxiter))
    z = []
    for j in range(maxiter):
        z.append(precondition(v[j]))
        w = apply(z[j])
        for i in range(j + 1):
            hess[i, j] = np.dot(w, v[i])
            w = w - hess[i, j] * v[i]
        hess[j + 1, j] = np.linalg.norm(w)
        e1 = np.zeros(j + 2)
        e1[0] = beta
        y, *_ = np.linalg.lstsq(hess[: j + 2, : j + 1], e1, rcond=None)
        res = np.linalg.norm(hess[: j + 2, : j + 1] @ y - e1) / beta
        if res < tol or hess[j + 1, j] == 0:
            break
        v.append(w / hess[j + 1, j])
    return sum(yi * zi for yi, zi in zip(y, z)), j + 1, res


def point_tangents(x: np.ndarray) -> np.ndarray:
    d = x[1:] - x[:-1]
    t = np.zeros_like(x)
    t[:-1] += d
    t[1:] += d
    return t / np.linalg.norm(t, axis=1)[:, None]


def point_normals(t: np.ndarray) -> np.ndarray:
    b = np.array([0.267, 0.535, 0.802])
    n = b - (t @ b)[:, None] * t
    return n / np.linalg.norm(n, axis=1)[:, None]


def neighbour_counts(x: np.ndarray, h: float) -> np.ndarray:
    """Points of other strands (more than 8 points along the fiber away) within 3h of each point."""
    counts = np.zeros(len(x), dtype=int)
    idx = np.arange(len(x))
    for p in range(len(x)):
        r = np.linalg.norm(x - x[p], axis=1)
        counts[p] = np.count_nonzero((r < 3 * h) & (np.abs(idx - p) > 8))
    return counts


def mobility_table(x, mob, minv_dense, h, ds):
    """Rayleigh quotients of M and M_loc for the window modes; returns rows and figure data."""
    n = len(x)
    t, nrm = point_tangents(x), point_normals(point_tangents(x))
    counts = neighbour_counts(x, h)
    window_sums = np.convolve(counts, np.ones(WINDOW), mode="valid")
    starts = {"isolated": int(np.argmin(window_sums)), "packed": int(np.argmax(window_sums))}
    loc = np.linalg.inv(minv_dense[::3, ::3])  # M_loc on one component (the same on each)
    rows, curves = [], {}
    for region, p0 in list(starts.items()) + [("whole fiber", 0)]:
        width = WINDOW if region != "whole fiber" else n
        neighbours = counts[p0:p0 + width].mean()
        for direction, e in (("tangential", t), ("normal", nrm)):
            ratios = []
            for j in MODES if region != "whole fiber" else tuple(round(m * n / WINDOW) for m in MODES):
                s = (np.arange(width) + 0.5) / width
                f = np.zeros_like(x)
                f[p0:p0 + width] = np.cos(np.pi * j * s)[:, None] * e[p0:p0 + width]
                ff = np.vdot(f, f)
                m_true = np.vdot(f, mob(f)) / ff
                m_loc = np.vdot(f, loc @ f) / ff
                kh = np.pi * j / (width * ds) * h
                ratios.append((kh, m_true / m_loc))
                rows.append([region, f"{neighbours:.1f}", direction, j, kh, m_true, m_loc, m_true / m_loc])
            curves[(region, direction)] = ratios
    return rows, curves, starts


def mode_power(e: np.ndarray, t: np.ndarray, h: float) -> dict:
    """Squared amplitudes of the tangential and normal parts of e in cosine modes of the whole
    fiber, summed per kh band."""
    n = len(e)
    et = np.einsum("ij,ij->i", e, t)
    en = e - et[:, None] * t
    j = np.arange(n)
    basis = np.cos(np.pi * np.outer(j, np.arange(n) + 0.5) / n) * np.sqrt(2.0 / n)
    basis[0] /= np.sqrt(2.0)
    kh = 2 * np.pi * j / n  # k = πj/(n Δs) with Δs = h/2
    pt = (basis @ et) ** 2
    pn = ((basis @ en) ** 2).sum(axis=1)
    out = {}
    for lo, hi in zip(BANDS[:-1], BANDS[1:]):
        sel = (kh >= lo) & (kh < hi)
        out[(lo, hi)] = (pt[sel].sum(), pn[sel].sum())
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--t0", type=float, default=2.0)
    ap.add_argument("--dir", default="/work/runs/fibersteps/diagnosis")
    args = ap.parse_args()
    outdir = Path(args.dir)
    outdir.mkdir(parents=True, exist_ok=True)
    cache = outdir / "cache"
    from activefiber import _engine, set_num_threads

    set_num_threads(int(os.environ.get("ACTIVEFIBER_NUM_THREADS", "2")))
    t_start = time.perf_counter()
    state = initial_state(args.t0, outdir, cache)
    sc = scene(DTS[0], "implicit", 1.0, "/dev/null")
    h, e_mod, k_mod = sc.domain.h, sc.fiber.E, sc.fiber.K
    ds = sc.fiber.ds_over_h * h
    x0 = state["x"]
    n = len(x0)
    mob = Mobility(x0, cache)
    a, ell = local_model(h)
    minv = inverse_local_mobility(n, ds, a, ell)
    hess = hessian(x0, e_mod, k_mod, ds)
    print(f"state: {n} points, a = {a:.4f}, ell = {ell / h:.3f} h; {time.perf_counter() - t_start:.0f} s", flush=True)

    mob_rows, curves, starts = mobility_table(x0, mob, minv, h, ds)
    print(table(["region", "neighbours", "direction", "j", "kh", "M", "M_loc", "M/M_loc"], mob_rows), flush=True)

    steps = Steps(state, cache)
    t = point_tangents(x0)
    f0, _ = _engine.fiber_forces(x0, None, e_mod, k_mod, 0.0, ds)
    err_rows, spectra, summary = [], {}, []
    for dt in DTS:
        first = []
        refs = {m: steps.run(dt / m, "explicit", m, first) for m in REFERENCE_SUBSTEPS}
        v = ((first[-1] - x0) / (dt / REFERENCE_SUBSTEPS[-1])).ravel()
        ref = refs[REFERENCE_SUBSTEPS[-1]] - x0
        dx = {"reference Δt/16": refs[REFERENCE_SUBSTEPS[0]] - x0,
              "implicit (engine)": steps.run(dt, "implicit", 1) - x0}
        iters = {}
        for theta, local, true in ((1.0, "BE, M_loc (replica)", "BE, true M"), (0.5, "CN, M_loc", "CN, true M")):
            factor = BandedSPD(minv + theta * dt * hess)  # (I + θΔt M_loc H)⁻¹ = factor⁻¹ M_loc⁻¹
            dx[local] = factor.solve(dt * minv @ v).reshape(-1, 3)
            sol, it, res = gmres(lambda z: z + theta * dt * mob((hess @ z).reshape(-1, 3)).ravel(), dt * v,
                                 lambda r: factor.solve(minv @ r))
            dx[true] = sol.reshape(-1, 3)
            iters[true] = (it, res)
        # frozen flow and mobility, exact elastic forces: dX/dt = vⁿ + Mⁿ (F(X) − Fⁿ)
        x = x0.copy()
        sub = 32
        for _ in range(sub):
            f, _ = _engine.fiber_forces(x, None, e_mod, k_mod, 0.0, ds)
            x = x + (dt / sub) * (v.reshape(-1, 3) + mob(f - f0))
        dx["frozen flow, exact"] = x - x0
        ref_norm = np.linalg.norm(ref)
        spectra[dt] = {"reference step": mode_power(ref, t, h)}
        for name, d in dx.items():
            err = d - ref
            spectra[dt][name] = mode_power(err, t, h)
            per = {}
            for region, p0 in starts.items():
                sl = slice(p0, p0 + WINDOW)
                per[region] = np.linalg.norm(err[sl]) / np.linalg.norm(ref[sl])
            et = np.einsum("ij,ij->i", err, t)
            it = iters.get(name)
            err_rows.append([f"{dt:.4g}", name, np.linalg.norm(err) / ref_norm,
                             np.linalg.norm(et) / ref_norm, np.linalg.norm(err - et[:, None] * t) / ref_norm,
                             per["isolated"], per["packed"], f"{it[0]} ({it[1]:.0e})" if it else "-"])
        print(table(["dt", "step", "error", "tangential", "normal", "isolated", "packed", "GMRES its"],
                    [r for r in err_rows if r[0] == f"{dt:.4g}"]), flush=True)
    band_rows = []
    for dt in DTS:
        for name, bands in spectra[dt].items():
            total = sum(p for pair in spectra[dt]["reference step"].values() for p in pair)
            band_rows.append([f"{dt:.4g}", name] + [f"{np.sqrt(bt / total):.2g} / {np.sqrt(bn / total):.2g}"
                                                   for bt, bn in bands.values()])
    wall = time.perf_counter() - t_start
    figure(curves, spectra)
    notes = (f"State: the paper's sphere scene at n = {N_GRID} (box {LENGTH}), β = 0.2, seed 0, explicit run "
             f"(dt = 0.01) to t = {args.t0:g}; {n} points, Δs = h/2. Local model a = {a:.4f} (with the margin "
             f"{PACKING_MARGIN:g}), ℓ = {ell / h:.3f} h. Windows of {WINDOW} points (3.2 of arclength); 'neighbours' "
             f"is the mean number of points of other strands within 3h. Mode j of a window of w points: "
             f"cos(πj(p + 1/2)/w) times the local tangent or a local normal; kh = πj h/(wΔs). "
             f"{mob.solves} constrained Stokes solves; {wall:.0f} s in all on "
             f"{os.environ.get('ACTIVEFIBER_NUM_THREADS', '2')} threads (load {os.getloadavg()[0]:.1f}).")
    text = header("Diagnosis of the implicit fiber step: mobility mismatch and one-step error per mode", notes)
    text += "\n## True mobility against the local model\n\n" + table(
        ["region", "neighbours", "direction", "j", "kh", "M", "M_loc", "M/M_loc"], mob_rows)
    text += ("\n## One-step error against the explicit reference (Δt/32)\n\nRelative to the reference step's norm; "
             "'tangential'/'normal': the parts of the error along and across the local tangent; 'isolated'/"
             "'packed': the error on those windows relative to the reference step there.\n\n" + table(
                 ["dt", "step", "error", "tangential", "normal", "isolated", "packed", "GMRES its"], err_rows))
    text += ("\n## Error per band of kh (whole-fiber cosine modes)\n\nSquare root of the power in the band "
             "relative to the reference step's total power, tangential / normal.\n\n" + table(
                 ["dt", "step"] + [f"kh {lo:g}–{hi:g}" for lo, hi in zip(BANDS[:-1], BANDS[1:])], band_rows))
    write("implicit_diagnosis", text)


def figure(curves, spectra):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for (region, direction), pts in curves.items():
        kh, r = zip(*pts)
        ax1.semilogx(kh, r, "o-" if direction == "tangential" else "s--", label=f"{region}, {direction}")
    ax1.axhline(1.0, color="k", lw=0.5)
    ax1.set_xlabel("kh")
    ax1.set_ylabel("M / M_loc (Rayleigh quotient)")
    ax1.set_title("true mobility over the local model")
    ax1.legend(fontsize=7)
    dt = max(spectra)
    centres = [np.sqrt(max(lo, 0.05) * hi) for lo, hi in zip(BANDS[:-1], BANDS[1:])]
    total = sum(p for pair in spectra[dt]["reference step"].values() for p in pair)
    for name in ("reference step", "implicit (engine)", "BE, true M", "CN, true M", "CN, M_loc", "frozen flow, exact"):
        amp = [np.sqrt((bt + bn) / total) for bt, bn in spectra[dt][name].values()]
        ax2.loglog(centres, amp, "o-", label=name)
    ax2.set_xlabel("kh (band centre)")
    ax2.set_ylabel("error amplitude / |reference step|")
    ax2.set_title(f"one-step error per band, Δt = {dt:.4g}")
    ax2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(RESULTS / "implicit_diagnosis.png", dpi=120)


if __name__ == "__main__":
    main()
