"""Moments of the coaligned equilibrium ``Ψ_0 ∝ exp(ξ cos²θ)`` and their Bingham linearization.

This is the orientational part of the linear stability analysis (``activefiber.stability``):

- ``mixed_moment(a, c, xi)``: ``<sin^{2a}θ cos^{2c}θ>`` under Ψ_0, to relative round-off for any
  finite ξ of either sign;
- ``equilibrium_moments(xi)``: the tensors ``Q_0 = <pp>``, ``S_0 = <pppp>``, ``T_0 = <pppppp>``;
- ``equilibrium_distribution(xi, theta)``: Ψ_0 itself, normalized on the unit sphere;
- ``qprime_from_bprime``, ``bprime_from_qprime``, ``sprime_from_bprime``: the linearized Bingham
  map ``B' -> Q' = S_0:B' - Q_0 (Q_0:B')`` about ``B = ξ ẑẑ``, its inverse on traceless tensors and
  the fourth-moment perturbation ``S' = T_0:B' - S_0 (Q_0:B')``.

Stable formulation. With ``x = cosθ`` and ``t = x²``,
``∫_0^1 (1-x²)^a x^{2c} e^{ξx²} dx = B(a+1, c+1/2) M(c+1/2, a+c+3/2, ξ) / 2`` (Kummer's integral),
and the normalization is the case ``a = c = 0``. For ``ξ ≥ 0`` the series of ``M`` has positive
terms; for ``ξ < 0`` Kummer's transformation ``M(α, β, ξ) = e^ξ M(β-α, β, -ξ)`` gives another
positive series. Every ratio is therefore a ratio of positive sums, each scaled by ``e^{-|ξ|}``
(no overflow, no cancellation); above ``|ξ| = 60`` the scaled function is evaluated by its
asymptotic series, whose smallest term there is below 1e-20. Moments of ``sin²θ`` keep their
relative accuracy when they are small (large ξ), which the covariances below rely on.

Nothing here imports the Rust engine.
"""

from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np
from scipy.special import beta as _beta_fn
from scipy.special import gamma as _gamma

_SERIES_MAX_Z = 60.0
_SERIES_TERMS = 240
_ASYMPTOTIC_TERMS = 60

# Orthonormal basis (Frobenius product) of symmetric traceless 3x3 tensors: the coordinates of Q'.
_R2, _R6 = np.sqrt(2.0), np.sqrt(6.0)
TRACELESS_BASIS = np.array(
    [
        [[1 / _R2, 0, 0], [0, -1 / _R2, 0], [0, 0, 0]],  # (xx - yy)/√2
        [[0, 1 / _R2, 0], [1 / _R2, 0, 0], [0, 0, 0]],  # (xy + yx)/√2
        [[0, 0, 1 / _R2], [0, 0, 0], [1 / _R2, 0, 0]],  # (xz + zx)/√2
        [[0, 0, 0], [0, 0, 1 / _R2], [0, 1 / _R2, 0]],  # (yz + zy)/√2
        [[-1 / _R6, 0, 0], [0, -1 / _R6, 0], [0, 0, 2 / _R6]],  # (2zz - xx - yy)/√6
    ]
)


