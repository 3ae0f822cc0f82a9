"""Cross sections: cell-centre coordinates, plane sections of grid fields, points on a plane,
the sphere's disk on it and the fiber points near it (private; re-exported by
``activefiber.analysis``). Apart because these are geometry helpers for figures, not statistics."""

from __future__ import annotations

import numpy as np

from ._analysis_common import _points


def cell_centers(n: int, length: float) -> np.ndarray:
    """Cell-centre coordinates ``-length/2 + (i + 1/2) h`` of a periodic grid, shape (n,)."""
    return -0.5 * length + (np.arange(n) + 0.5) * (length / n)


def cross_section(field, length: float, axis: int = 2, offset: float = 0.0):
    """A plane section of cell-centred fields, linear in the two neighbouring cell layers.

    Parameters
    ----------
    field : array_like, shape (..., n, n, n)
        Fields on the cell centres of a periodic box of side ``length`` centred at the origin
        (leading axes, e.g. the 6 components of Q, are kept).
    length : float
        Box side.
    axis : int
        Spatial axis normal to the plane: 0, 1 or 2 (x, y, z).
    offset : float
        Plane position along ``axis`` (default the mid-plane through the origin).

    Returns
    -------
    u, v : ndarray, shape (n,)
        Cell-centre coordinates along the two in-plane axes, in increasing axis order.
    section : ndarray, shape (..., n, n)
        ``section[..., i, j]`` at ``(u[i], v[j])``.
    """
    f = np.asarray(field, dtype=np.float64)
    if f.ndim < 3 or not (f.shape[-1] == f.shape[-2] == f.shape[-3]):
        raise ValueError(f"field has shape {f.shape}; expected (..., n, n, n)")
    if axis not in (0, 1, 2):
        raise ValueError(f"axis = {axis!r}; expected 0, 1 or 2")
    n = f.shape[-1]
    h = length / n
    if not -0.5 * length <= offset <= 0.5 * length:
        raise ValueError(f"offset = {offset!r}; expected a plane inside the box "
                         f"[{-0.5 * length}, {0.5 * length}]")
    pos = (offset + 0.5 * length) / h - 0.5
    i0 = int(np.floor(pos))
    t = pos - i0
    spatial = f.ndim - 3 + axis
    lo = np.take(f, i0 % n, axis=spatial)
    hi = np.take(f, (i0 + 1) % n, axis=spatial)
    x = cell_centers(n, length)
    return x, x, (1.0 - t) * lo + t * hi


def section_points(n: int, extent: float = 1.0, axis: int = 2, offset: float = 0.0):
    """A square ``n × n`` grid of points on the plane ``x_axis = offset``, e.g. ball centres for
    ``fiber_nematic`` on a cross section.

    Returns
    -------
    u, v : ndarray, shape (n,)
        In-plane coordinates, ``n`` equal steps covering ``[-extent, extent]`` (cell-centred).
    points : ndarray, shape (n, n, 3)
        ``points[i, j]`` has in-plane coordinates ``(u[i], v[j])``.
    """
    if axis not in (0, 1, 2):
        raise ValueError(f"axis = {axis!r}; expected 0, 1 or 2")
    u = cell_centers(int(n), 2.0 * extent)
    a, b = (d for d in range(3) if d != axis)
    points = np.empty((len(u), len(u), 3))
    points[..., axis] = offset
    points[..., a], points[..., b] = np.meshgrid(u, u, indexing="ij")
    return u, u, points


def disk_mask(u, v, radius: float = 1.0, offset: float = 0.0) -> np.ndarray:
    """Points ``(u[i], v[j])`` of a plane at distance ``offset`` from the centre that lie inside
    the sphere of ``radius``: boolean array of shape (len(u), len(v))."""
    uu, vv = np.meshgrid(np.asarray(u, float), np.asarray(v, float), indexing="ij")
    return uu**2 + vv**2 + offset**2 < radius**2


def near_plane(X, axis: int = 2, offset: float = 0.0, half_width: float = 0.1) -> np.ndarray:
    """Boolean mask of the points of ``X`` (shape (M, 3)) within ``half_width`` of the plane
    ``x_axis = offset``: the points drawn in a displacement map on a cross section."""
    x = _points(X, "X")
    if axis not in (0, 1, 2):
        raise ValueError(f"axis = {axis!r}; expected 0, 1 or 2")
    return np.abs(x[:, axis] - offset) <= half_width
