"""Linear stability of the coaligned state: moments, Bingham linearization, operator, spectra.

Independent references used here: adaptive 1-D quadrature and tensor-product sphere quadrature
of the Bingham distribution (moments, covariances), a finite-difference linearization of the
nonlinear real-space equations on a periodic line (the whole operator), and closed forms (the
isotropic rate, the k ⊥ ẑ splay mode, passive bending relaxation).
"""

import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import quad

from activefiber import stability as st
from activefiber._equilibrium import TRACELESS_BASIS, kummer_scaled

Z = np.array([0.0, 0.0, 1.0])
X = np.array([1.0, 0.0, 0.0])
OBLIQUE = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])


# --------------------------------------------------------------------------- references


def quad_mixed_moment(a, c, xi):
    """<sin^{2a}θ cos^{2c}θ> by adaptive quadrature in x = cosθ, weights scaled by e^{-max}."""
    shift = max(xi, 0.0)
    w = lambda x: np.exp(xi * x * x - shift)  # noqa: E731
    pts = None
    if abs(xi) > 10:
        pts = [1 - 20 / xi] if xi > 0 else [min(1.0, 20 / np.sqrt(-xi))]
    opts = dict(points=pts, epsabs=0, epsrel=1e-13, limit=400)
    num = quad(lambda x: (1 - x * x) ** a * x ** (2 * c) * w(x), 0, 1, **opts)[0]
    return num / quad(w, 0, 1, **opts)[0]


def sphere_rule(xi=0.0, nx=80, nphi=48):
    """Nodes p (N, 3) and weights (N,) on the unit sphere, Gauss-Legendre panels in cosθ graded
    toward the poles for large ξ, trapezoid in φ (exact for trigonometric degree < nphi)."""
    w = min(1.0, 40.0 / xi) if xi > 20 else 1.0
    edges = [-1.0, 1.0] if w == 1.0 else [-1.0, -1 + w, 1 - w, 1.0]
    gx, gw = np.polynomial.legendre.leggauss(nx)
    xs, ws = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        xs.append(0.5 * (hi - lo) * gx + 0.5 * (hi + lo))
        ws.append(0.5 * (hi - lo) * gw)
    x, wx = np.concatenate(xs), np.concatenate(ws)
    phi = 2 * np.pi * np.arange(nphi) / nphi
    s = np.sqrt(1 - x * x)
    p = np.stack([np.outer(s, np.cos(phi)), np.outer(s, np.sin(phi)), np.outer(x, np.ones(nphi))], -1)
    return p.reshape(-1, 3), np.outer(wx, np.full(nphi, 2 * np.pi / nphi)).ravel()


def bingham_moments(B, rule):
    """<pp> and <pppp> of Ψ ∝ exp(B:pp) by the given sphere rule; B of shape (..., 3, 3)."""
    p, w = rule
    e = np.einsum("ni,...ij,nj->...n", p, B, p)
    wt = w * np.exp(e - e.max(axis=-1, keepdims=True))
    wt /= wt.sum(axis=-1, keepdims=True)
    q = np.einsum("...n,ni,nj->...ij", wt, p, p)
    s = np.einsum("...n,ni,nj,nk,nl->...ijkl", wt, p, p, p, p)
    return q, s


def random_traceless(rng, complex_=False):
    a = rng.standard_normal((3, 3))
    if complex_:
        a = a + 1j * rng.standard_normal((3, 3))
    a = a + a.T
    return a - np.trace(a) / 3 * np.eye(3)


# --------------------------------------------------------------------------- moments


XIS_MOMENTS = [0.0, 1e-9, 0.4, 3.0, 25.0, 59.9, 60.1, 120.0, 200.0, 1000.0, -0.7, -30.0, -200.0]


@pytest.mark.parametrize("xi", XIS_MOMENTS)
def test_mixed_moments_match_direct_quadrature(xi):
    for a in range(4):
        for c in range(4 - a):
            got = float(st.mixed_moment(a, c, xi))
            assert got == pytest.approx(quad_mixed_moment(a, c, xi), rel=1e-12, abs=0)


