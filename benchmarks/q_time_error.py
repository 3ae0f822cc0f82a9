"""The time-discretisation error of the suspension (Q) step alone, against dt.

Would a second-order scheme for Q (SBDF2) pay at the large steps the implicit fiber scheme
allows? This script measures the first-order IMEX Q step's own time error, with no fiber
(`fiber.enabled = false`: no spreading, no tangent field, the flow driven by the active stress
only), on the paper's sphere scene (`paper-beta0.2`: σ_a = -1, D_T = 5e-4, D_R = 1e-3, ν = 0.1)
on the n = 32 reproduction grid (box 2.8, as `benchmarks/work_precision.py`). Every run starts
from the same Q (the scene's seed) and is stopped at the same horizons T; the state at each T is
compared with a reference run at a much smaller dt:

- Q: the max norm (largest |ΔQ_ij| over the cells inside the sphere, and over those at r < 0.8,
  away from the wall's anchoring layer) and the relative L2 error
  (Frobenius norm over the cells inside, divided by that of the reference's Q − I/3, the part
  of Q that evolves);
- s: the mean over the cells inside of the scalar order (3 λ_max(Q) − 1)/2
  (`activefiber.analysis.suspension_order`, the run files' `order_mean`), signed difference;
- max|u| at T over the cell centres inside (face velocities averaged to the centres), relative
  difference. The stepper's velocity is the last step's, made from Q one step before T, so u(T)
  is the velocity of one more step from Q(T) (a probe step; the state is then restored, so the
  run continues unchanged);
- the observed order log2(e(2dt)/e(dt)) between successive dt of the ladder, and the
  reference's own error by Richardson (first order: its distance to the run at 2× its dt).

CFL = max|u|(T) dt / h. dt = 1/12 (the implicit fiber scheme's step in `docs/fiber.md`) is
run too and tabulated separately. Wall: stepping only (no build, no probes), one thread.

Usage: python benchmarks/q_time_error.py [--horizons 2 10 20 40] [--ref-dt 0.0015625] [--threads 1]
Writes results/q_time_error.md.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import header, table, write

LADDER = (0.2, 0.1, 0.05, 0.025, 0.0125)
IMPLICIT_DT = 1 / 12
N, LENGTH = 32, 2.8
CORE = 0.8  # the interior r < 0.8, away from the wall's anchoring layer
# Frobenius weights of the sym6 components xx, xy, xz, yy, yz, zz (off-diagonals count twice)
FROB = np.array([1.0, 2.0, 2.0, 1.0, 2.0, 1.0])[:, None]
ISO = np.array([1 / 3, 0.0, 0.0, 1 / 3, 0.0, 1 / 3])[:, None]


def scene(dt: float, steps: int):
    from activefiber import Scene

    d = Scene.builtin("paper-beta0.2").to_dict()
    d["domain"].update(n=N, length=LENGTH)
    d["fiber"]["enabled"] = False
    d["time"].update(dt=dt, steps=steps, t_end=0.0)
    d["output"].update(path=str(Path(tempfile.mkdtemp()) / "qerr.h5"), fields="none")
    return Scene.from_dict(d)


def run(dt: float, horizons) -> dict:
    """Q (cells inside, (6, cells)), s, u(T) and the stepping wall time at each horizon."""
    from activefiber import Simulation
    from activefiber.analysis import cell_centers, suspension_order
    from activefiber.simulation import face_to_centre

    marks = [round(t / dt) for t in horizons]
    for t, m in zip(horizons, marks):
        if abs(m * dt - t) > 1e-9 * t:
            raise ValueError(f"dt = {dt:g} does not divide T = {t:g}")
    sim = Simulation(scene(dt, marks[-1]), cache_dir=str(Path.home() / ".cache" / "activefiber")).build()
    st = sim.stepper
    inside = np.asarray(st.inside())
    x = cell_centers(N, LENGTH)
    r = np.sqrt(sum(c**2 for c in np.meshgrid(x, x, x, indexing="ij")))[inside]
    out = {"dt": dt, "states": {}, "projections": 0, "core": r < CORE}
    wall = 0.0
    for t, m in zip(horizons, marks):
        t0 = time.perf_counter()
        st.run(m - st.step)
        wall += time.perf_counter() - t0
        q = np.array(st.q())
        out["projections"] += int(st.diagnostics().get("closure_projections", 0))
        step, now, carried = st.step, st.time, st.carried()
        st.run(1)  # probe: the velocity made from Q(T)
        u = np.linalg.norm(face_to_centre(np.array(st.velocity())), axis=0)[inside]
        st.diagnostics()  # drop the probe's projection count
        st.set_state(step, now, q, carried=carried)
        out["states"][t] = {"q": q[:, inside], "s": float(suspension_order(q, "sym6", 0)[inside].mean()),
                            "umax": float(u.max()), "wall": wall, "steps": m}
    sim.writer.close()
    return out


def errors(a: dict, ref: dict, core) -> dict:
    d = a["q"] - ref["q"]
    dev = ref["q"] - ISO
    return {"q_max": float(np.abs(d).max()), "q_core": float(np.abs(d[:, core]).max()),
            "q_l2": float(np.sqrt((FROB * d**2).sum() / (FROB * dev**2).sum())),
            "ds": a["s"] - ref["s"],
            "du": (a["umax"] - ref["umax"]) / ref["umax"]}


def order(e_coarse, e_fine):
    return f"{math.log2(abs(e_coarse) / abs(e_fine)):.2f}" if e_coarse and e_fine else "-"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--horizons", type=float, nargs="+", default=[2.0, 10.0, 20.0, 40.0])
    ap.add_argument("--ref-dt", type=float, default=0.0015625)
    ap.add_argument("--ladder", type=float, nargs="+", default=list(LADDER))
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    import activefiber
    from activefiber.errors import NumericalError, SceneError

    activefiber.set_num_threads(args.threads)
    start = time.perf_counter()
    horizons = sorted(args.horizons)
    h = LENGTH / N
    runs, dropped = {}, []
    for dt in dict.fromkeys([args.ref_dt, 2 * args.ref_dt, *args.ladder, IMPLICIT_DT]):
        try:
            runs[dt] = run(dt, horizons)
        except (NumericalError, SceneError) as e:
            dropped.append((dt, f"{type(e).__name__}: {str(e).splitlines()[0][:120]}"))
            if dt in (args.ref_dt, 2 * args.ref_dt):
                raise
        else:
            last = runs[dt]["states"][horizons[-1]]
            print(f"dt = {dt:.6g}: {last['steps']} steps, {last['wall']:.1f} s, s(T) = {last['s']:.5f}, "
                  f"max|u|(T) = {last['umax']:.4g}", flush=True)
    ref = runs[args.ref_dt]
    core = ref["core"]
    cols = ["dt", "steps", "wall (s)", "CFL = max|u| dt/h", "err Q max", f"err Q max, r < {CORE:g}", "err Q L2 (rel)", "order Q L2",
            "Δs", "order s", "Δ max|u| (rel)", "order u"]
    sections, implicit_rows = [], []
    ladder = [dt for dt in args.ladder if dt in runs]
    for t in horizons:
        r, sref = ref["states"][t], ref["states"][t]
        est = errors(runs[2 * args.ref_dt]["states"][t], r, core)
        rows = [[f"{args.ref_dt:g} (reference)", r["steps"], f"{r['wall']:.1f}", f"{r['umax'] * args.ref_dt / h:.2g}",
                 f"≈ {est['q_max']:.2e}", f"≈ {est['q_core']:.2e}", f"≈ {est['q_l2']:.2e}", "", f"≈ {abs(est['ds']):.1e}", "",
                 f"≈ {abs(est['du']):.1e}", ""]]
        prev = None
        for dt in [*ladder, 2 * args.ref_dt]:
            st = runs[dt]["states"][t]
            e = errors(st, sref, core)
            orders = [order(prev[k], e[k]) if prev is not None and dt == prev_dt / 2 else "-" for k in ("q_l2", "ds", "du")] \
                if prev is not None else ["-"] * 3
            rows.append([f"{dt:g}", st["steps"], f"{st['wall']:.1f}", f"{st['umax'] * dt / h:.2g}",
                         f"{e['q_max']:.2e}", f"{e['q_core']:.2e}", f"{e['q_l2']:.2e}", orders[0], f"{e['ds']:+.2e}", orders[1],
                         f"{e['du']:+.2e}", orders[2]])
            prev, prev_dt = e, dt
        if IMPLICIT_DT in runs:
            st = runs[IMPLICIT_DT]["states"][t]
            e = errors(st, sref, core)
            # the first-order prediction at 1/12 from the neighbouring ladder runs (linear in dt)
            near = [d for d in ladder if d in (0.1, 0.05)]
            pred = "-"
            if len(near) == 2:
                e1, e2 = (errors(runs[d]["states"][t], sref, core)["ds"] for d in near)
                pred = f"{e2 + (e1 - e2) * (IMPLICIT_DT - near[1]) / (near[0] - near[1]):+.2e}"
            implicit_rows.append([f"{t:g}", st["steps"], f"{st['wall']:.1f}", f"{st['umax'] * IMPLICIT_DT / h:.2g}",
                                  f"{sref['s']:.4f}", f"{st['s']:.4f}", f"{e['ds']:+.2e}", pred,
                                  f"{e['q_max']:.2e}", f"{e['q_core']:.2e}", f"{e['q_l2']:.2e}", f"{e['du']:+.2e}",
                                  f"{sref['umax']:.3g}"])
        sections.append(f"## T = {t:g}: reference s = {sref['s']:.4f}, max|u| = {sref['umax']:.3g}\n\n"
                        + table(cols, rows))
    total = time.perf_counter() - start
    projections = ", ".join(f"{dt:.4g}: {r['projections']}" for dt, r in sorted(runs.items()))
    drop = "; ".join(f"dt = {dt:g} ({why})" for dt, why in dropped) or "none"
    sus = scene(args.ref_dt, 1).suspension
    notes = (f"The paper's sphere scene (`paper-beta0.2`: σ_a = {sus.sigma_a:g}, D_T = {sus.D_T:g}, D_R = {sus.D_R:g}, "
             f"ν = {sus.nu:g}, perturbation {sus.perturbation:g}, seed {sus.seed}) with no fiber (`fiber.enabled = false`), n = {N}, box {LENGTH} (h = {h:.4g}), the same "
             f"initial Q for every run, stopped at T = {', '.join(f'{t:g}' for t in horizons)}. Errors against the run "
             f"at dt = {args.ref_dt:g}, inside the sphere: err Q max = max |ΔQ_ij| (also over the cells at r < {CORE:g} only, away from the wall's "
             "anchoring layer); err Q L2 = ‖ΔQ‖ / ‖Q_ref − I/3‖ "
             "(Frobenius over the cells); Δs = s − s_ref, s the mean scalar order (3 λ_max − 1)/2 over the cells "
             "inside; Δ max|u| relative, u(T) made from Q(T) by a probe step. Orders: log2 of the error ratio "
             "to the next larger dt. The reference row gives its own error estimated by Richardson, first order "
             f"(its distance to the run at dt = {2 * args.ref_dt:g}, the last ladder row). CFL = max|u|(T) dt / h. "
             f"Wall: stepping only, cumulative to T, {args.threads} thread(s), with other work on the machine. "
             f"Dropped dt: {drop}. Closure projections (infeasible Q projected, whole run to the last T) per dt: "
             f"{projections}. Script wall time {total:.0f} s.")
    implicit = ("## dt = 1/12 (the implicit fiber scheme's step of `docs/fiber.md`)\n\n"
                "Δs against the fiber's own first-order bias at this dt (+0.064 in late s_f, +0.03 in early "
                "s_f, `docs/fiber.md`) and the seed-to-seed spread (about 0.01). Predicted Δs: linear in dt "
                "between the dt = 0.1 and 0.05 runs.\n\n"
                + table(["T", "steps", "wall (s)", "CFL", "s_ref", "s", "Δs", "Δs predicted (first order)",
                         "err Q max", f"err Q max, r < {CORE:g}", "err Q L2 (rel)", "Δ max|u| (rel)", "max|u| ref"], implicit_rows))
    write("q_time_error", header("Time error of the suspension (Q) step alone, against dt", notes) + "\n"
          + "\n".join(sections) + "\n" + implicit)


if __name__ == "__main__":
    os.environ.setdefault("RAYON_NUM_THREADS", "1")
    os.environ.setdefault("ACTIVEFIBER_NUM_THREADS", "1")
    main()
