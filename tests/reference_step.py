"""A straightforward NumPy implementation of the periodic suspension step.

The same discretization as the engine (MAC grid, docs/model.md §2.1 and §2.5) written
array-at-a-time with ``numpy.roll``: the independent check of the engine's step in the tests and
the baseline of ``benchmarks/step.py``. Not for production: it allocates freely and runs on one
core.
"""

from __future__ import annotations

import numpy as np

from activefiber.tensors import SYM_INDEX as SYM


def _shift(f, axis, s):
    return np.roll(f, -s, axis=axis)


def _component(q, a, b):
    return q[SYM.index((min(a, b), max(a, b)))]


def tensor_divergence(q, h):
    """``∇·Q`` on the faces (3, n, n, n) of a symmetric centre field ``q`` (6, n, n, n)."""
    sh = _shift
    n = q.shape[-1]
    f = np.zeros((3, n, n, n))
    for a in range(3):
        for b in range(3):
            qab = _component(q, a, b)
            if a == b:
                f[a] += (qab - sh(qab, a, -1)) / h
            else:
                avg = qab + sh(qab, a, -1)
                f[a] += (sh(avg, b, 1) - sh(avg, b, -1)) / (4 * h)
    return f


def velocity_gradient(u, h):
    """``∇u`` at the centres (3, 3, n, n, n), ``g[a, b] = ∂u_a/∂x_b``, of a face velocity."""
    sh = _shift
    n = u.shape[-1]
    g = np.empty((3, 3, n, n, n))
    for a in range(3):
        for b in range(3):
            if a == b:
                g[a, b] = (sh(u[a], a, 1) - u[a]) / h
            else:
                g[a, b] = (sh(u[a], b, 1) - sh(u[a], b, -1) + sh(sh(u[a], a, 1), b, 1) - sh(sh(u[a], a, 1), b, -1)) / (4 * h)
    return g


def full_tensor(q):
    """(n, n, n, 3, 3) from the 6 components."""
    full = np.empty(q.shape[1:] + (3, 3))
    for c, (a, b) in enumerate(SYM):
        full[..., a, b] = full[..., b, a] = q[c]
    return full


def closure_contract(q, A, table):
    """``S_B(Q):A`` (n, n, n, 3, 3) with the closure evaluated by the NumPy table, ``A`` (3, 3, n, n, n)
    symmetric."""
    n = q.shape[-1]
    mu, V = np.linalg.eigh(full_tensor(q))
    mu = mu[..., ::-1]
    V = V[..., ::-1]
    S = table.moments(mu[..., 0].ravel(), mu[..., 1].ravel(), mu[..., 2].ravel()).reshape(n, n, n, 3, 3)
    At = np.einsum("...ia,ij...,...jb->...ab", V, A, V)
    # (S:A)' in the eigenframe: diagonal a: Σ_b S_aabb A'_bb; off-diagonal 2 S_aabb A'_ab
    SA = np.einsum("...ab,...bb->...a", S, At)
    SAt = 2 * S * At
    SAt[..., [0, 1, 2], [0, 1, 2]] = SA
    return np.einsum("...ia,...ab,...jb->...ij", V, SAt, V)


def numpy_step(q, h, dt, sigma_a, d_t, d_r, table, grid):
    """One step of the periodic suspension without fiber.

    Parameters
    ----------
    q : ndarray, shape (6, n, n, n)
        Q at the cell centres (components xx, xy, xz, yy, yz, zz).
    h, dt, sigma_a, d_t, d_r : float
        Grid spacing, time step, sign of the dipole strength, diffusivities.
    table : activefiber.closure.table.Table
        The Bingham closure table (evaluated in NumPy).
    grid : activefiber.grid.PeriodicGrid
        For the FFT Stokes and screened Poisson solves.

    Returns
    -------
    ndarray, shape (6, n, n, n)
        Q after one step.
    """
    sh = _shift
    u, _ = grid.solve_stokes(np.ascontiguousarray(sigma_a * tensor_divergence(q, h)))
    g = velocity_gradient(u, h)
    SEx = closure_contract(q, 0.5 * (g + g.transpose(1, 0, 2, 3, 4)), table)
    H = np.empty_like(q)
    for c, (a, b) in enumerate(SYM):
        adv = sum(0.5 * (u[d] + sh(u[d], d, 1)) * (sh(q[c], d, 1) - sh(q[c], d, -1)) / (2 * h) for d in range(3))
        gq = sum(g[a, k] * _component(q, k, b) + _component(q, a, k) * g[b, k] for k in range(3))
        iso = 1 / 3 if a == b else 0.0
        H[c] = q[c] + dt * (-adv + gq - 2 * SEx[..., a, b] - 6 * d_r * (q[c] - iso))
    return grid.solve_helmholtz(np.ascontiguousarray(H), d_t * dt)
