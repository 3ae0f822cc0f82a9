"""Statistics of a trajectory, as in the paper's section "Numerical simulations".

Functions on arrays only (NumPy/SciPy; the Rust engine is not imported):

- ``displacement_correlation(X0, X1, bins)``: spatial autocorrelation ``C(r)`` of the displacement
  map ``d = X1 - X0`` with the paper's pair-count normalization (a rigid translation gives 1);
- ``fiber_nematic(X, centers, radius)``: the fiber nematic tensor ``Q_f = <τ̂τ̂ - I/3>`` over balls,
  its scalar order ``s_f`` and director;
- ``suspension_order(Q)``: the suspension's scalar order ``s = (3 λ_max(Q) - 1)/2``;
- ``persistence_length(X, window)``: the effective persistence length fitted in windows;
- ``split_fibers(X, offsets)``: the points of each fiber of a scene with several.

The fiber functions take ``offsets`` (a run file's ``Run.fiber_offsets``) for several fibers:
segments and windows then lie within one fiber. ``displacement_correlation`` needs none: it
pairs every point with every other, of the same fiber or not.
- cross-section helpers (``cell_centers``, ``cross_section``, ``section_points``, ``disk_mask``,
  ``near_plane``) and time-series helpers taking a sequence of frames (``*_series``,
  ``displacement_correlation_lags``).

Lengths are in units of the sphere radius R = 1. Definitions, estimators and their errors are in
``docs/analysis.md``.

This module is the public one. The displacement correlation is defined here (so that
``EXACT_MAX_POINTS``, read at each call, can be changed on this module); the nematic order,
the persistence length and the cross sections live in private modules by concern
(``_analysis_order``, ``_analysis_conformation``, ``_analysis_sections``, with the shared checks
in ``_analysis_common``) and are re-exported here under their names.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from . import _pairs
from ._analysis_common import UndefinedStatisticError, _points, _tangents, split_fibers  # noqa: F401
from ._analysis_conformation import persistence_length, persistence_length_series  # noqa: F401
from ._analysis_order import (  # noqa: F401
    DEFAULT_NEMATIC_RADIUS,
    _full_tensor,
    _order_from_second_moment,
    fiber_nematic,
    fiber_nematic_series,
    suspension_order,
    suspension_order_series,
)
from ._analysis_sections import (  # noqa: F401
    cell_centers,
    cross_section,
    disk_mask,
    near_plane,
    section_points,
)

__all__ = [
    "EXACT_MAX_POINTS", "DEFAULT_SAMPLED_PAIRS", "DEFAULT_NEMATIC_RADIUS",
    "displacement_correlation", "displacement_correlation_lags",
    "fiber_nematic", "fiber_nematic_series", "suspension_order", "suspension_order_series",
    "persistence_length", "persistence_length_series", "split_fibers",
    "cell_centers", "cross_section", "disk_mask", "near_plane", "section_points",
]

# Largest number of points for which method="auto" sums over every pair.
EXACT_MAX_POINTS = 10_000
# Pairs drawn by the sampled estimator unless told otherwise.
DEFAULT_SAMPLED_PAIRS = 10_000_000


# -------------------------------------------------------------------- displacement correlation


def _bin_edges(bins, x0: np.ndarray) -> np.ndarray:
    if np.ndim(bins) == 0:
        nb = int(bins)
        if nb != bins or nb < 1:
            raise ValueError(f"bins = {bins!r}; expected a positive integer or increasing edges")
        r_max = 2.0 * np.linalg.norm(x0 - x0.mean(axis=0), axis=1).max()
        if r_max == 0:
            raise ValueError("X0 has all points at one place; no pair distance to bin")
        return np.linspace(0.0, r_max, nb + 1)
    edges = np.asarray(bins, dtype=np.float64)
    if edges.ndim != 1 or len(edges) < 2 or not (np.diff(edges) > 0).all():
        raise ValueError(f"bins = {bins!r}; expected a positive integer or at least two "
                         "strictly increasing edges")
    return edges


def displacement_correlation(X0, X1, bins=50, *, method: str = "auto",
                             n_pairs: int = DEFAULT_SAMPLED_PAIRS, seed=0,
                             return_stderr: bool = False):
    """Spatial autocorrelation of the displacement map ``d = X1 - X0``.

    The paper's definition, with the points equally weighted (a uniform discretization in
    arclength, or tracers)::

        C(r) = [Σ_{i<j, r_ij in bin} d_i·d_j / #{i<j, r_ij in bin}] / [(1/M) Σ_i |d_i|²],

    ``r_ij = |X0_i - X0_j|``. A rigid translation gives ``C ≡ 1``; a rigid rotation about an axis
    gives ``C = 1 - r²/(2a²)`` for points at distance ``a`` from the axis.

    Parameters
    ----------
    X0, X1 : array_like, shape (M, 3)
        Positions at ``t`` and ``t + Δt`` (the same points, in the same order).
    bins : int or array_like of float
        Number of equal bins on ``[0, 2 max_i |X0_i - mean(X0)|]`` (a bound on the largest pair
        distance, equal to it for a centrally symmetric set), or increasing bin edges. Bins are
        ``[e_k, e_{k+1})`` with the last one closed; pairs outside are dropped.
    method : {"auto", "exact", "sampled"}
        ``"exact"`` sums over all ``M(M-1)/2`` pairs in memory-bounded blocks; ``"sampled"`` averages
        over ``n_pairs`` pairs drawn uniformly with replacement; ``"auto"`` is exact for
        ``M <= EXACT_MAX_POINTS`` (10⁴) and sampled beyond.
    n_pairs : int
        Pairs drawn by the sampled estimator (default 10⁷).
    seed : int or numpy.random.Generator
        Random source of the sampled estimator (results are reproducible for a fixed seed).
    return_stderr : bool
        Also return the standard error of each ``C`` value (zero for the exact sum).

    Returns
    -------
    r : ndarray, shape (nbins,)
        Bin centres.
    C : ndarray, shape (nbins,)
        ``C`` per bin; NaN for a bin without pairs. ``d ≡ 0`` raises
        ``UndefinedStatisticError`` (a ``ValueError``): C is 0/0 there.
    stderr : ndarray, shape (nbins,)
        Only with ``return_stderr``: sampled estimator ``s_k / sqrt(n_k) / <|d|²>`` with ``s_k``
        the sample standard deviation of ``d_i·d_j`` over the ``n_k`` drawn pairs in bin ``k``
        (NaN if ``n_k < 2``); 0 for the exact sum.
    """
    x0 = _points(X0, "X0", min_points=2)
    x1 = _points(X1, "X1")
    if x1.shape != x0.shape:
        raise ValueError(f"X1 has shape {x1.shape}; expected the shape of X0, {x0.shape}")
    if method not in ("auto", "exact", "sampled"):
        raise ValueError(f"method = {method!r}; expected 'auto', 'exact' or 'sampled'")
    if method == "auto":
        method = "exact" if len(x0) <= EXACT_MAX_POINTS else "sampled"
    edges = _bin_edges(bins, x0)
    binner = _pairs.Binner(edges)
    d = x1 - x0
    norm = np.einsum("ij,ij->", d, d) / len(d)
    if norm == 0:
        raise UndefinedStatisticError("X1 equals X0: the displacement is zero everywhere, and C(r) = <d_i·d_j> / "
                                      "<|d|²> is undefined (0/0); expected points that moved")
    with np.errstate(invalid="ignore", divide="ignore"):
        if method == "exact":
            counts, sums = _pairs.exact_sums(x0, d, binner)
            c = sums / counts / norm
            err = np.where(counts > 0, 0.0, np.nan)
        else:
            n_pairs = int(n_pairs)
            if n_pairs < 1:
                raise ValueError(f"n_pairs = {n_pairs}; expected a positive integer")
            counts, mean, m2 = _pairs.sampled_moments(x0, d, binner, n_pairs,
                                                      np.random.default_rng(seed))
            c = np.where(counts > 0, mean, np.nan) / norm
            err = np.sqrt(m2 / (counts - 1) / counts) / abs(norm)
            err[counts < 2] = np.nan
    r = 0.5 * (edges[1:] + edges[:-1])
    return (r, c, err) if return_stderr else (r, c)


# --------------------------------------------------------------------------------- time series


def displacement_correlation_lags(frames: Sequence, lags: Iterable[int], bins=50,
                                  origins: Iterable[int] = (0,), **kwargs):
    """``C(r)`` for several time lags, averaged over time origins.

    Parameters
    ----------
    frames : sequence of array_like, each (M, 3)
        Positions at equally spaced output times (indexable, e.g. a list or an HDF5 dataset).
    lags : iterable of int
        Lags in frames (``Δt = lag`` times the output interval).
    bins : int or array_like
        As in ``displacement_correlation``; an integer is turned into edges once, from the
        largest bound over the origin frames, so every lag shares the bins.
    origins : iterable of int
        Frames used as ``t`` (those outside the frames are ignored); pairs
        ``(origin, origin + lag)`` past the last frame are skipped.
    **kwargs
        Passed to ``displacement_correlation`` (``method``, ``n_pairs``, ``seed``).

    Returns
    -------
    r : ndarray, shape (nbins,)
    C : ndarray, shape (len(lags), nbins)
        The mean of ``C`` over the usable origins (NaN where none is usable).
    """
    lags = [int(a) for a in lags]
    origins = [int(o) for o in origins if 0 <= int(o) < len(frames)]
    if not origins:
        raise ValueError(f"origins select no frame of the {len(frames)} given")
    if np.ndim(bins) == 0:
        bins = max((_bin_edges(bins, _points(frames[o], f"frames[{o}]")) for o in origins),
                   key=lambda e: e[-1])
    edges = _bin_edges(bins, None)
    out = np.full((len(lags), len(edges) - 1), np.nan)
    for n, lag in enumerate(lags):
        curves = []
        for o in origins:
            if o + lag < len(frames):
                try:
                    curves.append(displacement_correlation(frames[o], frames[o + lag], edges, **kwargs)[1])
                except UndefinedStatisticError:  # no motion between these frames: not a usable origin
                    pass
        if curves:
            with np.errstate(invalid="ignore"):
                out[n] = np.nanmean(np.array(curves), axis=0) if len(curves) > 1 else curves[0]
    return 0.5 * (edges[1:] + edges[:-1]), out