def kummer_scaled(a: float, b: float, z):
    """``e^{-z} M(a, b, z)`` for ``z ≥ 0`` and ``0 < a ≤ b``, to relative round-off.

    ``M`` is Kummer's confluent hypergeometric function ``1F1``. Positive power series for
    ``z ≤ 60``, asymptotic series ``Γ(b)/Γ(a) z^{a-b} Σ_k (b-a)_k (1-a)_k / (k! z^k)`` above.

    Parameters
    ----------
    a, b : float
        Parameters with ``0 < a ≤ b``.
    z : array_like
        Nonnegative arguments, any shape.

    Returns
    -------
    ndarray
        Same shape as ``z``.
    """
    z = np.asarray(z, dtype=float)
    out = np.empty(z.shape)
    flat, res = z.ravel(), out.reshape(-1)
    small = flat <= _SERIES_MAX_Z
    if small.any():
        zs = flat[small]
        # Terms peak near k ≈ z with width √z: 12 widths past the peak the tail is < 1e-30.
        nterms = min(_SERIES_TERMS, int(zs.max() + 12 * np.sqrt(zs.max()) + 30))
        k = np.arange(nterms - 1)[:, None]
        ratios = (a + k) / (b + k) * zs[None, :] / (k + 1.0)
        terms = np.vstack([np.ones((1, zs.size)), np.cumprod(ratios, axis=0)])
        # Sum smallest terms first: the tail is tiny, the bulk sits near k ≈ z.
        res[small] = np.exp(-zs) * terms[::-1].sum(axis=0)
    if (~small).any():
        zl = flat[~small]
        k = np.arange(_ASYMPTOTIC_TERMS - 1)[:, None]
        ratios = (b - a + k) * (1.0 - a + k) / ((k + 1.0) * zl[None, :])
        terms = np.vstack([np.ones((1, zl.size)), np.cumprod(ratios, axis=0)])
        res[~small] = _gamma(b) / _gamma(a) * zl ** (a - b) * terms[::-1].sum(axis=0)
    return out


def _mixed_moments(pairs, xi):
    """``{(a, c): <sin^{2a}θ cos^{2c}θ>}`` for the given pairs, sharing the normalization and
    evaluating, for each ξ, only the positive-series branch of its sign."""
    xi = np.asarray(xi, dtype=float)
    flat = xi.ravel()
    pos = flat >= 0
    zp, zn = flat[pos], -flat[~pos]
    norm_p, norm_n = kummer_scaled(0.5, 1.5, zp), kummer_scaled(1.0, 1.5, zn)
    out = {}
    for a, c in pairs:
        b = a + c + 1.5
        m = np.empty(flat.shape)
        m[pos] = kummer_scaled(c + 0.5, b, zp) / norm_p
        m[~pos] = kummer_scaled(a + 1.0, b, zn) / norm_n
        out[(a, c)] = (0.5 * _beta_fn(a + 1, c + 0.5) * m).reshape(xi.shape)
    return out


def mixed_moment(a: int, c: int, xi):
    """``<sin^{2a}θ cos^{2c}θ>`` under ``Ψ_0 ∝ exp(ξ cos²θ)``.

    Parameters
    ----------
    a, c : int
        Nonnegative powers (of ``sin²θ`` and ``cos²θ``).
    xi : array_like
        Alignment strength ξ, any finite real values, any shape.

    Returns
    -------
    ndarray
        Same shape as ``xi``; dimensionless, in ``[0, 1]``.
    """
    return _mixed_moments([(a, c)], xi)[(a, c)]


def equilibrium_distribution(xi, theta):
    """The coaligned equilibrium ``Ψ_0(θ) = exp(ξ cos²θ) / Z``, with ``∫_S Ψ_0 dp = 1``.

    Parameters
    ----------
    xi : array_like
        Alignment strength ``ξ = β / (2 D_R)``; broadcasts against ``theta``.
    theta : array_like
        Polar angle from the fiber direction ẑ, radians.

    Returns
    -------
    ndarray
        Probability density per steradian (``1/(4π)`` at ξ = 0), broadcast shape.
    """
    xi, theta = np.broadcast_arrays(np.asarray(xi, dtype=float), np.asarray(theta, dtype=float))
    if not (np.all(np.isfinite(xi)) and np.all(np.isfinite(theta))):
        raise ValueError("xi and theta must be finite (got NaN or infinity)")
    z = np.abs(xi)
    c2 = np.cos(theta) ** 2
    # Z = 4π M(1/2, 3/2, ξ); divide the exponential by the same e^{|ξ|}-sized factor.
    pos = np.exp(xi * (c2 - 1.0)) / (4 * np.pi * kummer_scaled(0.5, 1.5, z))
    neg = np.exp(xi * c2) / (4 * np.pi * kummer_scaled(1.0, 1.5, z))
    return np.where(xi >= 0, pos, neg)


