"""The fiber–suspension alignment coupling against kinetic theory and linear stability.

A uniform imposed tangent field ``T = ττ`` (the frozen space-filling fiber of the stability
analysis' base state) drives the Q equation's alignment terms ``β (T·Q + Q·T - 2 S_B(Q):T)``
through the engine's real step and the shipped Bingham closure:

- with no flow and no translational diffusion Q relaxes to the second moment of the
  equilibrium ``ψ ∝ exp(ξ (p·τ)²)``, ``ξ = β / (2 D_R)`` (an independent 1-D quadrature here);
- an active suspension perturbed about that state by a plane wave with ``k ⊥ τ`` grows at the
  rate of ``activefiber.stability`` (where the τ' modes decouple, so a frozen τ is exact).
"""

import numpy as np
import pytest
from scipy.integrate import quad

from activefiber import _engine, stability
from activefiber._equilibrium import TRACELESS_BASIS
from activefiber.closure import engine_closure

from activefiber.tensors import SYM_INDEX as SYM
from engine_scenes import engine_scene


def stepper(n, length, dt, tau, *, sigma_a, D_R, beta, q0):
    scene = engine_scene(n, length, dt, suspension=dict(sigma_a=sigma_a, D_T=0.0, D_R=D_R, beta=beta))
    return _engine.Stepper(scene, np.ascontiguousarray(q0), None, None, engine_closure(), imposed_tangent=list(tau))


def to6(full):
    """``(..., 3, 3)`` -> ``(6, ...)`` in the engine's component order."""
    return np.stack([full[..., i, j] for i, j in SYM])


def second_moment_along(xi):
    """``<(p·τ)²>`` of ``ψ ∝ exp(ξ (p·τ)²)``: ``∫ c² e^{ξ(c²-1)} dc / ∫ e^{ξ(c²-1)} dc`` on [0, 1]."""
    num = quad(lambda c: c * c * np.exp(xi * (c * c - 1)), 0, 1, epsabs=0, epsrel=1e-13)[0]
    den = quad(lambda c: np.exp(xi * (c * c - 1)), 0, 1, epsabs=0, epsrel=1e-13)[0]
    return num / den


@pytest.mark.parametrize("beta, D_R, tau", [
    (0.4, 0.05, (0.0, 0.0, 1.0)),
    (1.0, 0.05, (1 / 3, 2 / 3, 2 / 3)),   # ξ = 10, τ off the grid axes: every component
    (0.1, 0.1, (0.0, 1.0, 0.0)),
])
def test_imposed_alignment_relaxes_q_to_the_kinetic_theory_equilibrium(beta, D_R, tau):
    n, dt = 8, 0.02
    q0 = np.zeros((6, n, n, n))
    q0[[0, 3, 5]] = 1 / 3
    st = stepper(n, 1.0, dt, tau, sigma_a=0.0, D_R=D_R, beta=beta, q0=q0)
    st.run(int(40 / (6 * D_R * dt)))  # forty relaxation times 1/(6 D_R)
    t = np.asarray(tau)
    m2 = second_moment_along(beta / (2 * D_R))
    expect = to6((1 - m2) / 2 * np.eye(3) + (3 * m2 - 1) / 2 * np.outer(t, t))
    q = st.q()
    assert np.ptp(q, axis=(1, 2, 3)).max() < 1e-14  # stays uniform
    np.testing.assert_allclose(q[:, 0, 0, 0], expect, rtol=0, atol=1e-9)


