"""Hard cases of the coupled step: does each run keep its invariants, or stop cleanly?

Each case is a scene near the edge of what the model and the step allow: a strong alignment
(β = 0.5), a strongly aligned suspension (s = 0.96 initially), a fiber lying along the wall, the
time step at 0.9 of each fiber scheme's scene limit, and runs of 10⁴ steps. Every `--every`
steps the script checks, on the stepper's state:

- trace Q = 1 (largest |tr Q - 1| over the fluid cells),
- Q feasible (smallest eigenvalue of Q over the fluid cells, >= 0 up to round-off),
- the fiber's stretch (largest |X_s| - 1 over the segments),
- no fiber point outside the sphere (largest |X| / R),

and writes a frame, as a run does (so the scene's `fiber.max_stretch` guard applies); a run that
stops records its error message, which names the step and the field.

Usage: python benchmarks/hard_cases.py [--quick]
Writes results/hard_cases.md.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _common import header, table, write


def sphere_scene(n=32, length=2.8, dt=0.025, steps=800, **changes):
    from activefiber import Scene

    d = Scene.builtin("paper-beta0.2").to_dict()
    d["domain"].update(n=n, length=length)
    d["time"].update(dt=dt, steps=steps, t_end=0.0)
    d["output"].update(path="/tmp/activefiber-hard-case.h5", fields="none", every=10**9, checkpoint_every=10**9)
    for section, values in changes.items():
        d[section].update(values)
    return Scene.from_dict(d)


def periodic_scene(n=16, dt=0.02, steps=10_000, **changes):
    from activefiber import Scene

    d = Scene.builtin("periodic-suspension").to_dict()
    d["domain"].update(n=n)
    d["fiber"].update(enabled=True, length=3.0, relax_steps=200)
    d["suspension"]["beta"] = 0.2
    d["time"].update(dt=dt, steps=steps, t_end=0.0)
    d["output"].update(path="/tmp/activefiber-hard-case.h5", fields="none", every=10**9, checkpoint_every=10**9)
    for section, values in changes.items():
        d[section].update(values)
    return Scene.from_dict(d)


def aligned_q(sim, s0=0.96):
    """Uniaxial Q = s nn + (1 - s) I/3 along z, with s = s0 (scalar order s0)."""
    q = sim.stepper.q()
    q[:] = 0.0
    for c, v in zip(range(6), [(1 - s0) / 3, 0, 0, (1 - s0) / 3, 0, (1 - s0) / 3 + s0]):
        q[c] = v
    return np.ascontiguousarray(q)


def wall_fiber(sim, gap_h=0.25):
    """The scene's fiber moved onto a great circle at ``gap_h`` grid spacings inside the wall."""
    x = sim.stepper.fiber()
    m = len(x)
    d = sim.scene.domain
    r = d.radius - gap_h * d.h
    ds = sim.scene.fiber.ds_over_h * d.h
    theta = 2 * np.arcsin(ds / (2 * r)) * np.arange(m)
    if theta[-1] > 2 * np.pi * 0.95:
        # a long fiber winds as a helix on the sphere
        z = np.linspace(-0.8, 0.8, m) * r
        rho = np.sqrt(r * r - z * z)
        phi = np.concatenate([[0.0], np.cumsum(np.sqrt(np.maximum(ds**2 - np.diff(z) ** 2, 1e-30)) / rho[1:])])
        return np.ascontiguousarray(np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1))
    return np.ascontiguousarray(np.stack([r * np.cos(theta), r * np.sin(theta), np.zeros(m)], axis=1))


def invariants(sim):
    q = sim.stepper.q()
    out = {}
    if q is not None:
        from activefiber.tensors import from_sym6

        inside = sim.stepper.inside()
        q6 = q.reshape(6, -1)
        if inside is not None:
            q6 = q6[:, inside.reshape(-1)]
        full = from_sym6(q6, axis=0)
        out["trace"] = float(np.abs(np.trace(full, axis1=-2, axis2=-1) - 1).max())
        out["eig_min"] = float(np.linalg.eigvalsh(full)[:, 0].min())
        out["s_mean"] = float(((3 * np.linalg.eigvalsh(full)[:, -1] - 1) / 2).mean())
    x = sim.stepper.fiber()
    if x is not None:
        out["stretch"] = float((np.linalg.norm(np.diff(x, axis=0), axis=1) / sim.fiber_params.ds - 1).max())
        if sim.scene.domain.kind == "sphere":
            out["radius"] = float(np.linalg.norm(x, axis=1).max() / sim.scene.domain.radius)
    return out


