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

from .._arrays import real_input
from .table import DATA_FILE, Table

#: Eigenvalues below ``-TOLERANCE`` or ``|tr Q - 1| > TOLERANCE`` count as infeasible.
TOLERANCE = 1e-10


@functools.lru_cache(maxsize=1)
def engine_closure():
    """The engine's closure object built from the shipped table (loaded once)."""
    from .. import _engine

    t = Table.load(DATA_FILE)
    return _engine.BinghamClosure(t.r_breaks, t.s_breaks, np.ascontiguousarray(t.coeffs), TOLERANCE)


def _tensors(name: str, x) -> np.ndarray:
    """``x`` as a C-contiguous float64 ``(..., 3, 3)`` array (no copy when it already is one;
    complex refused); the engine checks that it is finite, within the closure's domain
    (``|Q_ij| <= 1e3``) and symmetric."""
    x = real_input(name, x, check_finite=False)  # the engine checks finiteness and the domain
    if x.ndim < 2 or x.shape[-2:] != (3, 3):
        raise ValueError(f"{name}: shape {x.shape} is not allowed; expected (..., 3, 3)")
    return x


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
    q, a = _tensors("Q", Q), _tensors("A", A)
    if q.shape != a.shape:
        raise ValueError(f"A: shape {a.shape} is not allowed; expected the shape of Q, {q.shape}")
    out, count = engine_closure().contract_tensors(q, a)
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
    return engine_closure().contract(real_input("q6", q6, check_finite=False), real_input("a6", a6, check_finite=False), out)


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
    out, count = engine_closure().fourth_moment_tensors(_tensors("Q", Q))
    return (out, count) if return_projected else out


__all__ = ["contract", "contract_fields", "fourth_moment", "TOLERANCE", "Table"]