def coaligned_wave_ratio(n, beta, D_R, dt, steps, eps=1e-7):
    """Evolve the coaligned state plus ``eps`` times the fastest Q' mode of wave vector x̂ (box
    2π, τ = ẑ, D_T = 0) and return (measured, expected) complex amplification of that mode.

    Expected: the semi-discrete operator is the continuum one with ``σ_a`` scaled by
    ``cos²(kh/2)`` (centred differences of the active force and the velocity gradient over the
    7-point Laplacian on the MAC grid), and forward Euler multiplies the mode by ``1 + dt σ`` a
    step."""
    h = 2 * np.pi / n
    sigma_a = -np.cos(h / 2) ** 2
    L = stability.linear_operator(beta, D_R, [1.0, 0.0, 0.0], sigma_a=sigma_a)[:5, :5]
    vals, right = np.linalg.eig(L)
    a = int(np.argmax(vals.real))
    left = np.linalg.inv(right)[a]  # picks the mode out of any mixture
    basis = TRACELESS_BASIS
    q0_full = stability.equilibrium_moments(stability.xi_of(beta, D_R))[0]
    x = (np.arange(n) + 0.5) * h - np.pi
    mode = np.einsum("a,aij->ij", right[:, a], basis)  # complex Q' amplitude
    full = q0_full + eps * np.real(mode * np.exp(1j * x)[:, None, None])  # (n, 3, 3) along x
    q = to6(np.broadcast_to(full[:, None, None], (n, n, n, 3, 3)))
    st = stepper(n, 2 * np.pi, dt, (0.0, 0.0, 1.0), sigma_a=-1.0, D_R=D_R, beta=beta, q0=q)

    def amplitude(q6):
        full = np.empty((n, n, n, 3, 3))
        for c, (i, j) in enumerate(SYM):
            full[..., i, j] = full[..., j, i] = q6[c]
        qhat = np.einsum("xyzij,x->ij", full, np.exp(-1j * x)) / n**3  # the e^{ikx} coefficient
        coords = np.einsum("aij,ij->a", basis, qhat)
        return left @ coords

    a0 = amplitude(st.q())
    st.run(steps)
    return amplitude(st.q()) / a0, (1 + dt * vals[a]) ** steps, vals[a]


@pytest.mark.parametrize("beta, D_R", [(0.3, 0.01), (0.2, 0.005), (0.1, 0.001)])  # ξ = 15, 20, 50
def test_coaligned_state_perturbed_across_the_fiber_grows_at_the_linear_stability_rate(beta, D_R):
    n, dt, steps = 16, 0.02, 200
    measured, expected, sigma = coaligned_wave_ratio(n, beta, D_R, dt, steps)
    # the expected rate is the module's growth rate, up to the MAC factor on σ_a
    h = 2 * np.pi / n
    assert sigma.real == pytest.approx(
        stability.growth_rate(beta, D_R, [1.0, 0.0, 0.0], sigma_a=-np.cos(h / 2) ** 2), rel=1e-12)
    assert abs(np.log(abs(expected))) > 0.3  # the mode decays by a quarter or more
    # linear to O(eps); the closure table's error is about 1e-11
    assert abs(measured / expected - 1) < 1e-7, (measured, expected, sigma)


def test_one_step_moves_a_passive_fiber_by_its_immersed_boundary_mobility_times_its_force():
    """Passive fluid, no suspension: ``X¹ = X⁰ + Δt S*[L⁻¹ S[F(X⁰)]](X⁰)`` (the fiber's force on
    the fluid, and its velocity, both with coefficient one), composed here from the public
    pieces: ``fiber.forces``, face spreading, the periodic Stokes solve and interpolation."""
    from activefiber import fiber as fib
    from activefiber.grid import PeriodicGrid
    from activefiber.ib import Spreader

    n, length, dt = 16, 2.0, 0.01
    grid = PeriodicGrid(n, length)
    ds = 0.5 * grid.h
    s = np.arange(41) * ds
    x0 = np.ascontiguousarray(np.stack([0.35 * np.cos(s / 0.35), 0.35 * np.sin(s / 0.35), 0.2 * s], axis=1) * 1.03)
    params = fib.FiberParams(E=1e-2, K=1.0, beta=0.0, ds=ds)
    scene = engine_scene(n, length, dt, fiber=dict(E=params.E, K=params.K, ds_over_h=0.5))
    st = _engine.Stepper(scene, None, x0)
    st.run(1)
    force = fib.forces(x0, params)
    faces = Spreader(grid, "faces", "bkp6", x0)
    u, _ = grid.solve_stokes(faces.spread(force))
    expect = x0 + dt * faces.interpolate(u)
    moved = np.abs(expect - x0).max()
    assert moved > 1e-4  # the bent, stretched fiber does move
    np.testing.assert_allclose(st.fiber(), expect, rtol=0, atol=1e-12 * moved)