def test_mixed_moments_at_xi_zero_are_beta_integrals():
    # <sin²> = 2/3, <cos²> = 1/3, <sin²cos²> = 2/15, <cos^6> = 1/7.
    vals = [
        st.mixed_moment(1, 0, 0.0),
        st.mixed_moment(0, 1, 0.0),
        st.mixed_moment(1, 1, 0.0),
        st.mixed_moment(0, 3, 0.0),
    ]
    np.testing.assert_allclose(vals, [2 / 3, 1 / 3, 2 / 15, 1 / 7], rtol=1e-15)


def test_kummer_scaled_branches_agree_across_switch():
    # Series just below z = 60 against asymptotic just above, through the derivative identity
    # d/dz[e^{-z} M(a,b,z)] = e^{-z}[(a/b) M(a+1,b+1,z) - M(a,b,z)], by centred differences.
    for a, b in [(0.5, 1.5), (2.5, 4.5), (1.0, 2.5)]:
        h = 0.02
        lo, hi = kummer_scaled(a, b, 60.0 - h), kummer_scaled(a, b, 60.0 + h)
        deriv = (a / b) * kummer_scaled(a + 1, b + 1, 60.0) - kummer_scaled(a, b, 60.0)
        assert (hi - lo) / (2 * h) == pytest.approx(float(deriv), rel=1e-5)


@pytest.mark.parametrize("xi", [0.0, 3.0, 60.5, 200.0])
def test_moment_tensors_match_sphere_quadrature(xi):
    q0, s0, t0 = st.equilibrium_moments(xi)
    p, w = sphere_rule(xi)
    wt = w * np.exp(xi * (p[:, 2] ** 2 - 1))
    wt /= wt.sum()
    ref2 = np.einsum("n,ni,nj->ij", wt, p, p)
    ref4 = np.einsum("n,ni,nj,nk,nl->ijkl", wt, p, p, p, p)
    ref6 = np.einsum("n,ni,nj,nk,nl,nm,no->ijklmo", wt, p, p, p, p, p, p)
    for got, ref in [(q0, ref2), (s0, ref4), (t0, ref6)]:
        np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-14)
    # Small components (∝ 1/ξ² at large ξ) keep their relative accuracy.
    assert s0[0, 0, 1, 1] == pytest.approx(ref4[0, 0, 1, 1], rel=1e-10)
    np.testing.assert_allclose(np.einsum("ijkk->ij", s0), q0, rtol=1e-13, atol=1e-16)


@pytest.mark.parametrize("xi", [0.0, 5.0, 200.0, -50.0])
def test_equilibrium_distribution_is_normalized_bingham_density(xi):
    p, w = sphere_rule(max(xi, 0.0), nx=200)
    theta = np.arccos(np.clip(p[:, 2], -1, 1))
    psi = st.equilibrium_distribution(xi, theta)
    assert np.sum(w * psi) == pytest.approx(1.0, rel=1e-12)
    t1, t2 = 0.3, 0.2
    ratio = st.equilibrium_distribution(xi, t1) / st.equilibrium_distribution(xi, t2)
    assert ratio == pytest.approx(np.exp(xi * (np.cos(t1) ** 2 - np.cos(t2) ** 2)), rel=1e-12)


def test_equilibrium_distribution_isotropic_at_xi_zero():
    np.testing.assert_allclose(
        st.equilibrium_distribution(0.0, np.linspace(0, np.pi, 7)), 1 / (4 * np.pi), rtol=1e-15
    )


