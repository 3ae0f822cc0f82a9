"""Analytic problems in the unit sphere for the constrained solves (tests and benchmarks).

Rotating flow: ``u = (1 - r²) ω × x`` solves ``-Δu + ∇q = f`` with ``f = 10 ω × x`` inside and
``u = 0`` on ``r = 1`` (``q`` constant). Helmholtz: ``φ = eˣ cos y + z²`` has ``Δφ = 2``, so
``(I - κΔ)φ = φ - 2κ`` inside; outside, the right side is the boundary value extended
radially, ``φ(x / r)`` (as the engine extends Q outside the sphere). Errors are measured at
nodes with ``r < 0.8`` relative to the largest ``|exact|`` there.
"""

from __future__ import annotations

import numpy as np

OMEGA = np.array([0.3, -0.5, 0.8])
INTERIOR = 0.8
FACE_KINDS = ("face_x", "face_y", "face_z")


def rotating_flow(grid):
    """``(f, exact, inside)``, each of shape ``(3, n, n, n)`` on faces."""
    n = grid.n
    f = np.zeros((3, n, n, n))
    exact = np.zeros_like(f)
    inside = np.zeros(f.shape, dtype=bool)
    for c, kind in enumerate(FACE_KINDS):
        x = grid.nodes(kind)
        r2 = (x**2).sum(-1)
        v = np.cross(OMEGA, x)[..., c]
        f[c] = np.where(r2 < 1.0, 10.0 * v, 0.0)
        exact[c] = np.where(r2 < 1.0, (1.0 - r2) * v, 0.0)
        inside[c] = r2 < INTERIOR**2
    return f, exact, inside


def rotating_flow_exact(points):
    """Exact velocity at points ``(M, 3)`` inside the sphere."""
    r2 = (points**2).sum(-1, keepdims=True)
    return (1.0 - r2) * np.cross(OMEGA, points)


def phi(x):
    """The Helmholtz solution ``eˣ cos y + z²`` at points ``(..., 3)``."""
    return np.exp(x[..., 0]) * np.cos(x[..., 1]) + x[..., 2] ** 2


def helmholtz(grid, kappa, markers, radius=1.0):
    """``(g, b, exact, inside)`` for two fields ``φ`` and ``-φ``: ``g`` ``(2, n, n, n)``,
    ``b`` ``(Nb, 2)`` the boundary values at the markers' radial projections onto the sphere."""
    x = grid.nodes("center")
    r = np.sqrt((x**2).sum(-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        g1 = np.where(r < radius, phi(x) - 2.0 * kappa, phi(radius * x / r[..., None]))
    g = np.stack([g1, -g1])
    on_sphere = radius * markers / np.linalg.norm(markers, axis=1)[:, None]
    b = np.stack([phi(on_sphere), -phi(on_sphere)], axis=1)
    ex = phi(x)
    exact = np.stack([ex, -ex])
    inside = np.broadcast_to(r < INTERIOR, exact.shape)
    return g, b, exact, inside


def relative_error(u, exact, inside):
    """``max |u - exact|`` over ``inside`` relative to ``max |exact|`` there."""
    return float(np.abs(u - exact)[inside].max() / np.abs(exact[inside]).max())


def between_markers(markers):
    """Midpoints of every marker and its nearest neighbour, projected onto the markers' sphere."""
    from scipy.spatial import cKDTree

    _, idx = cKDTree(markers).query(markers, k=2)
    mid = 0.5 * (markers + markers[idx[:, 1]])
    radius = np.linalg.norm(markers, axis=1).mean()
    return radius * mid / np.linalg.norm(mid, axis=1)[:, None]


def observed_order(h, err):
    """Least-squares slope of ``log err`` against ``log h``."""
    return float(np.polyfit(np.log(h), np.log(err), 1)[0])
