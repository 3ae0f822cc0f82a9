"""The layout of symmetric tensor fields: the six components of Q, T, E in one order.

Every engine field of a symmetric tensor (``Q``, the tangent tensor, the strain rate) stores its
six independent components along one axis, in the order the engine defines
(``_engine.SYM_COMPONENTS``, ``xx, xy, xz, yy, yz, zz``); this module is the Python side's one
copy of it and converts between that layout and full ``(..., 3, 3)`` tensors.
"""

from __future__ import annotations

import numpy as np

from ._engine import SYM_COMPONENTS as _PAIRS

#: Index pairs (i, j), i <= j, of the six components in storage order.
SYM_INDEX: tuple[tuple[int, int], ...] = tuple((int(i), int(j)) for i, j in _PAIRS)
#: Names of the six components ("xx", "xy", ...), in storage order.
SYM_NAMES: tuple[str, ...] = tuple("xyz"[i] + "xyz"[j] for i, j in SYM_INDEX)
#: Positions of the diagonal components.
DIAGONAL: tuple[int, ...] = tuple(c for c, (i, j) in enumerate(SYM_INDEX) if i == j)


def to_sym6(full, axis: int = -1) -> np.ndarray:
    """The six components of the symmetric part of ``full`` (shape ``(..., 3, 3)``), placed
    along ``axis`` of the result (C-contiguous)."""
    q = np.asarray(full, dtype=np.float64)
    if q.ndim < 2 or q.shape[-2:] != (3, 3):
        raise ValueError(f"tensor: shape {q.shape} is not allowed; expected (..., 3, 3)")
    sym = 0.5 * (q + np.swapaxes(q, -1, -2))
    rows, cols = zip(*SYM_INDEX)
    six = sym[..., list(rows), list(cols)]
    return np.ascontiguousarray(np.moveaxis(six, -1, axis))


def from_sym6(six, axis: int = 0) -> np.ndarray:
    """Full symmetric tensors ``(..., 3, 3)`` from six components along ``axis``."""
    q = np.asarray(six, dtype=np.float64)
    if q.ndim < 1 or not -q.ndim <= axis < q.ndim or q.shape[axis] != 6:
        raise ValueError(f"tensor: shape {q.shape} with axis = {axis} is not allowed; expected 6 "
                         f"components ({', '.join(SYM_NAMES)}) along that axis")
    q = np.moveaxis(q, axis, -1)
    full = np.empty(q.shape[:-1] + (3, 3))
    for c, (i, j) in enumerate(SYM_INDEX):
        full[..., i, j] = full[..., j, i] = q[..., c]
    return full