@pytest.mark.parametrize("beta,D_R", [(0.1, 0.01), (0.2, 0.001), (1.0, 0.04), (-0.3, 0.02)])
def test_equilibrium_is_fixed_point_of_homogeneous_q_equation(beta, D_R):
    # With τ = ẑ and u = 0 the Q equation with S = S_B(Q_0) = S_0 (Ψ_0 is itself of Bingham form):
    # β(ẑẑ·Q0 + Q0·ẑẑ - 2 S0:ẑẑ) - 6 D_R (Q0 - I/3) = 0 exactly when ξ = β/(2 D_R).
    zz = np.outer(Z, Z)

    def residual(xi):
        q0, s0, _ = st.equilibrium_moments(xi)
        return beta * (zz @ q0 + q0 @ zz - 2 * s0[..., 2, 2]) - 6 * D_R * (q0 - np.eye(3) / 3)

    scale = abs(beta) + 6 * D_R
    assert np.abs(residual(st.xi_of(beta, D_R))).max() < 1e-14 * scale
    # The figure caption's ξ = 2β/D_R is not a fixed point.
    assert np.abs(residual(2 * beta / D_R)).max() > 1e-3 * scale


# --------------------------------------------------------------------------- Bingham linearization


def quad_covariances(xi, bprime):
    """Cov_0(pp, pp:B') and Cov_0(pppp, pp:B') by sphere quadrature, in centred form."""
    p, w = sphere_rule(xi)
    wt = w * np.exp(xi * (p[:, 2] ** 2 - 1))
    wt /= wt.sum()
    pp = np.einsum("ni,nj->nij", p, p)
    q0 = np.einsum("n,nij->ij", wt, pp)
    x = np.einsum("nij,ij->n", pp, bprime)
    x -= np.sum(wt * x)
    dq = np.einsum("n,nij,n->ij", wt, pp - q0, x)
    pppp = np.einsum("nij,nkl->nijkl", pp, pp)
    s0 = np.einsum("n,nijkl->ijkl", wt, pppp)
    return dq, np.einsum("n,nijkl,n->ijkl", wt, pppp - s0, x)


@pytest.mark.parametrize("xi", [0.0, 2.0, 50.0, 200.0])
def test_bingham_linearization_matches_quadrature_covariances(xi):
    rng = np.random.default_rng(3)
    b = random_traceless(rng) + 0.7 * np.eye(3)  # a multiple of I must not matter
    dq_ref, ds_ref = quad_covariances(xi, b)
    dq, ds = st.qprime_from_bprime(xi, b), st.sprime_from_bprime(xi, b)
    np.testing.assert_allclose(dq, dq_ref, rtol=1e-9, atol=1e-12 * np.abs(dq_ref).max())
    np.testing.assert_allclose(ds, ds_ref, rtol=1e-9, atol=1e-12 * np.abs(ds_ref).max())
    # The inverse map recovers the traceless part of B'.
    b_back = st.bprime_from_qprime(xi, dq)
    np.testing.assert_allclose(b_back, b - np.trace(b) / 3 * np.eye(3), rtol=1e-9, atol=1e-9)


def test_bingham_linearization_is_derivative_of_bingham_moments():
    xi, eps = 2.0, 1e-5
    rng = np.random.default_rng(4)
    b = random_traceless(rng)
    rule = sphere_rule(xi)
    qp, sp = bingham_moments(xi * np.outer(Z, Z) + eps * b, rule)
    qm, sm = bingham_moments(xi * np.outer(Z, Z) - eps * b, rule)
    np.testing.assert_allclose(st.qprime_from_bprime(xi, b), (qp - qm) / (2 * eps), atol=1e-9)
    np.testing.assert_allclose(st.sprime_from_bprime(xi, b), (sp - sm) / (2 * eps), atol=1e-9)


# --------------------------------------------------------------------------- isotropic state


@pytest.mark.parametrize("khat", [Z, X, OBLIQUE])
@pytest.mark.parametrize("D_R", [0.0, 0.01, 1 / 30, 0.05, 0.3])
def test_isotropic_growth_rate_is_one_fifth_minus_six_D_R(khat, D_R):
    assert st.growth_rate(0.0, D_R, khat) == pytest.approx(0.2 - 6 * D_R, abs=1e-14)
    # Contractile: the shear modes decay at -1/5 - 6 D_R, the other three at -6 D_R.
    assert st.growth_rate(0.0, D_R, khat, sigma_a=1.0) == pytest.approx(-6 * D_R, abs=1e-14)


