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


def test_flow_that_does_not_converge_is_a_numerical_error_naming_the_step(tmp_path):
    # fully ordered Q with a random director in every cell and σ_b = 1e4: the constraint stress
    # is a viscosity of 0 to ~σ_b/4 whose direction changes from cell to cell, so I − K has
    # eigenvalues from 1 to ~1e3 over many modes, more than 10 Krylov directions resolve
    from activefiber.tensors import SYM_INDEX

    scene, sim = suspension_sim(tmp_path, "diverge", sigma_b=1e4, D_R=0.0)
    d = np.random.default_rng(0).normal(size=(3, N, N, N))
    d /= np.linalg.norm(d, axis=0)
    q = np.stack([0.98 * d[i] * d[j] + (0.02 / 3 if i == j else 0.0) for i, j in SYM_INDEX])
    sim.stepper.set_state(0, 0.0, np.ascontiguousarray(q))
    with pytest.raises(NumericalError, match="did not converge at step 1") as err:
        sim.stepper.run(3)
    assert (err.value.step, err.value.time, err.value.field) == (1, None, "u")
    sim.close()


# ---------------------------------------------------------------------------------------------
# The sphere: the constrained (no-slip) solve inside the fixed point, the stresses masked by χ
# (docs/model.md §2.5, §2.7). The independent side is tests/reference_step.py's NumPy operators,
# the NumPy closure table and SphereDomain's constrained solves (the same cached factors).

SPHERE_N, SPHERE_BOX = 24, 3.0


@pytest.fixture(scope="module")
def sphere_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("sphere_cache")


def sphere_sim(tmp_path, cache, name, steps=2, **suspension):
    scene = Scene.from_dict({
        "domain": {"kind": "sphere", "n": SPHERE_N, "length": SPHERE_BOX},
        "suspension": {"perturbation": 0.05, **suspension},
        "fiber": {"enabled": False},
        "time": {"dt": 0.02, "steps": steps},
        "output": {"path": str(tmp_path / f"{name}.h5"), "every": steps, "fields": "none"},
    })
    return scene, Simulation(scene, cache_dir=cache).build()


def sphere_domain(scene, cache):
    from activefiber.grid import PeriodicGrid, SphereDomain

    d = scene.domain
    return SphereDomain(PeriodicGrid(d.n, d.length), radius=d.radius, marker_spacing=d.marker_spacing,
                        kernel=d.kernel, inset=d.marker_inset, cache_dir=cache)


def numpy_stresses(q, u, h, table):
    """Q, W = Q·Q − S_B(Q):Q and S_B(Q):E(u) as (n, n, n, 3, 3), from the NumPy closure table."""
    from reference_step import closure_contract, full_tensor, velocity_gradient

    full = full_tensor(q)
    g = velocity_gradient(u, h)
    se = closure_contract(q, 0.5 * (g + g.transpose(1, 0, 2, 3, 4)), table)
    w = full @ full - closure_contract(q, np.moveaxis(full, (-2, -1), (0, 1)), table)
    return full, w, se


def six(t):
    from activefiber.tensors import SYM_INDEX

    return np.ascontiguousarray(np.stack([t[..., a, b] for a, b in SYM_INDEX]))


