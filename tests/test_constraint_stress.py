"""The full suspension model in a periodic box: the constraint stress σ_b S_B(Q):E and the
steric alignment 4ζ (Q·Q − S_B(Q):Q), with the Bingham closure (docs/model.md §1.2, §1.3)."""

import numpy as np
import pytest

from activefiber import NumericalError, Scene, SceneError, Simulation, closure, stability

N = 16


def suspension_sim(tmp_path, name, dt=0.02, **suspension):
    scene = Scene.from_dict({
        "domain": {"kind": "periodic", "n": N, "length": 2 * np.pi},
        "suspension": {"perturbation": 0.0, **suspension},
        "fiber": {"enabled": False},
        "time": {"dt": dt, "steps": 1},
        "output": {"path": str(tmp_path / f"{name}.h5"), "every": 1, "fields": "none"},
    })
    return scene, Simulation(scene, cache_dir=False).build()


def shear_mode_rate(tmp_path, sigma_a, sigma_b, D_R, dt=0.02, steps=60):
    """Semi-discrete growth rate of the shear mode Q_xy = ε cos x, and the flow iterations.

    The rate is recovered exactly from the per-step amplification g of forward Euler
    (`g = 1 + dt a` with D_T = 0), so only the grid's error remains; the grid's symbols of the
    mode cos x are those of the continuum with the couplings scaled by c² = cos²(h/2)
    (tests of the engine: crates/engine/tests/linear_growth.rs)."""
    scene, sim = suspension_sim(tmp_path, f"mode{sigma_a}_{sigma_b}_{D_R}", dt=dt, sigma_a=sigma_a, sigma_b=sigma_b, D_R=D_R, D_T=0.0)
    x = (np.arange(N) + 0.5) * scene.domain.h - np.pi
    basis = np.cos(x)[:, None, None]
    q = sim.stepper.q()
    q[1] += 1e-6 * basis
    sim.stepper.set_state(0, 0.0, np.ascontiguousarray(q))
    amp0 = np.sum(sim.stepper.q()[1] * basis)
    sim.stepper.run(steps)
    amp1 = np.sum(sim.stepper.q()[1] * basis)
    iterations = sim.stepper.diagnostics().get("flow_iterations")
    sim.close()
    g = (amp1 / amp0) ** (1.0 / steps)
    c2 = np.cos(scene.domain.h / 2) ** 2
    predicted = stability.growth_rate(0.0, D_R, [1.0, 0.0, 0.0], sigma_a=sigma_a * c2, sigma_b=sigma_b * c2)
    return (g - 1.0) / dt, predicted, iterations


@pytest.mark.parametrize("sigma_b", [0.5, 1.0, 2.0])
def test_growth_rate_from_isotropy_matches_the_stability_module(tmp_path, sigma_b):
    rate, predicted, iterations = shear_mode_rate(tmp_path, -1.0, sigma_b, 1e-3)
    print(f"sigma_b = {sigma_b}: measured {rate:.9f} predicted {predicted:.9f} flow iterations/step {iterations / 60:.2f}")
    assert predicted > 0.15
    assert abs(rate - predicted) < 1e-3 * predicted, (rate, predicted)
    # the dilute rate differs by far more than the tolerance: the test sees σ_b
    dilute = stability.growth_rate(0.0, 1e-3, [1.0, 0.0, 0.0], sigma_a=-np.cos(np.pi / N) ** 2)
    assert abs(dilute - predicted) > 20e-3 * predicted
    # and the continuum rate within the grid's error
    assert abs(rate - stability.isotropic_growth_rate(1e-3, sigma_b)) < 0.05 * rate
    assert 60 <= iterations <= 60 * 10