@pytest.mark.parametrize("sigma_b", [1.0, 2.5])
def test_constraint_stress_raises_viscosity_by_sigma_b_over_15(sigma_b):
    for D_R in [0.0, 0.02, 0.04]:
        expect = 0.2 / (1 + sigma_b / 15) - 6 * D_R
        assert st.growth_rate(0.0, D_R, OBLIQUE, sigma_b=sigma_b) == pytest.approx(expect, abs=1e-14)
    assert st.isotropic_threshold(1.0) == pytest.approx(1 / 32, rel=1e-15)
    assert st.isotropic_threshold(0.0) == pytest.approx(1 / 30, rel=1e-15)
    thr = st.isotropic_threshold(sigma_b)
    assert abs(st.growth_rate(0.0, thr, Z, sigma_b=sigma_b)) < 1e-15


def test_translational_diffusion_adds_minus_D_T_k2_at_beta_zero():
    for k in [0.5, 2.0, 5.0]:
        got = st.growth_rate(0.0, 0.02, OBLIQUE, D_T=1e-3, k=k)
        assert got == pytest.approx(0.2 - 0.12 - 1e-3 * k * k, abs=1e-14)


# --------------------------------------------------------------------------- anisotropic state


def test_spectrum_does_not_depend_on_wavenumber_without_D_T_and_E():
    for khat in [Z, OBLIQUE]:
        ref = st.spectrum(0.15, 0.02, khat, k=1.0)
        for k in [0.01, 3.0, 40.0]:
            np.testing.assert_allclose(st.spectrum(0.15, 0.02, khat, k=k), ref, atol=1e-12)


def splay_rate(beta, D_R, sigma_a, sigma_b=0.0):
    """Closed form of the (xz) mode at k = x̂: u_z only, B'_xz only, a 1x1 block."""
    xi = st.xi_of(beta, D_R)
    m10, m11, m12 = (st.mixed_moment(1, c, xi) for c in range(3))
    flow = -sigma_a * (m10 - 2 * m11) / 2 / (1 + sigma_b * m11 / 2)
    return flow + beta * (1 - 2 * m12 / m11) - 6 * D_R


@pytest.mark.parametrize(
    "beta,D_R", [(0.05, 0.04), (0.0167, 0.001), (0.3, 0.05), (0.4, 0.001), (20.0, 0.001)]
)
@pytest.mark.parametrize("sigma_a,sigma_b", [(-1.0, 0.0), (1.0, 0.0), (-1.0, 1.0)])
def test_splay_mode_at_k_perpendicular_matches_closed_form(beta, D_R, sigma_a, sigma_b):
    sig = st.spectrum(beta, D_R, X, sigma_a=sigma_a, sigma_b=sigma_b)
    expect = splay_rate(beta, D_R, sigma_a, sigma_b)
    assert np.min(np.abs(sig - expect)) < 1e-12 * max(1.0, abs(expect))


def test_fiber_modes_are_exactly_neutral_when_decoupled():
    for beta, khat in [(0.2, X), (0.0, OBLIQUE), (0.0, Z)]:
        sig = st.spectrum(beta, 0.03, khat)
        assert np.sum(np.abs(sig) < 1e-15) >= 2
    # Coupled (β > 0, k_z ≠ 0): no neutral mode left.
    assert np.min(np.abs(st.spectrum(0.2, 0.03, OBLIQUE))) > 1e-3


def test_rigid_local_rotation_is_neutral_at_45_degrees():
    # τ' = x̂, Q' = (q_∥ - q_⊥)(x̂ẑ + ẑx̂): no fiber force, no alignment torque, and the active
    # force ∝ x̂ cos α + ẑ sin α is a pure gradient (∥ k) only at α = 45°.
    beta, D_R = 0.2, 0.03
    q0, _, _ = st.equilibrium_moments(st.xi_of(beta, D_R))
    v = np.zeros(7)
    v[2] = np.sqrt(2) * (q0[2, 2] - q0[0, 0])  # coordinate on (xz + zx)/√2
    v[5] = 1.0
    for alpha, neutral in [(np.pi / 4, True), (0.5, False)]:
        khat = np.array([np.sin(alpha), 0.0, np.cos(alpha)])
        for sigma_a in (-1.0, 1.0):
            lv = st.linear_operator(beta, D_R, khat, sigma_a=sigma_a) @ v
            assert np.abs(lv).max() < 1e-15 if neutral else np.abs(lv).max() > 1e-3


