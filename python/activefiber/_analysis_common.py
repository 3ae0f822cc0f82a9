"""Argument checks and segment geometry shared by the analysis functions (private; the public
module is ``activefiber.analysis``). Apart so that every concern of the analysis uses the same
validation and error messages."""

from __future__ import annotations

import numpy as np

from ._arrays import fiber_offsets, real_input


#: Largest magnitude of a coordinate the statistics take: products of two coordinate
#: differences this large summed over 1e8 points stay far below the float64 overflow (1.8e308),
#: so no statistic turns inf or NaN without a word.
MAX_COORDINATE = 1e100


class UndefinedStatisticError(ValueError):
    """A statistic that is undefined for the data given (e.g. the displacement correlation of
    points that did not move: 0/0)."""


def _points(a, name: str, min_points: int = 1) -> np.ndarray:
    x = real_input(name, a)  # complex, NaN and inf refused, naming the first bad element
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"{name} has shape {x.shape}; expected (M, 3) points")
    if len(x) < min_points:
        raise ValueError(f"{name} has {len(x)} points; at least {min_points} are needed")
    big = np.abs(x) > MAX_COORDINATE
    if big.any():
        i, j = np.argwhere(big)[0]
        raise ValueError(f"{name}: element ({i}, {j}) is {x[i, j]:g}; expected coordinates of magnitude at most "
                         f"{MAX_COORDINATE:g}")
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