def test_isotropic_threshold_moves_as_the_stability_module_predicts(tmp_path):
    # the grid lowers the threshold by c² ≈ 0.96 at n = 16: bracket it by 8%
    threshold = stability.isotropic_threshold(1.0)
    assert threshold == pytest.approx(1 / 32)
    grows, _, _ = shear_mode_rate(tmp_path, -1.0, 1.0, 0.92 * threshold, dt=0.05, steps=20)
    decays, _, _ = shear_mode_rate(tmp_path, -1.0, 1.0, 1.08 * threshold, dt=0.05, steps=20)
    assert grows > 0 > decays


def test_contractile_suspension_with_constraint_stress_stays_stable(tmp_path):
    # every mode decays (growth_rate: the slowest, -6 D_R); the shear mode at its own eigenvalue
    rate, slowest, _ = shear_mode_rate(tmp_path, 1.0, 1.0, 1e-3)
    c2 = np.cos(np.pi / N) ** 2
    modes = np.real(stability.spectrum(0.0, 1e-3, [1.0, 0.0, 0.0], sigma_a=c2, sigma_b=c2))
    shear = modes[np.argmin(np.abs(modes - rate))]
    assert slowest < 0 and rate < 0
    assert abs(rate - shear) < 1e-3 * abs(shear) and shear < -0.15, (rate, modes)


def test_steric_term_of_a_uniform_q_matches_the_closure(tmp_path):
    zeta, dt = 0.7, 0.01
    Q = np.array([[0.5, 0.08, -0.03], [0.08, 0.3, 0.05], [-0.03, 0.05, 0.2]])
    comps = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
    q0 = np.ascontiguousarray(np.broadcast_to(np.array([Q[c] for c in comps])[:, None, None, None], (6, N, N, N)))
    after = {}
    for z in (0.0, zeta):
        _, sim = suspension_sim(tmp_path, f"steric{z}", dt=dt, zeta=z, sigma_b=0.5, D_R=0.1)
        sim.stepper.set_state(0, 0.0, q0)
        sim.stepper.run(1)
        after[z] = sim.stepper.q()
        assert np.abs(sim.stepper.velocity()).max() < 1e-14  # a uniform stress drives no flow
        sim.close()
    W = Q @ Q - closure.contract(Q, Q)
    measured = (after[zeta] - after[0.0])[:, 3, 5, 7] / dt
    np.testing.assert_allclose(measured, 4 * zeta * np.array([W[c] for c in comps]), rtol=1e-9, atol=1e-13)
    assert np.abs(W).max() > 1e-3  # the term is not trivially zero at this Q


@pytest.mark.parametrize("name", ["sigma_b", "zeta"])
def test_negative_values_are_refused_naming_the_field(name):
    with pytest.raises(SceneError, match=f"suspension.{name} = -0.1: allowed: >= 0"):
        Scene.from_dict({"domain": {"kind": "periodic"}, "suspension": {name: -0.1}})


@pytest.mark.parametrize("name", ["sigma_b", "zeta"])
def test_sphere_scene_refuses_the_full_model_naming_the_field(name):
    with pytest.raises(SceneError, match=f"suspension.{name} = 0.2: is implemented in a periodic box only"):
        Scene.from_dict({"domain": {"kind": "sphere"}, "suspension": {name: 0.2}})


def test_flow_that_does_not_converge_is_a_numerical_error_naming_the_step(tmp_path):
    # Q aligned at 45° in the xy plane couples the shear mode u_y(x) through S_xyxy ≈ 0.2: with
    # σ_b = 50 the iteration's factor is about (σ_b/15 - 50 · 0.2)/(1 + σ_b/15) < -1, it diverges
    scene, sim = suspension_sim(tmp_path, "diverge", sigma_b=50.0, D_R=0.0)
    x = (np.arange(N) + 0.5) * scene.domain.h - np.pi
    q = np.zeros((6, N, N, N))
    q[0], q[3], q[5] = 0.475, 0.475, 0.05
    q[1] = 0.425 + 0.01 * np.cos(x)[:, None, None]
    sim.stepper.set_state(0, 0.0, q)
    with pytest.raises(NumericalError, match="did not converge at step 1"):
        sim.stepper.run(3)
    sim.close()
