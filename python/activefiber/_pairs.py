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
    """Maps distances to bin slots for increasing ``edges``: slot ``k + 1`` is bin
    ``[e_k, e_{k+1})`` (the last bin closed, as ``np.histogram``), slot 0 and slot ``nbins + 1``
    collect distances below and above the edges."""

    def __init__(self, edges: np.ndarray):
        self.edges = edges
        self.nbins = len(edges) - 1
        widths = np.diff(edges)
        self.uniform = bool(np.allclose(widths, widths[0], rtol=1e-12, atol=0.0))
        self._hi = edges[-1]
        self._scale = 1.0 / widths[0]
        self._shift = 1.0 - edges[0] / widths[0]

    def slots(self, r: np.ndarray) -> np.ndarray:
        if self.uniform:
            t = np.multiply(r, self._scale)
            t += self._shift
            np.clip(t, 0.0, self.nbins + 1, out=t)
            k = t.astype(np.intp)  # truncation is floor on t >= 0
        else:
            k = np.searchsorted(self.edges, r, side="right")
        k[r == self._hi] = self.nbins
        return k

    def bincount(self, k: np.ndarray, weights=None) -> np.ndarray:
        return np.bincount(k.ravel(), None if weights is None else weights.ravel(),
                           minlength=self.nbins + 2)[1: self.nbins + 1]


def _outer_dots(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b.T`` for 3-vectors, as three outer products (faster than BLAS at inner size 3)."""
    out = np.multiply.outer(a[:, 0], b[:, 0])
    out += np.multiply.outer(a[:, 1], b[:, 1])
    out += np.multiply.outer(a[:, 2], b[:, 2])
    return out


def exact_sums(x: np.ndarray, d: np.ndarray, binner: Binner, chunk: int = CHUNK_PAIRS):
    """Pair counts and sums of ``d_i·d_j`` per bin over all pairs ``i < j``.

    Row block ``[i0, i1)`` is paired with the columns ``j >= i1`` (all pairs valid) and with
    itself above the diagonal. Peak memory is a few arrays of about ``chunk`` entries.
    """
    m = len(x)
    counts = np.zeros(binner.nbins)
    sums = np.zeros(binner.nbins)
    rows = max(1, chunk // max(m, 1))
    for i0 in range(0, m, rows):
        i1 = min(m, i0 + rows)
        iu = np.triu_indices(i1 - i0, 1)
        blocks = [(cdist(x[i0:i1], x[i1:]), _outer_dots(d[i0:i1], d[i1:])),
                  (cdist(x[i0:i1], x[i0:i1])[iu], _outer_dots(d[i0:i1], d[i0:i1])[iu])]
        for r, dots in blocks:
            k = binner.slots(r)
            counts += binner.bincount(k)
            sums += binner.bincount(k, dots)
    return counts, sums


def sampled_moments(x: np.ndarray, d: np.ndarray, binner: Binner, n_pairs: int,
                    rng: np.random.Generator, chunk: int = CHUNK_PAIRS):
    """Count, mean and sum of squared deviations of ``d_i·d_j`` per bin over ``n_pairs`` pairs
    ``i != j`` drawn uniformly with replacement (chunks merged with Chan's update)."""
    m = len(x)
    nb = binner.nbins
    xc, dc = np.ascontiguousarray(x.T), np.ascontiguousarray(d.T)
    count, mean, m2 = np.zeros(nb), np.zeros(nb), np.zeros(nb)
    done = 0
    while done < n_pairs:
        size = min(chunk, n_pairs - done)
        done += size
        i = rng.integers(0, m, size)
        j = rng.integers(0, m - 1, size)
        j += j >= i
        r2 = np.zeros(size)
        v = np.zeros(size)
        for a in range(3):
            diff = xc[a][i] - xc[a][j]
            r2 += diff * diff
            v += dc[a][i] * dc[a][j]
        k = binner.slots(np.sqrt(r2, out=r2))
        c_n = binner.bincount(k)
        with np.errstate(invalid="ignore", divide="ignore"):
            c_mean = np.where(c_n > 0, binner.bincount(k, v) / c_n, 0.0)
        v -= np.concatenate([[0.0], c_mean, [0.0]])[k]
        c_m2 = binner.bincount(k, v * v)
        total = count + c_n
        with np.errstate(invalid="ignore", divide="ignore"):
            delta = c_mean - mean
            mean = np.where(total > 0, mean + delta * c_n / total, 0.0)
            m2 = np.where(total > 0, m2 + c_m2 + delta**2 * count * c_n / total, 0.0)
        count = total
    return count, mean, m2