def test_passive_fiber_bending_relaxes_at_E_kz4_over_k2():
    # σ_a = 0, β = 0: η_t = u, k²u = P f, f = -E k_z⁴ η: rates -E k² cos⁴α {cos²α, 1}.
    alpha, E, k = 0.4, 1e-2, 3.0
    khat = np.array([np.sin(alpha), 0.0, np.cos(alpha)])
    sig = st.spectrum(0.0, 0.05, khat, sigma_a=0.0, E=E, k=k)
    base = -E * k * k * np.cos(alpha) ** 4
    for expect in [base, base * np.cos(alpha) ** 2]:
        assert np.min(np.abs(sig - expect)) < 1e-14
    assert st.growth_rate(0.0, 0.05, khat, sigma_a=0.0, E=E, k=k) == pytest.approx(
        base * np.cos(alpha) ** 2, abs=1e-14
    )


def test_k_parallel_growth_increases_with_beta_and_beats_isotropic_threshold():
    betas = np.linspace(0.0, 0.5, 26)
    for D_R in [0.01, 0.03, 0.04, 0.06]:
        g = st.growth_map(betas, [D_R], Z)[:, 0]
        assert np.all(np.diff(g) > 0)
    g = st.growth_map(betas, [0.04], Z)[:, 0]
    assert g[0] == pytest.approx(0.2 - 0.24, abs=1e-14)  # stable suspension alone...
    assert np.all(g[1:] > 0)  # ...destabilized by the fiber for every β > 0


def test_k_perpendicular_growth_decreases_with_beta_and_turns_negative():
    betas = np.linspace(0.0, 0.5, 26)
    for D_R in [0.005, 0.01, 0.02, 0.03]:
        g = st.growth_map(betas, [D_R], X)[:, 0]
        assert g[0] > 0 and g[-1] < 0
        assert np.all(np.diff(g) < 0)


def test_contractile_suspension_stable_in_figure_range():
    betas = np.linspace(0.0, 1.0, 41)
    D_Rs = np.linspace(0.0025, 0.1, 40)
    for khat in [Z, X, OBLIQUE]:
        assert st.growth_map(betas, D_Rs, khat, sigma_a=1.0).max() < 0
    # Parallel to the fiber it is stable down to the smallest diffusivity.
    assert st.growth_map(betas, np.geomspace(1e-4, 1e-2, 9), Z, sigma_a=1.0).max() < 0


def test_contractile_splay_instability_at_very_small_D_R():
    # Departure from the paper's "always stable": a strongly aligned contractile state
    # (ξ ≈ 8, D_R = 1e-3) is splay-unstable at k ⊥ ẑ, where the fiber exerts no force.
    rate = st.growth_rate(0.0167, 0.001, X, sigma_a=1.0)
    assert rate == pytest.approx(float(splay_rate(0.0167, 0.001, 1.0)), rel=1e-12)
    assert rate > 0.01


def test_growth_map_matches_pointwise_growth_rate():
    betas, D_Rs = np.array([0.0, 0.03, 0.2]), np.array([0.005, 0.04])
    for khat in [Z, OBLIQUE]:
        g = st.growth_map(betas, D_Rs, khat, D_T=1e-3, E=1e-3, k=2.0)
        for i, b in enumerate(betas):
            for j, d in enumerate(D_Rs):
                assert g[i, j] == pytest.approx(
                    st.growth_rate(b, d, khat, D_T=1e-3, E=1e-3, k=2.0), abs=1e-13
                )


def test_large_xi_rates_are_finite_and_continuous():
    for khat in [Z, X, OBLIQUE]:
        xis = np.array([150.0, 199.0, 200.0, 201.0, 1e3, 1e4])
        g = st.growth_rate(2 * 0.001 * xis, 0.001, khat)
        assert np.all(np.isfinite(g))
        assert abs(g[2] - g[1]) < 0.01 and abs(g[3] - g[2]) < 0.01


