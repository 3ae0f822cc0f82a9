"""Pair sums behind ``activefiber.analysis.displacement_correlation``.

Two accumulators of the per-bin statistics of ``d_i·d_j`` over point pairs binned by the
distance ``|x_i - x_j|``: an exact one over every unordered pair ``i < j`` in row blocks (memory
bounded by ``chunk`` pair entries), and one over pairs drawn uniformly at random with
replacement, which also returns the within-bin variance for a standard error. Pure NumPy/SciPy.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist

# Pair entries held at once per temporary array (float64: 8 MiB each).
CHUNK_PAIRS = 1 << 20


class Binner:
    """Maps distances to bin indices for increasing ``edges``; out-of-range distances go to the
    overflow index ``nbins``. Bins are ``[e_k, e_{k+1})``, the last one closed, as ``np.histogram``.
    """

    def __init__(self, edges: np.ndarray):
        self.edges = edges
        self.nbins = len(edges) - 1
        widths = np.diff(edges)
        self.uniform = bool(np.allclose(widths, widths[0], rtol=1e-12, atol=0.0))
        self._lo, self._hi = edges[0], edges[-1]
        self._inv_width = 1.0 / widths[0]

    def index(self, r: np.ndarray) -> np.ndarray:
        if self.uniform:
            f = np.floor((r - self._lo) * self._inv_width)
            np.clip(f, -1, self.nbins, out=f)
            k = f.astype(np.intp)
        else:
            k = np.searchsorted(self.edges, r, side="right") - 1
        k[r == self._hi] = self.nbins - 1
        k[(k < 0) | (k >= self.nbins) | (r > self._hi)] = self.nbins
        return k

    def bincount(self, k: np.ndarray, weights=None) -> np.ndarray:
        return np.bincount(k.ravel(), None if weights is None else weights.ravel(),
                           minlength=self.nbins + 1)[: self.nbins]


def exact_sums(x: np.ndarray, d: np.ndarray, binner: Binner, chunk: int = CHUNK_PAIRS):
    """Pair counts and sums of ``d_i·d_j`` per bin over all pairs ``i < j``.

    Row block ``[i0, i1)`` is paired with columns ``j > i0``; the block's own lower triangle is
    sent to the overflow bin. Peak memory is a few arrays of about ``chunk`` entries.
    """
    m = len(x)
    counts = np.zeros(binner.nbins)
    sums = np.zeros(binner.nbins)
    rows = max(1, chunk // max(m, 1))
    for i0 in range(0, m - 1, rows):
        i1 = min(m - 1, i0 + rows)
        r = cdist(x[i0:i1], x[i0 + 1:])
        dots = d[i0:i1] @ d[i0 + 1:].T
        k = binner.index(r)
        # column c is point j = i0 + 1 + c; row a is point i = i0 + a; keep j > i, i.e. c >= a.
        lower = np.arange(r.shape[1])[None, :] < np.arange(i1 - i0)[:, None]
        k[lower] = binner.nbins
        counts += binner.bincount(k)
        sums += binner.bincount(k, dots)
    return counts, sums


def sampled_moments(x: np.ndarray, d: np.ndarray, binner: Binner, n_pairs: int,
                    rng: np.random.Generator, chunk: int = CHUNK_PAIRS):
    """Count, mean and sum of squared deviations of ``d_i·d_j`` per bin over ``n_pairs`` pairs
    ``i != j`` drawn uniformly with replacement (the bins' chunks merged with Chan's update)."""
    m = len(x)
    nb = binner.nbins
    count, mean, m2 = np.zeros(nb), np.zeros(nb), np.zeros(nb)
    done = 0
    while done < n_pairs:
        size = min(chunk, n_pairs - done)
        done += size
        i = rng.integers(0, m, size)
        j = rng.integers(0, m - 1, size)
        j += j >= i
        r = np.sqrt(np.einsum("ij,ij->i", x[i] - x[j], x[i] - x[j]))
        v = np.einsum("ij,ij->i", d[i], d[j])
        k = binner.index(r)
        c_n = binner.bincount(k)
        with np.errstate(invalid="ignore", divide="ignore"):
            c_mean = np.where(c_n > 0, binner.bincount(k, v) / c_n, 0.0)
        c_m2 = binner.bincount(k, (v - np.append(c_mean, 0.0)[k]) ** 2)
        total = count + c_n
        with np.errstate(invalid="ignore", divide="ignore"):
            delta = c_mean - mean
            mean = np.where(total > 0, mean + delta * c_n / total, 0.0)
            m2 = np.where(total > 0, m2 + c_m2 + delta**2 * count * c_n / total, 0.0)
        count = total
    return count, mean, m2
