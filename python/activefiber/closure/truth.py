"""Ground truth for the Bingham closure: exponents and moments of the Bingham distribution.

The Bingham distribution on the unit sphere, ``ψ(p) ∝ exp(λ1 p1² + λ2 p2² + λ3 p3²)`` in the
eigenframe of ``Q = <pp>``, is fixed by the eigenvalues ``μ1 ≥ μ2 ≥ μ3`` (sum 1) of Q. The
exponents are found by Newton's method (``λ3 = 0``; the Jacobian is the covariance of ``p_i²``) and
the fourth moments ``S_iijj = <p_i² p_j²>`` follow from the same quadrature. Newton works in
``(κ, λ2) = (λ1 - λ2, λ2)`` on the residuals ``(μ1 - μ2, μ3)``: near ``μ3 = 0`` both exponents are
huge (``~ 1/(2 μ3)``) while κ stays moderate, and S depends on κ at full sensitivity, so κ must not be
formed as a difference of two large numbers.

Quadrature: polar axis along the first eigenvector, ``t = p1 = cos θ``, ``p2 = sin θ cos φ``,
``p3 = sin θ sin φ``. The azimuthal integrals are done analytically,
``∫ exp(c cos 2φ) cos^k(2φ) dφ`` in terms of the modified Bessel functions ``I0, I1, I2`` of
``c = λ2 (1 - t²) / 2`` (exponentially scaled, so nothing overflows), leaving a smooth positive
integrand in ``u = 1 - t`` with a boundary layer at ``u = 0`` whose width is ``1 / (2 (λ1 - λ2))``
(prolate peak) or ``1 / λ2`` (girdle through the pole). It is integrated with Gauss–Legendre panels
graded geometrically towards ``u = 0``, the finest panel below a fifth of the narrowest width, so
the rule resolves every peak width the exponents produce. Self-consistency (halving the panels and
raising the order) holds to ~3e-13 in S up to ``λ ~ 1e6`` (``μ3 ~ 3e-7``).
"""

from __future__ import annotations

import numpy as np
from scipy.special import ive

GAUSS_ORDER = 24


def _panel_rule(finest: float, order: int = GAUSS_ORDER):
    """Nodes and weights on ``u ∈ [0, 1]`` with panels ``[0, f], [f, 2f], [2f, 4f], ..., [., 1]``."""
    levels = max(1, int(np.ceil(np.log2(1.0 / finest))))
    edges = np.concatenate([[0.0], 2.0 ** -np.arange(levels, -1, -1)])
    x, w = np.polynomial.legendre.leggauss(order)
    a, b = edges[:-1, None], edges[1:, None]
    nodes = (0.5 * (b - a) * x + 0.5 * (b + a)).ravel()
    weights = (0.5 * (b - a) * w).ravel()
    return nodes, weights


def _moments(kappa, lam2):
    """Second and fourth moments for exponents ``(λ2 + κ, λ2, 0)``, points grouped by the panel
    grading their exponents need. Working with ``κ = λ1 - λ2`` keeps it to full relative
    precision when both exponents are huge (girdles near ``μ3 = 0``)."""
    kappa = np.asarray(kappa, float)
    lam2 = np.asarray(lam2, float)
    width = np.minimum(0.5 / np.maximum(kappa, 1.0), 1.0 / np.maximum(lam2, 1.0))
    levels = np.ceil(np.log2(5.0 / width)).astype(int)
    m2 = np.empty(kappa.shape + (3,))
    m4 = np.empty(kappa.shape + (3, 3))
    for lev in np.unique(levels):
        sel = levels == lev
        m2[sel], m4[sel] = _moments_rule(kappa[sel], lam2[sel], 2.0 ** -float(lev))
    return m2, m4


def _moments_rule(kappa, lam2, finest):
    """Moments for exponents ``(λ2 + κ, λ2, 0)`` on the panel rule with finest panel ``finest``.

    Returns ``m2`` of shape ``(m, 3)`` (``<p_i²>``) and ``m4`` of shape ``(m, 3, 3)``
    (``<p_i² p_j²>``).
    """
    kappa = np.asarray(kappa, float)[:, None]
    lam2 = np.asarray(lam2, float)[:, None]
    u, w = _panel_rule(finest)
    u = u[None, :]
    t = 1.0 - u
    s2 = u * (2.0 - u)  # 1 - t², without cancellation
    c = 0.5 * lam2 * s2
    # exp(λ1 t² + c - λ1) I_k(c) = g ive_k(c) with g = exp(-κ (1 - t²) + |c| - c) (<= 1 for κ ≥ 0).
    g = np.exp(-kappa * s2 + np.abs(c) - c)
    j0, j1, j2 = ive(0, c), ive(1, c), ive(2, c)
    # <cos² φ>, <cos⁴ φ>, <cos² φ sin² φ> at fixed t (times j0); sin² φ terms use j0 - j1.
    # (j0 - j2) = 2 j1 / c without cancellation; at small c use the difference directly.
    small = np.abs(c) < 1.0
    j0m2 = np.where(small, j0 - j2, 2.0 * j1 / np.where(small, 1.0, c))
    cos2 = 0.5 * (j0 + j1)
    sin2 = 0.5 * (j0 - j1)
    sc = 0.125 * j0m2
    cos4 = 0.25 * (j0 + 2.0 * j1) + 0.125 * (j0 + j2)
    sin4 = 0.25 * (j0 - 2.0 * j1) + 0.125 * (j0 + j2)
    gw = g * w[None, :]
    z = (gw * j0).sum(1)
    t2 = t * t
    m2 = np.stack([(gw * t2 * j0).sum(1), (gw * s2 * cos2).sum(1), (gw * s2 * sin2).sum(1)], 1)
    s22 = s2 * s2
    m4 = np.empty((kappa.shape[0], 3, 3))
    m4[:, 0, 0] = (gw * t2 * t2 * j0).sum(1)
    m4[:, 0, 1] = m4[:, 1, 0] = (gw * t2 * s2 * cos2).sum(1)
    m4[:, 0, 2] = m4[:, 2, 0] = (gw * t2 * s2 * sin2).sum(1)
    m4[:, 1, 1] = (gw * s22 * cos4).sum(1)
    m4[:, 2, 2] = (gw * s22 * sin4).sum(1)
    m4[:, 1, 2] = m4[:, 2, 1] = (gw * s22 * sc).sum(1)
    return m2 / z[:, None], m4 / z[:, None, None]


