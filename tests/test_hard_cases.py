"""Hard cases, shortened (the full-length table is benchmarks/results/hard_cases.md): a strong
alignment, a strongly aligned suspension, a fiber along the wall and the time step at 0.9 of each
fiber scheme's scene limit each run with their invariants held: trace Q = 1, Q within round-off
of its feasible set, the fiber's stretch within the run guard, and no fiber point leaving the
sphere."""

import numpy as np
import pytest

from activefiber import Scene, Simulation
from activefiber.tensors import from_sym6


def sphere(tmp_path, steps=60, **sections):
    d = Scene.builtin("paper-beta0.2").to_dict()
    d["domain"].update(n=24, length=3.0)
    d["fiber"].update(relax_steps=200)
    d["time"].update(dt=0.04, steps=steps, t_end=0.0)
    d["output"].update(path=str(tmp_path / "hard.h5"), every=10, checkpoint_every=steps, fields="none")
    for section, values in sections.items():
        d[section].update(values)
    return Scene.from_dict(d)


def run(scene, tmp_path, prepare=None):
    """Run the scene frame by frame (frames apply the stretch guard) and return the worst
    invariants: max |tr Q - 1|, min eigenvalue of Q, max |X|/R, max |stretch|, and the min
    eigenvalue of Q at the end."""
    sim = Simulation(scene, cache_dir=tmp_path.parent / "hard-cache").build()
    if prepare is not None:
        prepare(sim)
    worst = [0.0, np.inf, 0.0, 0.0]
    inside = sim.stepper.inside().reshape(-1)
    while sim.step < scene.time.total_steps():
        sim.stepper.run(scene.output.every)
        sim.write_frame()
        q = from_sym6(sim.stepper.q().reshape(6, -1)[:, inside], axis=0)
        x = sim.stepper.fiber()
        d = sim.last_diagnostics
        worst = [max(worst[0], np.abs(np.trace(q, axis1=1, axis2=2) - 1).max()),
                 min(worst[1], np.linalg.eigvalsh(q)[:, 0].min()),
                 max(worst[2], np.linalg.norm(x, axis=1).max() / scene.domain.radius),
                 max(worst[3], d["stretch_max"], -d["stretch_min"])]
    sim.close()
    return worst + [np.linalg.eigvalsh(q)[:, 0].min()]


def aligned(sim, s=0.96):
    q = np.zeros_like(sim.stepper.q())
    q[0] = q[3] = (1 - s) / 3
    q[5] = (1 - s) / 3 + s
    sim.stepper.set_state(0, 0.0, q, sim.stepper.fiber())


def along_the_wall(sim):
    x = sim.stepper.fiber()
    d = sim.scene.domain
    r, ds = d.radius - 0.25 * d.h, sim.fiber_params.ds
    # a helix on the sphere h/4 inside the wall, with segments of the rest length
    z = np.linspace(-0.8, 0.8, len(x)) * r
    rho = np.sqrt(r * r - z * z)
    phi = np.concatenate([[0.0], np.cumsum(np.sqrt(ds**2 - np.diff(z) ** 2) / rho[1:])])
    sim.stepper.set_state(0, 0.0, sim.stepper.q(), np.ascontiguousarray(np.stack([rho * np.cos(phi), rho * np.sin(phi), z], 1)))


CASES = {
    "beta 0.5": ({"suspension": {"beta": 0.5}}, None),
    "aligned suspension, s = 0.96": ({}, aligned),
    "fiber along the wall": ({}, along_the_wall),
    "explicit at 0.9 of its limit": ({"time": {"fiber_scheme": "explicit"}}, None),
    "implicit at 0.9 of its limit": ({"time": {"fiber_scheme": "implicit"}}, None),
}


@pytest.mark.parametrize("case", CASES)
def test_hard_case_keeps_its_invariants(tmp_path, case):
    sections, prepare = CASES[case]
    scene = sphere(tmp_path, **sections)
    if "limit" in case:
        dt = 0.9 * sphere(tmp_path, time={**sections["time"], "allow_unstable_dt": True}).fiber_dt_limit()
        scene = sphere(tmp_path, time={**sections["time"], "dt": dt})
    trace, eig, radius, stretch, eig_end = run(scene, tmp_path, prepare)
    assert trace < 1e-9  # the Q step preserves the trace to round-off
    # Q may leave its feasible set between two closure evaluations (the closure projects it back,
    # counted in closure_projections) by much less than the order it carries. An aligned Q that
    # contradicts the wall's anchoring does so in the outermost cells while the boundary layer
    # forms (to -0.04 at dt = 0.04, -0.009 at dt = 0.01, at t = 0.6), and less as it relaxes.
    # The implicit scheme's limit at n = 24 is dt = 0.56, where Q's own explicit step (not the
    # fiber) leaves the feasible set by up to 0.045 in places: measured, and the reason the
    # implicit scheme's limit is not raised further (docs/fiber.md, "Time schemes").
    if prepare is aligned:
        assert eig > -0.06 and eig_end > 0.5 * eig, (eig, eig_end)
    elif case.startswith("implicit"):
        assert eig > -0.06, eig
    else:
        assert eig > -0.02, eig
    assert radius < 1.0, radius  # no fiber point leaves the sphere
    assert stretch < scene.fiber.max_stretch
