"""The Bingham closure ``S_B(Q)``: the fourth moment of the Bingham distribution with second
moment Q, from the fitted table shipped in ``activefiber/data/bingham_closure.npz``.

Submodules: :mod:`.truth` (ground truth: exponents by Newton, moments by Bessel-reduced panel
quadrature), :mod:`.table` (the fitted table, its file format and a NumPy reference evaluator),
:mod:`.fit` (regenerates the file: ``python -m activefiber.closure.fit``). Evaluation per point
(eigen-decomposition, projection of infeasible Q, table, contraction) runs in the Rust engine.
"""

from __future__ import annotations

import functools

import numpy as np

from .table import DATA_FILE, Table

#: Eigenvalues below ``-TOLERANCE`` or ``|tr Q - 1| > TOLERANCE`` count as infeasible.
TOLERANCE = 1e-10
_ROWS = np.array([0, 0, 0, 1, 1, 2])
_COLS = np.array([0, 1, 2, 1, 2, 2])


@functools.lru_cache(maxsize=1)
def engine_closure():
    """The engine's closure object built from the shipped table (loaded once)."""
    from .. import _engine

    t = Table.load(DATA_FILE)
    return _engine.BinghamClosure(t.r_breaks, t.s_breaks, np.ascontiguousarray(t.coeffs), TOLERANCE)


def _sym_soa(name: str, x) -> np.ndarray:
    """Check a ``(..., 3, 3)`` symmetric array and return its ``(6, m)`` component layout."""
    x = np.asarray(x, dtype=float)
    if x.ndim < 2 or x.shape[-2:] != (3, 3):
        raise ValueError(f"{name}: shape {x.shape} is not allowed; expected (..., 3, 3)")
    if not np.isfinite(x).all():
        raise ValueError(f"{name}: contains non-finite values (NaN or inf); expected finite tensors")
    asym = np.abs(x - np.swapaxes(x, -1, -2)).max(initial=0.0)
    scale = max(1.0, np.abs(x).max(initial=0.0))
    if not asym <= 1e-12 * scale:
        raise ValueError(f"{name}: the matrices must be symmetric; max |{name} - {name}ᵀ| = {asym:.3g}")
    return np.ascontiguousarray(x.reshape(-1, 3, 3)[:, _ROWS, _COLS].T)


def _unpack(b6: np.ndarray, shape) -> np.ndarray:
    full = np.empty((b6.shape[1], 3, 3))
    full[:, _ROWS, _COLS] = b6.T
    full[:, _COLS, _ROWS] = b6.T
    return full.reshape(shape)


def contract(Q, A, return_projected: bool = False):
    """``S_B(Q):A``, i.e. ``(S_B(Q):A)_ij = S_ijkl A_kl``.

    Parameters
    ----------
    Q : array_like, shape (..., 3, 3)
        Symmetric second moments, trace 1, positive semi-definite (infeasible Q are projected
        onto that set and counted).
    A : array_like, shape (..., 3, 3)
        Symmetric tensors, same shape as Q.
    return_projected : bool
        Also return the number of infeasible Q that were projected.

    Returns
    -------
    B : ndarray, shape of A
    projected : int, if requested
    """
    q6 = _sym_soa("Q", Q)
    a6 = _sym_soa("A", A)
    if q6.shape != a6.shape:
        raise ValueError(f"A: shape {np.shape(A)} is not allowed; expected the shape of Q, {np.shape(Q)}")
    b6, count = engine_closure().contract(q6, a6)
    out = _unpack(b6, np.shape(A))
    return (out, count) if return_projected else out


def contract_fields(q6: np.ndarray, a6: np.ndarray, out: np.ndarray | None = None):
    """``S_B(Q):A`` on structure-of-arrays fields, as the time step stores them.

    Parameters
    ----------
    q6 : ndarray, shape (6, ...), float64, C-contiguous
        Q in the component order xx, xy, xz, yy, yz, zz (e.g. a ``(6, n, n, n)`` grid field).
    a6 : ndarray, shape (6, ...) or (k, 6, ...), float64, C-contiguous
        One or ``k`` stacked tensor fields; stacking shares the eigen-decomposition and the table
        evaluation of each point between them.
    out : ndarray, shape of ``a6``, float64, C-contiguous, optional
        Written with the result (nothing is allocated, as in the time step); it must not share
        memory with ``q6`` or ``a6``.

    Returns
    -------
    b6 : ndarray, shape of ``a6`` (``out`` itself when given)
    projected : int
        Number of points whose Q was infeasible beyond :data:`TOLERANCE` and was projected.
    """
    return engine_closure().contract(q6, a6, out)


def fourth_moment(Q, return_projected: bool = False):
    """The Bingham fourth moment ``S_ijkl = <p_i p_j p_k p_l>``.

    Parameters
    ----------
    Q : array_like, shape (..., 3, 3)
        Symmetric second moments (see :func:`contract`).

    Returns
    -------
    S : ndarray, shape Q.shape[:-2] + (3, 3, 3, 3)
    projected : int, if requested
    """
    q6 = _sym_soa("Q", Q)
    s, count = engine_closure().fourth_moment(q6)
    out = s.reshape(np.shape(Q)[:-2] + (3, 3, 3, 3))
    return (out, count) if return_projected else out


__all__ = ["contract", "contract_fields", "fourth_moment", "TOLERANCE", "Table"]
