"""Argument checks and segment geometry shared by the analysis functions (private; the public
module is ``activefiber.analysis``). Apart so that every concern of the analysis uses the same
validation and error messages."""

from __future__ import annotations

import numpy as np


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
