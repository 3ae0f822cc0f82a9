"""Statistics of a trajectory, as in the paper's section "Numerical simulations".

Functions on arrays only (NumPy/SciPy; the Rust engine is not imported):

- ``displacement_correlation(X0, X1, bins)``: spatial autocorrelation ``C(r)`` of the displacement
  map ``d = X1 - X0`` with the paper's pair-count normalization (a rigid translation gives 1);
- ``fiber_nematic(X, centers, radius)``: the fiber nematic tensor ``Q_f = <τ̂τ̂ - I/3>`` over balls,
  its scalar order ``s_f`` and director;
- ``suspension_order(Q)``: the suspension's scalar order ``s = (3 λ_max(Q) - 1)/2``;
- ``persistence_length(X, window)``: the effective persistence length fitted in windows;
- cross-section helpers (``cell_centers``, ``cross_section``, ``section_points``, ``disk_mask``,
  ``near_plane``) and time-series helpers taking a sequence of frames (``*_series``,
  ``displacement_correlation_lags``).

Lengths are in units of the sphere radius R = 1. Definitions, estimators and their errors are in
``docs/analysis.md``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view as windows
from scipy.spatial import cKDTree

from . import _pairs
from .tensors import SYM_INDEX, SYM_NAMES, from_sym6

# Largest number of points for which method="auto" sums over every pair.
EXACT_MAX_POINTS = 10_000
# Pairs drawn by the sampled estimator unless told otherwise.
DEFAULT_SAMPLED_PAIRS = 10_000_000
# Default ball radius of the fiber nematic tensor: one tenth of the sphere diameter (R = 1).
DEFAULT_NEMATIC_RADIUS = 0.2


# ----------------------------------------------------------------------------------- checks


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


# -------------------------------------------------------------------- displacement correlation


def _bin_edges(bins, x0: np.ndarray) -> np.ndarray:
    if np.ndim(bins) == 0:
        nb = int(bins)
        if nb != bins or nb < 1:
            raise ValueError(f"bins = {bins!r}; expected a positive integer or increasing edges")
        r_max = 2.0 * np.linalg.norm(x0 - x0.mean(axis=0), axis=1).max()
        if r_max == 0:
            raise ValueError("X0 has all points at one place; no pair distance to bin")
        return np.linspace(0.0, r_max, nb + 1)
    edges = np.asarray(bins, dtype=np.float64)
    if edges.ndim != 1 or len(edges) < 2 or not (np.diff(edges) > 0).all():
        raise ValueError(f"bins = {bins!r}; expected a positive integer or at least two "
                         "strictly increasing edges")
    return edges


def displacement_correlation(X0, X1, bins=50, *, method: str = "auto",
                             n_pairs: int = DEFAULT_SAMPLED_PAIRS, seed=0,
                             return_stderr: bool = False):
    """Spatial autocorrelation of the displacement map ``d = X1 - X0``.

    The paper's definition, with the points equally weighted (a uniform discretization in
    arclength, or tracers)::

        C(r) = [Σ_{i<j, r_ij in bin} d_i·d_j / #{i<j, r_ij in bin}] / [(1/M) Σ_i |d_i|²],

    ``r_ij = |X0_i - X0_j|``. A rigid translation gives ``C ≡ 1``; a rigid rotation about an axis
    gives ``C = 1 - r²/(2a²)`` for points at distance ``a`` from the axis.

    Parameters
    ----------
    X0, X1 : array_like, shape (M, 3)
        Positions at ``t`` and ``t + Δt`` (the same points, in the same order).
    bins : int or array_like of float
        Number of equal bins on ``[0, 2 max_i |X0_i - mean(X0)|]`` (a bound on the largest pair
        distance, equal to it for a centrally symmetric set), or increasing bin edges. Bins are
        ``[e_k, e_{k+1})`` with the last one closed; pairs outside are dropped.
    method : {"auto", "exact", "sampled"}
        ``"exact"`` sums over all ``M(M-1)/2`` pairs in memory-bounded blocks; ``"sampled"`` averages
        over ``n_pairs`` pairs drawn uniformly with replacement; ``"auto"`` is exact for
        ``M <= EXACT_MAX_POINTS`` (10⁴) and sampled beyond.
    n_pairs : int
        Pairs drawn by the sampled estimator (default 10⁷).
    seed : int or numpy.random.Generator
        Random source of the sampled estimator (results are reproducible for a fixed seed).
    return_stderr : bool
        Also return the standard error of each ``C`` value (zero for the exact sum).

    Returns
    -------
    r : ndarray, shape (nbins,)
        Bin centres.
    C : ndarray, shape (nbins,)
        ``C`` per bin; NaN for a bin without pairs, and everywhere if ``d ≡ 0``.
    stderr : ndarray, shape (nbins,)
        Only with ``return_stderr``: sampled estimator ``s_k / sqrt(n_k) / <|d|²>`` with ``s_k``
        the sample standard deviation of ``d_i·d_j`` over the ``n_k`` drawn pairs in bin ``k``
        (NaN if ``n_k < 2``); 0 for the exact sum.
    """
    x0 = _points(X0, "X0", min_points=2)
    x1 = _points(X1, "X1")
    if x1.shape != x0.shape:
        raise ValueError(f"X1 has shape {x1.shape}; expected the shape of X0, {x0.shape}")
    if method not in ("auto", "exact", "sampled"):
        raise ValueError(f"method = {method!r}; expected 'auto', 'exact' or 'sampled'")
    if method == "auto":
        method = "exact" if len(x0) <= EXACT_MAX_POINTS else "sampled"
    edges = _bin_edges(bins, x0)
    binner = _pairs.Binner(edges)
    d = x1 - x0
    norm = np.einsum("ij,ij->", d, d) / len(d)
    with np.errstate(invalid="ignore", divide="ignore"):
        if method == "exact":
            counts, sums = _pairs.exact_sums(x0, d, binner)
            c = sums / counts / norm
            err = np.where(counts > 0, 0.0, np.nan)
        else:
            n_pairs = int(n_pairs)
            if n_pairs < 1:
                raise ValueError(f"n_pairs = {n_pairs}; expected a positive integer")
            counts, mean, m2 = _pairs.sampled_moments(x0, d, binner, n_pairs,
                                                      np.random.default_rng(seed))
            c = np.where(counts > 0, mean, np.nan) / norm
            err = np.sqrt(m2 / (counts - 1) / counts) / abs(norm)
            err[counts < 2] = np.nan
    if norm == 0:
        c[:], err[:] = np.nan, np.nan
    r = 0.5 * (edges[1:] + edges[:-1])
    return (r, c, err) if return_stderr else (r, c)


# -------------------------------------------------------------------------------- nematic order


def _order_from_second_moment(m: np.ndarray):
    """Scalar order ``(3 λ_max - 1)/2`` and unit principal eigenvector of trace-one symmetric
    tensors ``m`` of shape (K, 3, 3); the director's largest-magnitude component is positive."""
    lam, vec = np.linalg.eigh(m)
    director = vec[..., :, -1]
    big = np.take_along_axis(director, np.abs(director).argmax(axis=-1)[..., None], axis=-1)
    director = director * np.where(big < 0, -1.0, 1.0)
    return 0.5 * (3.0 * lam[..., -1] - 1.0), director


def fiber_nematic(X, centers, radius: float = DEFAULT_NEMATIC_RADIUS) -> dict:
    """Fiber nematic tensor ``Q_f = <τ̂τ̂ - I/3>`` over balls, with its order and director.

    The average over the ball of radius ``radius`` about each centre is over the fiber's segments
    whose midpoints lie in the closed ball, weighted by segment length (a discretization of the
    arclength average; a plain mean for equal segments); ``τ̂`` is the unit segment tangent.

    The scalar order is ``s_f = (3 λ_max(<τ̂τ̂>) - 1)/2 = (3/2) λ_max(Q_f)``: 1 for parallel
    segments, 0 for isotropic ones. (The paper prints ``(3 λ_max(Q_f) - 1)/2`` for its traceless
    ``Q_f``; that formula belongs to the trace-one moment ``<τ̂τ̂>``, as for the suspension's Q.)

    Parameters
    ----------
    X : array_like, shape (N, 3)
        Fiber points in order along the fiber, ``N >= 2``.
    centers : array_like, shape (..., 3)
        Ball centres.
    radius : float
        Ball radius (default 0.2: one tenth of the diameter of the unit sphere).

    Returns
    -------
    dict with, for centres of shape ``(...)``:
        ``"Q_f"`` (..., 3, 3), ``"s_f"`` (...), ``"director"`` (..., 3) the unit principal
        eigenvector of ``Q_f`` (sign: largest-magnitude component positive), ``"count"`` (...)
        the number of segments in the ball and ``"length"`` (...) their total length. A ball
        without segments has ``count = 0``, ``length = 0`` and NaN in ``Q_f``, ``s_f`` and
        ``director``.
    """
    x = _points(X, "X", min_points=2)
    c = np.asarray(centers, dtype=np.float64)
    if c.ndim < 1 or c.shape[-1] != 3:
        raise ValueError(f"centers has shape {c.shape}; expected (..., 3)")
    if not np.isfinite(c).all():
        raise ValueError("centers has non-finite entries; all coordinates must be finite")
    if not radius > 0:
        raise ValueError(f"radius = {radius!r}; expected a positive length")
    tau, length, mid = _tangents(x, "X")
    flat = c.reshape(-1, 3)
    k = len(flat)
    pairs = cKDTree(flat).sparse_distance_matrix(cKDTree(mid), float(radius),
                                                 output_type="ndarray")
    ball, seg = pairs["i"], pairs["j"]
    w = length[seg]
    total = np.bincount(ball, w, minlength=k)
    moment = np.full((k, 3, 3), np.nan)
    full = total > 0
    for a, b in SYM_INDEX:
        s = np.bincount(ball, w * tau[seg, a] * tau[seg, b], minlength=k)[full] / total[full]
        moment[full, a, b] = moment[full, b, a] = s
    s_f = np.full(k, np.nan)
    director = np.full((k, 3), np.nan)
    if full.any():
        s_f[full], director[full] = _order_from_second_moment(moment[full])
    shape = c.shape[:-1]
    return {
        "Q_f": (moment - np.eye(3) / 3.0).reshape(shape + (3, 3)),
        "s_f": s_f.reshape(shape),
        "director": director.reshape(shape + (3,)),
        "count": np.bincount(ball, minlength=k).reshape(shape),
        "length": total.reshape(shape),
    }


def _full_tensor(Q, layout: str, axis: int) -> np.ndarray:
    q = np.asarray(Q, dtype=np.float64)
    if layout == "full":
        if q.ndim < 2 or q.shape[-2:] != (3, 3):
            raise ValueError(f"Q has shape {q.shape}; layout 'full' expects (..., 3, 3)")
        return q
    if layout != "sym6":
        raise ValueError(f"layout = {layout!r}; expected 'full' or 'sym6'")
    if q.ndim < 1 or not -q.ndim <= axis < q.ndim or q.shape[axis] != 6:
        raise ValueError(f"Q has shape {q.shape} and axis = {axis}; layout 'sym6' expects "
                         f"6 components ({', '.join(SYM_NAMES)}) along that axis")
    return from_sym6(q, axis)


def suspension_order(Q, layout: str = "full", axis: int = 0) -> np.ndarray:
    """Scalar nematic order ``s = (3 λ_max(Q) - 1)/2`` of the suspension, per point.

    For the model's normalization ``tr Q = 1``: ``s = 0`` for the isotropic ``Q = I/3``, ``s = 1``
    for the uniaxial delta ``Q = pp``. (The paper's text once prints ``3(λ_max - 1)/2``; its
    figure captions and this function use ``(3 λ_max - 1)/2``.)

    Parameters
    ----------
    Q : array_like
        ``layout="full"``: shape (..., 3, 3), symmetric (the lower triangle is read).
        ``layout="sym6"``: 6 components xx, xy, xz, yy, yz, zz along ``axis``, e.g. the grid's
        ``(6, n, n, n)`` field with ``axis=0``.
    layout : {"full", "sym6"}
    axis : int
        Component axis for ``layout="sym6"``.

    Returns
    -------
    s : ndarray
        Shape of ``Q`` without its tensor axes.
    """
    return 0.5 * (3.0 * np.linalg.eigvalsh(_full_tensor(Q, layout, axis))[..., -1] - 1.0)


# -------------------------------------------------------------------------- persistence length


def persistence_length(X, window: int = 5) -> np.ndarray:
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

    Returns
    -------
    ell_p : ndarray, shape (N - window + 1,)
        One value per window position (window ``p`` covers points ``p .. p + window - 1``); their
        mean is the fiber's ``ℓ_p``.
    """
    x = _points(X, "X")
    w = int(window)
    if w != window or w < 3:
        raise ValueError(f"window = {window!r}; expected an integer >= 3")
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


# ------------------------------------------------------------------------------ cross sections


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


# --------------------------------------------------------------------------------- time series


def displacement_correlation_lags(frames: Sequence, lags: Iterable[int], bins=50,
                                  origins: Iterable[int] = (0,), **kwargs):
    """``C(r)`` for several time lags, averaged over time origins.

    Parameters
    ----------
    frames : sequence of array_like, each (M, 3)
        Positions at equally spaced output times (indexable, e.g. a list or an HDF5 dataset).
    lags : iterable of int
        Lags in frames (``Δt = lag`` times the output interval).
    bins : int or array_like
        As in ``displacement_correlation``; an integer is turned into edges once, from the
        largest bound over the origin frames, so every lag shares the bins.
    origins : iterable of int
        Frames used as ``t`` (those outside the frames are ignored); pairs
        ``(origin, origin + lag)`` past the last frame are skipped.
    **kwargs
        Passed to ``displacement_correlation`` (``method``, ``n_pairs``, ``seed``).

    Returns
    -------
    r : ndarray, shape (nbins,)
    C : ndarray, shape (len(lags), nbins)
        The mean of ``C`` over the usable origins (NaN where none is usable).
    """
    lags = [int(a) for a in lags]
    origins = [int(o) for o in origins if 0 <= int(o) < len(frames)]
    if not origins:
        raise ValueError(f"origins select no frame of the {len(frames)} given")
    if np.ndim(bins) == 0:
        bins = max((_bin_edges(bins, _points(frames[o], f"frames[{o}]")) for o in origins),
                   key=lambda e: e[-1])
    edges = _bin_edges(bins, None)
    out = np.full((len(lags), len(edges) - 1), np.nan)
    for n, lag in enumerate(lags):
        curves = [displacement_correlation(frames[o], frames[o + lag], edges, **kwargs)[1]
                  for o in origins if o + lag < len(frames)]
        if curves:
            with np.errstate(invalid="ignore"):
                out[n] = np.nanmean(np.array(curves), axis=0) if len(curves) > 1 else curves[0]
    return 0.5 * (edges[1:] + edges[:-1]), out


def fiber_nematic_series(frames: Iterable, centers=None,
                         radius: float = DEFAULT_NEMATIC_RADIUS) -> dict:
    """``fiber_nematic`` for each frame, stacked, with the mean order ``"s_f_mean"`` (T,) over
    the non-empty balls. ``centers=None`` uses each frame's own segment midpoints (a local order
    averaged along the fiber); otherwise fixed centres of shape (..., 3)."""
    keys = ("Q_f", "s_f", "director", "count", "length")
    out = {k: [] for k in keys}
    means = []
    for x in frames:
        x = _points(x, "frame", min_points=2)
        c = 0.5 * (x[1:] + x[:-1]) if centers is None else centers
        res = fiber_nematic(x, c, radius)
        for k in keys:
            out[k].append(res[k])
        full = res["count"] > 0
        means.append(res["s_f"][full].mean() if full.any() else np.nan)
    series = {"s_f_mean": np.array(means)}
    if centers is not None:
        series.update({k: np.array(v) for k, v in out.items()})
    return series


def suspension_order_series(frames: Iterable, layout: str = "sym6", axis: int = 0,
                            mask=None) -> np.ndarray:
    """Mean ``suspension_order`` of each frame, shape (T,); ``mask`` (boolean, the shape of the
    order field, e.g. the cells inside the sphere) restricts the mean."""
    out = []
    for q in frames:
        s = suspension_order(q, layout, axis)
        if mask is not None:
            s = s[np.broadcast_to(np.asarray(mask, bool), s.shape)]
        out.append(s.mean())
    return np.array(out)


def persistence_length_series(frames: Iterable, window: int = 5,
                              statistic: str = "mean") -> np.ndarray:
    """The fiber's ``ℓ_p`` in each frame, shape (T,): the ``statistic`` over window positions of
    ``persistence_length``. ``"mean"`` (the paper's; infinite if any window is straight),
    ``"median"``, or ``"harmonic"`` (``1/mean(1/ℓ_p)``, finite unless the whole fiber is straight).
    """
    reduce = {"mean": np.mean, "median": np.median,
              "harmonic": lambda a: 1.0 / np.mean(1.0 / a)}
    if statistic not in reduce:
        raise ValueError(f"statistic = {statistic!r}; expected 'mean', 'median' or 'harmonic'")
    with np.errstate(divide="ignore"):
        return np.array([reduce[statistic](persistence_length(x, window)) for x in frames])
