"""Nematic order: the fiber nematic tensor over balls, the suspension's scalar order, and their
time series (private; re-exported by ``activefiber.analysis``). Apart from the correlations and
the conformation statistics because it is the only part that works on second-moment tensors."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from scipy.spatial import cKDTree

from ._analysis_common import _points, _segments
from .tensors import SYM_INDEX, SYM_NAMES, from_sym6

# Default ball radius of the fiber nematic tensor: one tenth of the sphere diameter (R = 1).
DEFAULT_NEMATIC_RADIUS = 0.2


def _order_from_second_moment(m: np.ndarray):
    """Scalar order ``(3 λ_max - 1)/2`` and unit principal eigenvector of trace-one symmetric
    tensors ``m`` of shape (K, 3, 3); the director's largest-magnitude component is positive."""
    lam, vec = np.linalg.eigh(m)
    director = vec[..., :, -1]
    big = np.take_along_axis(director, np.abs(director).argmax(axis=-1)[..., None], axis=-1)
    director = director * np.where(big < 0, -1.0, 1.0)
    return 0.5 * (3.0 * lam[..., -1] - 1.0), director


def fiber_nematic(X, centers, radius: float = DEFAULT_NEMATIC_RADIUS, offsets=None) -> dict:
    """Fiber nematic tensor ``Q_f = <τ̂τ̂ - I/3>`` over balls, with its order and director.

    The average over the ball of radius ``radius`` about each centre is over the fiber's segments
    whose midpoints lie in the closed ball, weighted by segment length (a discretization of the
    arclength average; a plain mean for equal segments); ``τ̂`` is the unit segment tangent.

    The scalar order is ``s_f = (3 λ_max(<τ̂τ̂>) - 1)/2 = (3/2) λ_max(Q_f)``: 1 for parallel
    segments, 0 for isotropic ones. (The paper prints ``(3 λ_max(Q_f) - 1)/2`` for its traceless
    ``Q_f``; that formula belongs to the trace-one moment ``<τ̂τ̂>``, as for the suspension's Q.)

    Parameters
    ----------
    X : array_like, shape (N, 3)
        Fiber points in order along the fiber, ``N >= 2``.
    centers : array_like, shape (..., 3)
        Ball centres.
    radius : float
        Ball radius (default 0.2: one tenth of the diameter of the unit sphere).
    offsets : array_like of int, optional
        Several fibers in ``X``, fiber ``c`` at points ``offsets[c] .. offsets[c + 1]``: the
        average is over the segments of all fibers (none joins two fibers).

    Returns
    -------
    dict with, for centres of shape ``(...)``:
        ``"Q_f"`` (..., 3, 3), ``"s_f"`` (...), ``"director"`` (..., 3) the unit principal
        eigenvector of ``Q_f`` (sign: largest-magnitude component positive), ``"count"`` (...)
        the number of segments in the ball and ``"length"`` (...) their total length. A ball
        without segments has ``count = 0``, ``length = 0`` and NaN in ``Q_f``, ``s_f`` and
        ``director``.
    """
    x = _points(X, "X", min_points=2)
    c = np.asarray(centers, dtype=np.float64)
    if c.ndim < 1 or c.shape[-1] != 3:
        raise ValueError(f"centers has shape {c.shape}; expected (..., 3)")
    if not np.isfinite(c).all():
        raise ValueError("centers has non-finite entries; all coordinates must be finite")
    if not radius > 0:
        raise ValueError(f"radius = {radius!r}; expected a positive length")
    tau, length, mid = _segments(x, "X", offsets)
    flat = c.reshape(-1, 3)
    k = len(flat)
    pairs = cKDTree(flat).sparse_distance_matrix(cKDTree(mid), float(radius),
                                                 output_type="ndarray")
    ball, seg = pairs["i"], pairs["j"]
    w = length[seg]
    total = np.bincount(ball, w, minlength=k)
    moment = np.full((k, 3, 3), np.nan)
    full = total > 0
    for a, b in SYM_INDEX:
        s = np.bincount(ball, w * tau[seg, a] * tau[seg, b], minlength=k)[full] / total[full]
        moment[full, a, b] = moment[full, b, a] = s
    s_f = np.full(k, np.nan)
    director = np.full((k, 3), np.nan)
    if full.any():
        s_f[full], director[full] = _order_from_second_moment(moment[full])
    shape = c.shape[:-1]
    return {
        "Q_f": (moment - np.eye(3) / 3.0).reshape(shape + (3, 3)),
        "s_f": s_f.reshape(shape),
        "director": director.reshape(shape + (3,)),
        "count": np.bincount(ball, minlength=k).reshape(shape),
        "length": total.reshape(shape),
    }