def _solve_kappa(mu1, mu2, tol: float = 2e-16, max_iter: int = 100):
    """Newton for ``(κ, λ2) = (λ1 - λ2, λ2)`` matching ``μ1 - μ2`` and ``μ3``; returns (m, 2)."""
    mu1 = np.atleast_1d(np.asarray(mu1, float))
    mu2 = np.atleast_1d(np.asarray(mu2, float))
    mu3 = 1.0 - mu1 - mu2
    if np.any(mu3 <= 0) or np.any(mu2 < mu3 - 1e-14) or np.any(mu1 < mu2 - 1e-14):
        raise ValueError("mu: eigenvalues must satisfy mu1 >= mu2 >= mu3 > 0 with mu3 = 1 - mu1 - mu2")
    # Residuals in (μ1 - μ2, μ3), each integrated directly, so both stay accurate relative to
    # their own size when μ3 is tiny (the Jacobian then has no cancellation either).
    target = np.stack([mu1 - mu2, mu3], 1)
    # Unknowns (κ, λ2) = (λ1 - λ2, λ2). Tangent-plane Gaussian guess λ_i = 1/(2 μ3) - 1/(2 μ_i),
    # right in the aligned limits.
    lam = np.stack([0.5 / mu2 - 0.5 / mu1, 0.5 / mu3 - 0.5 / mu2], 1)
    lam = np.maximum(lam, 0.0)
    active = np.ones(mu1.shape, bool)
    for _ in range(max_iter):
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            break
        m2, m4 = _moments(lam[idx, 0], lam[idx, 1])
        res = np.stack([m2[:, 0] - m2[:, 1], m2[:, 2]], 1) - target[idx]
        cov = m4 - m2[:, :, None] * m2[:, None, :]  # cov(p_i², p_j²) = d<p_i²>/dλ_j
        jac = np.empty((idx.size, 2, 2))
        jac[:, 0, 0] = cov[:, 0, 0] - cov[:, 1, 0]  # d(μ1 - μ2)/dκ
        jac[:, 0, 1] = cov[:, 1, 2] - cov[:, 0, 2]  # d(μ1 - μ2)/dλ2 at fixed κ
        jac[:, 1, 0] = cov[:, 2, 0]  # dμ3/dκ
        jac[:, 1, 1] = -cov[:, 2, 2]  # dμ3/dλ2 at fixed κ
        step = np.linalg.solve(jac, res[..., None])[..., 0]
        # Damp steps that would leave the region around λ1 ≥ λ2 ≥ 0 (the solution lies in it).
        new = lam[idx] - step
        scale = np.ones(idx.size)
        for _k in range(60):
            bad = (new[:, 0] < -1.0) | (new[:, 1] < -1.0)
            if not bad.any():
                break
            scale[bad] *= 0.5
            new[bad] = lam[idx][bad] - scale[bad, None] * step[bad]
        lam[idx] = new
        # Quadratic convergence: after a relative step of 1e-10 in each unknown the error is at
        # round-off (κ is tested against itself, not against the much larger λ2).
        done = (np.abs(step) <= 1e-10 * (1.0 + np.abs(lam[idx]))).all(1)
        done |= np.abs(res).max(1) <= tol
        # At huge exponents the quadrature's own noise (~1e-13 in μ1 - μ2) is the floor.
        done |= (np.abs(res[:, 0]) <= 1e-13) & (np.abs(res[:, 1]) <= 1e-13 * target[idx, 1])
        active[idx[done]] = False
    if active.any():
        raise RuntimeError(f"Bingham Newton did not converge at {int(active.sum())} points")
    return lam


def bingham_exponents(mu1, mu2):
    """Exponents ``(λ1, λ2)`` (with ``λ3 = 0``) of the Bingham distribution with eigenvalues μ.

    Parameters
    ----------
    mu1, mu2 : array_like, shape (m,)
        Largest and middle eigenvalues of Q; ``μ3 = 1 - μ1 - μ2`` must satisfy
        ``μ1 ≥ μ2 ≥ μ3 > 0``.

    Returns
    -------
    lam : ndarray, shape (m, 2)
    """
    k = _solve_kappa(mu1, mu2)
    return np.stack([k[:, 0] + k[:, 1], k[:, 1]], 1)


def eigenframe_moments(mu1, mu2):
    """Ground-truth eigenframe fourth moments ``S_iijj`` for eigenvalues ``(μ1, μ2, 1 - μ1 - μ2)``.

    Parameters
    ----------
    mu1, mu2 : array_like, shape (m,)
        Ordered eigenvalues ``μ1 ≥ μ2 ≥ μ3 > 0``.

    Returns
    -------
    S : ndarray, shape (m, 3, 3)
        ``S[:, i, j] = <p_i² p_j²>``; rows sum to μ.
    """
    k = _solve_kappa(mu1, mu2)
    _, m4 = _moments(k[:, 0], k[:, 1])
    return m4
