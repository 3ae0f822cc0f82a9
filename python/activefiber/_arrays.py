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