def test_sphere_fixed_point_solves_the_confined_stokes_equation_with_the_masked_stresses(tmp_path, sphere_cache):
    """The converged u of a step satisfies u = L_c⁻¹ ∇·[χ (σ_a Q − 2σ_bζ W + σ_b S_B(Q):E(u))]
    (L_c the no-slip solve) to the fixed point's tolerance, with every term formed independently.
    The same residual is far larger if any term is dropped or not masked: the check sees each."""
    from activefiber.closure.table import Table
    from reference_step import tensor_divergence

    sigma_a, sigma_b, zeta = -1.0, 1.0, 0.5
    scene, sim = sphere_sim(tmp_path, sphere_cache, "fixed_point", sigma_a=sigma_a, sigma_b=sigma_b, zeta=zeta)
    sim.stepper.run(1)  # the second step's fixed point starts from the first step's u
    q = sim.stepper.q()
    sim.stepper.run(1)
    u = sim.stepper.velocity()
    iterations = sim.stepper.diagnostics()["flow_iterations"]
    inside = sim.inside
    sim.close()
    dom = sphere_domain(scene, sphere_cache)
    h = scene.domain.h
    full, w, se = numpy_stresses(q, u, h, Table.load())
    chi = inside[..., None, None]
    outside_strain = np.abs(se[~inside]).max()

    def residual(stress):
        ref, _ = dom.solve_stokes(np.ascontiguousarray(tensor_divergence(six(stress), h)))
        return np.linalg.norm(ref - u) / np.linalg.norm(u)

    converged = residual(chi * (sigma_a * full - 2 * sigma_b * zeta * w + sigma_b * se))
    print(f"relative residual {converged:.2e}, {iterations} solves in 2 steps, |S:E| outside {outside_strain:.2e}")
    # the residual is the next increment over ω: below the last one, which met the tolerance
    assert converged < 1e-8
    # the relaxation 2/(2 + σ_b/15) contracts by ≤ σ_b/(30 + σ_b) = 1/31 at isotropy: 6 solves to
    # 1e-8 from the last step's u, 7 from rest (with 1/(1 + σ_b/15), factor 1/16: 7 per step)
    assert iterations <= 7 + 6
    assert residual(chi * (sigma_a * full - 2 * sigma_b * zeta * w)) > 1e-3  # σ_b S:E(u) matters
    assert residual(chi * (sigma_a * full + sigma_b * se)) > 1e-3  # so does −2σ_bζ W
    assert residual(sigma_a * chi * full - 2 * sigma_b * zeta * w + sigma_b * chi * se) > 1e-3  # W masked
    assert residual(chi * (sigma_a * full - 2 * sigma_b * zeta * w) + sigma_b * se) > 1e-3  # S:E masked


@pytest.mark.parametrize("zeta", [0.0, 0.5])
def test_sphere_isotropic_interior_drives_no_flow_with_the_full_model(tmp_path, sphere_cache, zeta):
    """With Q = I/3 inside, W = 0 and χQ has a pure-gradient divergence: no flow, although the
    exterior holds the anisotropic anchoring, whose W and S_B:E are not zero (masked). The flow is
    round-off of the solve of that gradient: a fixed point that re-solved it every iteration
    would not converge (ζ = 0: relative change 3.6e-2 after 10 solves)."""
    _, sim = sphere_sim(tmp_path, sphere_cache, f"inert{zeta}", sigma_a=-1.0, sigma_b=1.0, zeta=zeta, perturbation=0.0, nu=0.1)
    q = sim.stepper.q()
    assert np.abs(q[0][~sim.inside] - 1 / 3).max() > 0.1  # the exterior is anisotropic
    sim.stepper.run(1)
    assert np.abs(sim.stepper.velocity()).max() < 1e-13
    sim.close()


def test_sphere_steric_term_of_the_q_step_is_the_masked_numpy_w(tmp_path, sphere_cache):
    """One Q step with ζ minus the same step without is 4ζΔt L_H⁻¹[χ W(Q)] with zero boundary
    values (L_H the anchored screened Poisson solve): the term acts inside and not outside."""
    from activefiber.closure.table import Table

    zeta, dt, d_t = 0.7, 0.02, 5e-3
    after = {}
    for z in (0.0, zeta):
        scene, sim = sphere_sim(tmp_path, sphere_cache, f"steric{z}", sigma_a=0.0, zeta=z, D_T=d_t, D_R=0.1)
        q = sim.stepper.q()
        inside = sim.inside
        sim.stepper.run(1)
        after[z] = sim.stepper.q()
        sim.close()
    _, w, _ = numpy_stresses(q, np.zeros((3,) + q.shape[1:]), scene.domain.h, Table.load())
    dom = sphere_domain(scene, sphere_cache)
    nb = len(dom.markers)

    def predicted(g):
        return dom.solve_helmholtz(np.ascontiguousarray(4 * zeta * dt * six(g)), d_t * dt, np.zeros((nb, 6)))

    measured = after[zeta] - after[0.0]
    masked = predicted(inside[..., None, None] * w)
    scale = np.abs(masked).max()
    print(f"max |difference| {scale:.3e}, error {np.abs(measured - masked).max() / scale:.2e}")
    assert scale > 1e-4
    np.testing.assert_allclose(measured, masked, rtol=0, atol=1e-9 * scale)
    assert np.abs(measured - predicted(w)).max() > 1e-2 * scale  # W outside would show