# --------------------------------------------------------------------------- the nonlinear equations


def nonlinear_rates(B, tau, khat, k, beta, D_R, sigma_a, D_T, rule):
    """Right-hand sides of the Q and τ equations for fields depending on s = k̂·x only.

    B (N, 3, 3): Bingham exponents on N points of one period 2π/k; τ (N, 3) unit tangents.
    Stokes is solved mode by mode; S = <pppp> of exp(B:pp) by quadrature (exact closure).
    """
    n = len(B)
    q, s = bingham_moments(B, rule)
    m = np.fft.fftfreq(n, 1.0 / n) * k
    m[n // 2] = 0.0  # no Nyquist derivative of real fields

    def ds(f):
        shape = (-1,) + (1,) * (f.ndim - 1)
        return np.real(np.fft.ifft(1j * m.reshape(shape) * np.fft.fft(f, axis=0), axis=0))

    proj = np.eye(3) - np.outer(khat, khat)
    g = np.einsum("nij,njk,nk->ni", np.eye(3) - np.einsum("ni,nj->nij", tau, tau), q, tau)
    force = sigma_a * np.einsum("nij,j->ni", ds(q), khat) - beta * (tau @ khat)[:, None] * ds(g)
    fh = np.fft.fft(force, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        uh = np.where((m != 0)[:, None], fh @ proj.T / (m * m)[:, None], 0.0)
    u = np.real(np.fft.ifft(uh, axis=0))
    gradu = ds(u)[:, :, None] * khat[None, None, :]
    strain = 0.5 * (gradu + np.swapaxes(gradu, 1, 2))
    adv = (u @ khat)[:, None, None]
    tt = np.einsum("ni,nj->nij", tau, tau)
    dq = (
        -adv * ds(q)
        + gradu @ q
        + q @ np.swapaxes(gradu, 1, 2)
        - 2 * np.einsum("nijkl,nkl->nij", s, strain)
        + beta * (tt @ q + q @ tt - 2 * np.einsum("nijkl,nkl->nij", s, tt))
        - 6 * D_R * (q - np.eye(3) / 3)
        + D_T * ds(ds(q))
    )
    dtau = -adv[:, :, 0] * ds(tau) + np.einsum("nij,njk,nk->ni", np.eye(3) - tt, gradu, tau)
    return dq, dtau


PARAMS = dict(beta=0.3, D_R=0.05, sigma_a=-1.0, D_T=0.01)


def test_equilibrium_is_fixed_point_of_nonlinear_equations():
    xi = st.xi_of(PARAMS["beta"], PARAMS["D_R"])
    n = 8
    B = np.broadcast_to(xi * np.outer(Z, Z), (n, 3, 3))
    dq, dtau = nonlinear_rates(B, np.tile(Z, (n, 1)), OBLIQUE, 2.0, rule=sphere_rule(xi), **PARAMS)
    assert np.abs(dq).max() < 1e-14 and np.abs(dtau).max() < 1e-14


@pytest.mark.parametrize("khat", [OBLIQUE, Z, X])
def test_linear_operator_matches_finite_difference_of_nonlinear_equations(khat):
    rng = np.random.default_rng(5)
    beta, D_R, k, n, eps = PARAMS["beta"], PARAMS["D_R"], 2.0, 16, 1e-5
    xi = st.xi_of(beta, D_R)
    q_amp = random_traceless(rng, complex_=True)
    t_amp = np.concatenate([rng.standard_normal(2) + 1j * rng.standard_normal(2), [0.0]])
    b_amp = st.bprime_from_qprime(xi, q_amp.real) + 1j * st.bprime_from_qprime(xi, q_amp.imag)
    s = 2 * np.pi / k * np.arange(n) / n
    wave = np.exp(1j * k * s)
    rule = sphere_rule(xi)

    def rates(e):
        B = xi * np.outer(Z, Z) + e * np.real(b_amp * wave[:, None, None])
        tau = Z + e * np.real(t_amp * wave[:, None])
        tau /= np.linalg.norm(tau, axis=1, keepdims=True)
        return nonlinear_rates(B, tau, khat, k, rule=rule, **PARAMS)

    (qp, tp), (qm, tm) = rates(eps), rates(-eps)
    dq_hat = 2 * np.fft.fft((qp - qm) / (2 * eps), axis=0)[1] / n
    dt_hat = 2 * np.fft.fft((tp - tm) / (2 * eps), axis=0)[1] / n
    v = np.concatenate([np.einsum("aij,ij->a", TRACELESS_BASIS, q_amp), t_amp[:2]])
    lv = st.linear_operator(beta, D_R, khat, sigma_a=PARAMS["sigma_a"], D_T=PARAMS["D_T"], k=k) @ v
    scale = np.abs(lv).max()
    np.testing.assert_allclose(np.einsum("aij,ij->a", TRACELESS_BASIS, dq_hat), lv[:5], atol=1e-7 * scale)
    np.testing.assert_allclose(dt_hat[:2], lv[5:], atol=1e-7 * scale)
    # The linearized Q' stays symmetric and traceless, τ' stays ⊥ ẑ.
    assert abs(np.trace(dq_hat)) < 1e-7 * scale and abs(dt_hat[2]) < 1e-7 * scale


# --------------------------------------------------------------------------- arguments and CLI


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(D_R=-0.01), "D_R"),
        (dict(D_R=float("nan")), "D_R"),
        (dict(beta=float("nan")), "beta"),
        (dict(khat=[0.0, 0.0, 0.0]), "unit"),
        (dict(khat=[0.0, 0.0, 2.0]), "unit"),
        (dict(khat=[0.0, float("nan"), 1.0]), "khat"),
        (dict(khat=[1.0, 0.0]), "khat"),
        (dict(D_R=0.0, beta=0.1), "D_R"),
        (dict(k=0.0), "k"),
        (dict(D_T=-1.0), "D_T"),
        (dict(sigma_b=-1.0), "sigma_b"),
        (dict(E=float("inf")), "E"),
    ],
)
def test_bad_parameters_raise_value_error(kwargs, match):
    args = dict(beta=0.1, D_R=0.02, khat=Z) | kwargs
    with pytest.raises(ValueError, match=match):
        st.growth_rate(**args)