def run_case(name, scene, prepare=None, every=100):
    from activefiber import Simulation
    from activefiber.errors import NumericalError

    sim = Simulation(scene, overwrite=True).build()
    if prepare is not None:
        prepare(sim)
    worst = {"trace": 0.0, "eig_min": np.inf, "stretch": -np.inf, "radius": 0.0, "s_mean": np.nan}
    projections = 0
    outcome = "ran"
    t0 = time.perf_counter()
    total = scene.time.total_steps()
    try:
        while sim.stepper.step < total:
            sim.stepper.run(min(every, total - sim.stepper.step))
            sim.write_frame()  # as a run does: a frame, and the fiber.max_stretch guard
            projections += sim.last_diagnostics["closure_projections"]
            inv = invariants(sim)
            for key, pick in (("trace", max), ("eig_min", min), ("stretch", max), ("radius", max)):
                if key in inv:
                    worst[key] = pick(worst[key], inv[key])
            worst["s_mean"] = inv.get("s_mean", np.nan)
    except NumericalError as e:
        outcome = "stopped: " + str(e).replace("|", "\\|")
    wall = time.perf_counter() - t0
    steps = sim.stepper.step
    sim.writer.close()
    return [name, steps, outcome, worst["trace"], worst["eig_min"], worst["s_mean"],
            worst["stretch"] if np.isfinite(worst["stretch"]) else "-", worst["radius"] or "-", projections, wall]


def cases(quick: bool):
    def limit(scene, scheme):
        s = sphere_scene(n=scene[0], length=scene[1], time={"fiber_scheme": scheme, "allow_unstable_dt": True})
        return s.fiber_dt_limit()

    long = 2000 if quick else 10_000
    steps = 200 if quick else 800
    yield "β = 0.5, n = 32, dt = 0.025", sphere_scene(steps=steps, suspension={"beta": 0.5}), None
    yield "s = 0.96 initially (uniaxial along z), n = 32", sphere_scene(steps=steps), \
        lambda sim: sim.stepper.set_state(0, 0.0, aligned_q(sim), sim.stepper.fiber())
    yield "fiber along the wall (h/4 inside), n = 32", sphere_scene(steps=steps), \
        lambda sim: sim.stepper.set_state(0, 0.0, sim.stepper.q(), wall_fiber(sim))
    for n, length in ((32, 2.8), (48, 2.4)):
        for scheme in ("explicit", "implicit"):
            dt = 0.9 * limit((n, length), scheme)
            k = int(round(20.0 / dt)) if not quick else 200
            yield (f"{scheme}, dt = 0.9 × scene limit = {dt:.4g}, n = {n}",
                   sphere_scene(n=n, length=length, dt=dt, steps=k, time={"fiber_scheme": scheme, "dt": dt, "steps": k}), None)
    yield f"periodic n = 16 with a fiber, {long} steps of dt = 0.02", periodic_scene(steps=long), None
    yield (f"periodic n = 16 with a fiber of K = 100, {long} steps of dt = 0.02",
           periodic_scene(steps=long, fiber={"enabled": True, "length": 3.0, "relax_steps": 200, "K": 100.0}), None)
    yield (f"sphere n = 24, {long} steps of dt = 0.05 (implicit)",
           sphere_scene(n=24, length=3.0, dt=0.05, steps=long, time={"fiber_scheme": "implicit"}), None)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke test of the script)")
    args = ap.parse_args()
    import activefiber

    activefiber.set_num_threads(2)
    rows = []
    for name, scene, prepare in cases(args.quick):
        rows.append(run_case(name, scene, prepare))
        print(rows[-1], flush=True)
    text = header("Hard cases: invariants held or a clean stop", __doc__.split("\n\n")[1]) + "\n" + table(
        ["case", "steps", "outcome", "max abs(tr Q - 1)", "min eig Q", "mean s (last)", "max stretch",
         "max abs(X)/R", "closure projections", "wall (s)"], rows)
    write("hard_cases_quick" if args.quick else "hard_cases", text)


if __name__ == "__main__":
    main()
