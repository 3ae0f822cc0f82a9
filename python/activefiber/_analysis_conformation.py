"""Conformation of the fiber: the effective persistence length fitted in windows, per frame
and as a time series (private; re-exported by ``activefiber.analysis``). Apart because it
depends on the fiber's tangents alone, not on positions in space or on Q."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view as windows

from ._analysis_common import _points, _tangents, split_fibers


def persistence_length(X, window: int = 5, offsets=None) -> np.ndarray:
    """Effective persistence length fitted in each window of ``window`` consecutive points.

    The ``window - 1`` segments of a window have unit tangents ``τ̂_k``; for each lag
    ``m = 1 .. window - 2`` the window's correlation is ``c_m = mean_k τ̂_k·τ̂_{k+m}`` over its
    ``window - 1 - m`` segment pairs, at ``Δs_m`` the mean arclength between their midpoints. The
    fit of ``exp(-Δs/ℓ_p) = c`` is least squares in ``log c`` through the origin::

        1/ℓ_p = Σ_m Δs_m (-log c_m) / Σ_m Δs_m².

    Returns ``np.inf`` for a straight window (tangents equal to round-off: angles below
    ``64 ε max|X| / min segment length``) and 0 if some ``c_m <= 0``. For a smooth curve of
    radius of curvature ``a`` and spacing ``h << a`` the estimate is ``ℓ_p ≈ 2a²Σm²/(hΣm³)``
    (``7a²/(9h)`` for ``window = 5``): it depends on the spacing, as the paper's estimator does.

    Parameters
    ----------
    X : array_like, shape (N, 3)
        Fiber points in order, ``N >= window``.
    window : int
        Consecutive points per fit, at least 3 (the paper uses 5).
    offsets : array_like of int, optional
        Several fibers in ``X``, fiber ``c`` at points ``offsets[c] .. offsets[c + 1]``: windows
        lie within one fiber, and the values of all fibers are returned one fiber after the
        other (fiber ``c``'s are the ``offsets[c + 1] - offsets[c] - window + 1`` values starting
        at ``offsets[c] - c (window - 1)``).

    Returns
    -------
    ell_p : ndarray, shape (N - window + 1,) for one fiber
        One value per window position (window ``p`` covers points ``p .. p + window - 1``); their
        mean is the fiber's ``ℓ_p``.
    """
    x = _points(X, "X")
    w = int(window)
    if w != window or w < 3:
        raise ValueError(f"window = {window!r}; expected an integer >= 3")
    if offsets is not None:
        return np.concatenate([persistence_length(f, w) for f in split_fibers(x, offsets)])
    if len(x) < w:
        raise ValueError(f"X has {len(x)} points; at least window = {w} are needed")
    tau, length, _ = _tangents(x, "X")
    s_mid = np.cumsum(length) - 0.5 * length
    # Squared tangent angles at round-off level (coordinates carry ε|X| each) are set to zero.
    floor = (64.0 * np.finfo(float).eps * max(1.0, np.abs(x).max()) / length.min()) ** 2
    num = np.zeros(len(x) - w + 1)
    den = np.zeros(len(x) - w + 1)
    for m in range(1, w - 1):
        diff = tau[m:] - tau[:-m]
        bend = 0.5 * np.einsum("ij,ij->i", diff, diff)  # 1 - τ̂_k·τ̂_{k+m}, accurate when small
        bend[bend < 0.5 * floor] = 0.0
        pairs = w - 1 - m
        b = windows(bend, pairs).mean(axis=-1)
        ds = windows(s_mid[m:] - s_mid[:-m], pairs).mean(axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            y = np.where(b < 1.0, -np.log1p(-np.minimum(b, 1.0)), np.inf)
        num += ds * y
        den += ds * ds
    with np.errstate(divide="ignore"):
        return den / num


def persistence_length_series(frames: Iterable, window: int = 5,
                              statistic: str = "mean", offsets=None, per_fiber: bool = False) -> np.ndarray:
    """The fiber's ``ℓ_p`` in each frame, shape (T,): the ``statistic`` over window positions of
    ``persistence_length``. ``"mean"`` (the paper's; infinite if any window is straight),
    ``"median"``, or ``"harmonic"`` (``1/mean(1/ℓ_p)``, finite unless the whole fiber is straight).

    Several fibers (``offsets`` as in ``persistence_length``): the statistic pools the windows of
    all fibers, shape (T,), or with ``per_fiber=True`` is taken over each fiber's own windows,
    shape (T, C).
    """
    reduce = {"mean": np.mean, "median": np.median,
              "harmonic": lambda a: 1.0 / np.mean(1.0 / a)}
    if statistic not in reduce:
        raise ValueError(f"statistic = {statistic!r}; expected 'mean', 'median' or 'harmonic'")
    with np.errstate(divide="ignore"):
        if per_fiber:
            return np.array([[reduce[statistic](persistence_length(f, window)) for f in split_fibers(_points(x, "frame"), offsets)]
                             for x in frames])
        return np.array([reduce[statistic](persistence_length(x, window, offsets)) for x in frames])
