"""Argument checks and segment geometry shared by the analysis functions (private; the public
module is ``activefiber.analysis``). Apart so that every concern of the analysis uses the same
validation and error messages."""

from __future__ import annotations

import numpy as np

from ._arrays import fiber_offsets


def _points(a, name: str, min_points: int = 1) -> np.ndarray:
    x = np.asarray(a, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"{name} has shape {x.shape}; expected (M, 3) points")
    if len(x) < min_points:
        raise ValueError(f"{name} has {len(x)} points; at least {min_points} are needed")
    if not np.isfinite(x).all():
        raise ValueError(f"{name} has non-finite entries; all coordinates must be finite")
    return x


def _tangents(x: np.ndarray, name: str):
    """Unit tangents, lengths and midpoints of the segments between consecutive points."""
    seg = np.diff(x, axis=0)
    length = np.linalg.norm(seg, axis=1)
    if (length == 0).any():
        k = int(np.argmin(length))
        raise ValueError(f"{name} has coincident consecutive points {k} and {k + 1}; "
                         "segments must have positive length")
    return seg / length[:, None], length, 0.5 * (x[1:] + x[:-1])


def split_fibers(X, offsets=None) -> list[np.ndarray]:
    """The points of each fiber of ``X`` (N, 3), fiber ``c`` at ``offsets[c] .. offsets[c + 1]``
    (a run file's ``Run.fiber_offsets``; ``None``: ``X`` is one fiber)."""
    x = np.asarray(X)
    o = fiber_offsets(offsets, len(x), min_points=2)
    return [x[a:b] for a, b in zip(o[:-1], o[1:])]


def _segments(x: np.ndarray, name: str, offsets=None):
    """:func:`_tangents` of the segments within each fiber (none joins two fibers), concatenated."""
    parts = [_tangents(f, name) for f in split_fibers(x, offsets)]
    return tuple(np.concatenate(p) for p in zip(*parts))