def test_stability_module_does_not_import_engine():
    code = "import sys, activefiber.stability; print('activefiber._engine' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_cli_stability_prints_growth_rates(capsys):
    from activefiber.cli import main

    assert main(["stability", "--beta", "0", "0.1", "--D-R", "0.04", "--khat", "0", "0", "1"]) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines() if line.strip().startswith("|") and "0.04" in line]
    rates = [float(r[-2]) for r in rows]
    assert rates == pytest.approx([0.2 - 0.24, st.growth_rate(0.1, 0.04, Z)], abs=1e-9)


def test_cli_stability_rejects_bad_parameters(capsys):
    from activefiber.cli import main

    assert main(["stability", "--beta", "0.1", "--D-R", "-0.01"]) == 2
    assert "D_R must be finite and >= 0" in capsys.readouterr().err


@pytest.mark.parametrize("beta,D_R", [(0.1, 0.01), (0.2, 0.001), (1.0, 0.04)])
def test_equilibrium_is_fixed_point_with_the_shipped_bingham_closure(beta, D_R):
    # The same fixed point with S_B evaluated by activefiber.closure (the fitted table, as the
    # simulator uses it) instead of the exact moments of Ψ_0.
    from activefiber import closure

    zz = np.outer(Z, Z)
    q0, s0, _ = st.equilibrium_moments(st.xi_of(beta, D_R))
    s_fit = closure.contract(q0, zz)
    np.testing.assert_allclose(s_fit, s0[..., 2, 2], atol=1e-10)
    residual = beta * (zz @ q0 + q0 @ zz - 2 * s_fit) - 6 * D_R * (q0 - np.eye(3) / 3)
    assert np.abs(residual).max() < 1e-9 * (abs(beta) + 6 * D_R)
