"""What the adaptive step's controls see in the first step of the paper scene, and why there is
no control on the change of Q (docs/time.md).

The paper's sphere scene (β = 0.2, n = 32, box 2.8) is built once per case and stepped once; the
table gives the change of Q (max over cells and components), the largest change of a segment's
stretch and the Courant number max|u| dt/h of that first step, for each fiber scheme at 0.1 and
0.9 of its stability limit. Then the adaptive step with the ladder's top at 160 h²/K, 5 levels
and max_dstretch = 1e-4 takes its first step: how many substeps it took, undid, and accepted at
the smallest step over the tolerance.

Usage: python benchmarks/adaptive_controls.py   Writes results/adaptive_controls.md.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from _common import header, table, write


def simulation(**time):
    from activefiber import Scene, Simulation

    d = Scene.builtin("paper-beta0.2").to_dict()
    d["domain"].update(n=32, length=2.8)
    d["time"].update(steps=1, t_end=0.0, **time)
    d["output"].update(path=str(Path(tempfile.mkdtemp()) / "c.h5"), fields="none")
    return Simulation(Scene.from_dict(d), cache_dir=str(Path.home() / ".cache" / "activefiber")).build()


def main():
    import activefiber

    activefiber.set_num_threads(1)
    rows = []
    for scheme in ("explicit", "implicit"):
        limit = simulation(fiber_scheme=scheme).scene.fiber_dt_limit()
        for fraction in (0.1, 0.9):
            sim = simulation(fiber_scheme=scheme, dt=fraction * limit)
            st, sc = sim.stepper, sim.scene
            ds = sc.fiber.ds_over_h * sc.domain.h
            q0, x0 = st.q(), st.fiber()
            st.run(1)
            seg = lambda x: np.linalg.norm(np.diff(x, axis=0), axis=1) / ds
            rows.append([scheme, fraction, f"{sc.time.dt:.4g}", f"{np.abs(st.q() - q0).max():.3f}",
                         f"{np.abs(seg(st.fiber()) - seg(x0)).max():.2e}",
                         f"{np.abs(st.velocity()).max() * sc.time.dt / sc.domain.h:.2e}"])
            sim.close()
            print(rows[-1], flush=True)
    h = 2.8 / 32
    adaptive = []
    for scheme, c in (("explicit", 160.0), ("implicit", 400.0)):
        sim = simulation(fiber_scheme=scheme, dt=c * h * h / 10.0, adaptive=True, adaptive_levels=5,
                         max_dstretch=1e-4, allow_unstable_dt=True)
        sim.stepper.run(1)
        d = sim.stepper.diagnostics()
        adaptive.append([scheme, c, d["substeps"], d["rejected_steps"], d["forced_steps"], f"{d['dt_min']:.4g}"])
        sim.close()
        print(adaptive[-1], flush=True)
    notes = ("The paper's sphere scene (β = 0.2), n = 32, box 2.8, first step from the relaxed initial fiber and the "
             "perturbed isotropic Q. Q changes by about 0.11 (max norm) in that step whatever the dt: the implicit "
             "diffusion relaxes the boundary layer the wall's anchoring forms almost completely in one step, so a "
             "bound on Q's change does not fall with dt. Second table: the first step of Δt_max at max_dstretch = 1e-4 "
             "with 5 levels (smallest 10 and 25 h²/K): the initial relaxation stays over the tolerance at the smallest "
             "step, which the adaptive step accepts and counts (forced).")
    write("adaptive_controls", header("What the adaptive step's controls see in the first step", notes) + "\n"
          + table(["fiber scheme", "fraction of its limit", "dt", "max |ΔQ|", "max Δ stretch", "max|u| dt/h"], rows)
          + "\n" + table(["fiber scheme", "top C = dt K/h²", "substeps", "undone", "forced", "smallest dt"], adaptive))


if __name__ == "__main__":
    os.environ.setdefault("RAYON_NUM_THREADS", "1")
    main()