_PAIRS = [(a, n - a) for n in (1, 2, 3) for a in range(n + 1)]  # all (a, c) up to sixth order


def _double_factorial_odd(n: int) -> int:
    """``(n-1)!!`` for even n ≥ 0 (so 1 for n = 0)."""
    out = 1
    for m in range(n - 1, 0, -2):
        out *= m
    return out


@lru_cache(maxsize=None)
def _moment_table(order: int):
    """Coefficients expressing each component of ``<p^{⊗order}>`` through mixed moments.

    For an index tuple with ``nx`` x's, ``ny`` y's and ``nz`` z's (all even, else zero) the
    azimuthal average gives ``(nx-1)!!(ny-1)!!/(nx+ny)!!`` times ``<sin^{nx+ny}θ cos^{nz}θ>``.
    Returns a matrix of shape ``(3**order, order//2 + 1)``: column ``a`` multiplies
    ``mixed_moment(a, order//2 - a)``.
    """
    half = order // 2
    table = np.zeros((3**order, half + 1))
    for flat, idx in enumerate(itertools.product(range(3), repeat=order)):
        nx, ny, nz = (idx.count(d) for d in range(3))
        if nx % 2 or ny % 2 or nz % 2:
            continue
        phi = _double_factorial_odd(nx) * _double_factorial_odd(ny) / _double_factorial_odd(nx + ny + 1)
        table[flat, (nx + ny) // 2] = phi
    return table


def _moment_tensor(order: int, xi: np.ndarray, mixed: dict, zz_last: bool = False) -> np.ndarray:
    """``<p^{⊗order}>``, shape ``xi.shape + (3,)*order``, from the mixed moments ``mixed``; with
    ``zz_last`` only the components whose last two indices are z (``xi.shape + (3,)*(order-2)``)."""
    half = order // 2
    m = np.stack([mixed[(a, half - a)] for a in range(half + 1)], axis=-1)
    table = _moment_table(order)
    if zz_last:
        table, order = table[8::9], order - 2  # flat index ends in (z, z) = 3*2 + 2
    return (m @ table.T).reshape(xi.shape + (3,) * order)


def _moments_for_linearization(xi):
    """``Q_0``, ``S_0`` and ``T_0:ẑẑ`` (the only part of the sixth moment the analysis needs)."""
    xi = np.asarray(xi, dtype=float)
    mixed = _mixed_moments(_PAIRS, xi)
    return (
        _moment_tensor(2, xi, mixed),
        _moment_tensor(4, xi, mixed),
        _moment_tensor(6, xi, mixed, zz_last=True),
    )


def equilibrium_moments(xi):
    """Second, fourth and sixth moments of ``Ψ_0 ∝ exp(ξ cos²θ)`` (axis ẑ).

    Parameters
    ----------
    xi : array_like
        Alignment strength ξ, any shape ``s``, finite.

    Returns
    -------
    Q0, S0, T0 : ndarray
        ``<pp>`` of shape ``s + (3, 3)``, ``<pppp>`` of shape ``s + (3,)*4`` and ``<pppppp>`` of
        shape ``s + (3,)*6``; fully symmetric, each trace gives the next lower moment.
    """
    xi = np.asarray(xi, dtype=float)
    if not np.all(np.isfinite(xi)):
        raise ValueError(f"xi must be finite, got {xi!r}")
    mixed = _mixed_moments(_PAIRS, xi)
    return tuple(_moment_tensor(order, xi, mixed) for order in (2, 4, 6))


def _shift_zz(b):
    """``B - B_zz I``: same Bingham perturbation (``I:pp = 1``), but the covariances computed
    from it avoid the cancellation of ``<p_z^4> - <p_z^2>^2`` at large ξ."""
    return b - b[..., 2:3, 2:3] * np.eye(3)


def qprime_from_bprime(xi, bprime):
    """Linearized Bingham map ``Q' = S_0:B' - Q_0 (Q_0:B')`` about ``B = ξ ẑẑ``.

    ``Q'`` is the first-order change of ``<pp>`` when the exponent of Ψ_0 changes by ``B':pp``;
    it is traceless and does not change when a multiple of I is added to ``B'``.

    Parameters
    ----------
    xi : float or array_like
        Alignment strength, shape ``s``.
    bprime : array_like
        Symmetric perturbations of the exponent, shape ``s + (3, 3)`` (or ``(3, 3)``).

    Returns
    -------
    ndarray
        ``Q'``, shape of the broadcast ``s + (3, 3)``.
    """
    q0, s0, _ = equilibrium_moments(xi)
    b = _shift_zz(np.asarray(bprime, dtype=float))
    return (
        np.einsum("...ijkl,...kl->...ij", s0, b) - q0 * np.einsum("...kl,...kl->...", q0, b)[..., None, None]
    )


def covariance_from_moments(q0, s0):
    """``C_ab = Cov_0(pp:E_a, pp:E_b)`` from precomputed ``Q_0`` (``s + (3, 3)``) and ``S_0``."""
    e = _shift_zz(TRACELESS_BASIS)
    mean = np.einsum("...ij,aij->...a", q0, e)
    return np.einsum("...ijkl,aij,bkl->...ab", s0, e, e) - mean[..., :, None] * mean[..., None, :]


def sprime_zz_from_moments(q0, s0, t0zz, bprime):
    """``S':ẑẑ = (T_0:ẑẑ):B' - (S_0:ẑẑ)(Q_0:B')`` from precomputed moments; ``bprime`` of shape
    ``s + (m, 3, 3)`` for ``m`` perturbations (moments of shape ``s + ...``)."""
    b = _shift_zz(bprime)
    qb = np.einsum("...kl,...nkl->...n", q0, b)
    tb = np.einsum("...ijkl,...nkl->...nij", t0zz, b)
    return tb - s0[..., None, :, :, 2, 2] * qb[..., None, None]


def bprime_covariance(xi):
    """The map ``B' -> Q'`` in the traceless basis ``TRACELESS_BASIS``: the covariance matrix
    ``C_ab = Cov_0(pp:E_a, pp:E_b)``, symmetric positive definite for finite ξ.

    Parameters
    ----------
    xi : array_like
        Shape ``s``.

    Returns
    -------
    ndarray
        Shape ``s + (5, 5)``.
    """
    q0, s0, _ = _moments_for_linearization(xi)
    return covariance_from_moments(q0, s0)


def bprime_from_qprime(xi, qprime):
    """Invert the linearized Bingham map: the traceless ``B'`` whose ``Q'`` is the given one.

    Parameters
    ----------
    xi : float or array_like
        Shape ``s``.
    qprime : array_like
        Symmetric traceless perturbations of Q, shape ``s + (3, 3)``.

    Returns
    -------
    ndarray
        Traceless symmetric ``B'``, shape ``s + (3, 3)``.
    """
    qprime = np.asarray(qprime, dtype=float)
    coords = np.einsum("...ij,aij->...a", qprime, TRACELESS_BASIS)
    b = np.linalg.solve(bprime_covariance(xi), coords[..., None])[..., 0]
    return np.einsum("...a,aij->...ij", b, TRACELESS_BASIS)


def sprime_from_bprime(xi, bprime):
    """Fourth-moment perturbation ``S' = T_0:B' - S_0 (Q_0:B')`` for an exponent change ``B'``.

    Parameters
    ----------
    xi : float or array_like
        Shape ``s``.
    bprime : array_like
        Shape ``s + (3, 3)``.

    Returns
    -------
    ndarray
        Shape ``s + (3, 3, 3, 3)``.
    """
    q0, s0, t0 = equilibrium_moments(xi)
    b = _shift_zz(np.asarray(bprime, dtype=float))
    qb = np.einsum("...kl,...kl->...", q0, b)
    return np.einsum("...ijklmn,...mn->...ijkl", t0, b) - s0 * qb[..., None, None, None, None]