def _full_tensor(Q, layout: str, axis: int) -> np.ndarray:
    q = np.asarray(Q, dtype=np.float64)
    if layout == "full":
        if q.ndim < 2 or q.shape[-2:] != (3, 3):
            raise ValueError(f"Q has shape {q.shape}; layout 'full' expects (..., 3, 3)")
        return q
    if layout != "sym6":
        raise ValueError(f"layout = {layout!r}; expected 'full' or 'sym6'")
    if q.ndim < 1 or not -q.ndim <= axis < q.ndim or q.shape[axis] != 6:
        raise ValueError(f"Q has shape {q.shape} and axis = {axis}; layout 'sym6' expects "
                         f"6 components ({', '.join(SYM_NAMES)}) along that axis")
    return from_sym6(q, axis)


def suspension_order(Q, layout: str = "full", axis: int = 0) -> np.ndarray:
    """Scalar nematic order ``s = (3 λ_max(Q) - 1)/2`` of the suspension, per point.

    For the model's normalization ``tr Q = 1``: ``s = 0`` for the isotropic ``Q = I/3``, ``s = 1``
    for the uniaxial delta ``Q = pp``. (The paper's text once prints ``3(λ_max - 1)/2``; its
    figure captions and this function use ``(3 λ_max - 1)/2``.)

    Parameters
    ----------
    Q : array_like
        ``layout="full"``: shape (..., 3, 3), symmetric (the lower triangle is read).
        ``layout="sym6"``: 6 components xx, xy, xz, yy, yz, zz along ``axis``, e.g. the grid's
        ``(6, n, n, n)`` field with ``axis=0``.
    layout : {"full", "sym6"}
    axis : int
        Component axis for ``layout="sym6"``.

    Returns
    -------
    s : ndarray
        Shape of ``Q`` without its tensor axes.
    """
    return 0.5 * (3.0 * np.linalg.eigvalsh(_full_tensor(Q, layout, axis))[..., -1] - 1.0)


def fiber_nematic_series(frames: Iterable, centers=None,
                         radius: float = DEFAULT_NEMATIC_RADIUS, offsets=None) -> dict:
    """``fiber_nematic`` for each frame, stacked, with the mean order ``"s_f_mean"`` (T,) over
    the non-empty balls. ``centers=None`` uses each frame's own segment midpoints (a local order
    averaged along the fibers); otherwise fixed centres of shape (..., 3). ``offsets``: several
    fibers, as in ``fiber_nematic``."""
    keys = ("Q_f", "s_f", "director", "count", "length")
    out = {k: [] for k in keys}
    means = []
    for x in frames:
        x = _points(x, "frame", min_points=2)
        c = _segments(x, "frame", offsets)[2] if centers is None else centers
        res = fiber_nematic(x, c, radius, offsets)
        for k in keys:
            out[k].append(res[k])
        full = res["count"] > 0
        means.append(res["s_f"][full].mean() if full.any() else np.nan)
    series = {"s_f_mean": np.array(means)}
    if centers is not None:
        series.update({k: np.array(v) for k, v in out.items()})
    return series


def suspension_order_series(frames: Iterable, layout: str = "sym6", axis: int = 0,
                            mask=None) -> np.ndarray:
    """Mean ``suspension_order`` of each frame, shape (T,); ``mask`` (boolean, the shape of the
    order field, e.g. the cells inside the sphere) restricts the mean."""
    out = []
    for q in frames:
        s = suspension_order(q, layout, axis)
        if mask is not None:
            s = s[np.broadcast_to(np.asarray(mask, bool), s.shape)]
        out.append(s.mean())
    return np.array(out)
