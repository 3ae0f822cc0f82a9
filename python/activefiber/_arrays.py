"""Checks of array arguments at the public Python functions.

The engine reads float64 C-contiguous arrays; NaN or inf in an input would come back as NaN
everywhere without a word, and NumPy turns complex input into its real part with only a warning.
Every public function that hands an array to the engine passes it through :func:`real_input`.
"""

from __future__ import annotations

import numpy as np


def real_input(name: str, x, check_finite: bool = True) -> np.ndarray:
    """``x`` as a C-contiguous float64 array (no copy when it already is one).

    Raises ValueError naming ``name`` for complex values and, unless ``check_finite`` is False,
    for the first NaN or infinite element (a pass over the array, small beside any solve).
    """
    a = np.asarray(x)
    if np.iscomplexobj(a):
        raise ValueError(f"{name}: complex values are not allowed; expected real numbers")
    try:
        a = np.ascontiguousarray(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected an array of real numbers, got {type(x).__name__}") from None
    if check_finite:
        finite = np.isfinite(a)
        if not finite.all():
            index = np.unravel_index(int(np.argmin(finite)), a.shape)
            raise ValueError(f"{name}: element {tuple(int(i) for i in index)} is {a[index]}; expected finite "
                             "values (check_finite=False skips this check)")
    return a


def fiber_offsets(offsets, n: int, min_points: int, name: str = "offsets") -> np.ndarray:
    """Checked fiber offsets ``[0, o_1, ..., n]`` (fiber ``c`` at points ``offsets[c] ..
    offsets[c + 1]``, each at least ``min_points`` long) as int64; ``None`` is one fiber."""
    if offsets is None:
        return np.array([0, n], dtype=np.int64)
    o = np.asarray(offsets)
    ok = o.ndim == 1 and len(o) >= 2 and (o.dtype.kind in "iu" or (o.dtype == object and all(
        isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in o)))
    if ok:
        o = o.astype(object)  # exact comparisons for any Python int, however large
        ok = o[0] == 0 and o[-1] == n and all(b - a >= min_points for a, b in zip(o[:-1], o[1:]))
    if not ok:
        shown = list(offsets) if len(offsets) <= 12 else f"{list(offsets[:12])[:-1]} ... ({len(offsets)} values)"
        raise ValueError(f"{name} = {shown!r} is not allowed; expected increasing integers [0, ..., {n}] (fiber c at "
                         f"points {name}[c] .. {name}[c + 1], at least {min_points} points each)")
    return o.astype(np.int64)
