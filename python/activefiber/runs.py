"""Time series of a run file: the statistics of ``activefiber.analysis`` applied to
``activefiber.open_run`` output.

Each function takes an open :class:`~activefiber.output.Run` and returns plain arrays (times in
the scene's time units, lengths in sphere radii). The figure set (``activefiber.figures``) is
drawn from exactly these numbers.

- ``displacement_correlation(run, lags)``: ``C(r)`` for several lags (in frames) of the fiber
  or the tracers, averaged over time origins;
- ``fiber_order(run)``: the fiber nematic order ``s_f(t)``, the mean over balls of radius 0.2
  centred on a cubic lattice inside the sphere (balls without fiber skipped);
- ``fiber_order_section(run, frame)``: ``s_f`` and the director on a cross section;
- ``suspension_order(run)``: ``s(t)``, the mean order over the fluid inside the sphere (the
  run's ``order_mean`` diagnostic, else computed from the stored Q fields);
- ``suspension_order_section(run, frame)``: ``s`` and the director on the mid-plane;
- ``persistence_length(run)``: the fiber's ``ℓ_p(t)``;
- ``fiber_extent(run)``: the fiber's mean distance from the centre and radius of gyration.

A run with several fibers (``Run.fiber_offsets``) gets each statistic over all fibers, and
``ℓ_p`` and the extent also per fiber (``*_per_fiber``, shape (F, C)); ``C(r)`` pairs all points.

Pure Python: the engine is not imported.
"""

from __future__ import annotations

import warnings

import numpy as np

from . import analysis as an

# Lattice spacing of the ball centres of the fiber order s_f(t), in sphere radii.
DEFAULT_LATTICE_SPACING = 0.2


def beta(run) -> float:
    """The scene's fiber-suspension alignment strength β."""
    return float(run.scene.suspension.beta)


def sphere_radius(run) -> float:
    """The confining radius (the sphere's, or 0.4 of the box side for a periodic scene, where
    the initial fiber is placed)."""
    return float(run.scene.walk_radius())


def _frames(run, which: str) -> np.ndarray:
    if which not in ("fiber", "tracers"):
        raise ValueError(f"which = {which!r}; expected 'fiber' or 'tracers'")
    x = run.fiber if which == "fiber" else run.tracers
    if x is None:
        raise ValueError(f"{run.path}: the run has no {which}")
    return x


def default_lags(frames: int, count: int = 4) -> list[int]:
    """Up to ``count`` lags (in frames) doubling from 1 and ending at the longest usable one,
    ``frames - 1``; empty with fewer than two frames."""
    if frames < 2:
        return []
    lags = [2**k for k in range(64) if 2**k < frames - 1] + [frames - 1]
    if len(lags) > count:
        lags = [lags[i] for i in np.unique(np.round(np.linspace(0, len(lags) - 1, count)).astype(int))]
    return lags


def displacement_correlation(run, lags=None, which: str = "fiber", bins: int = 40,
                             max_origins: int = 4, **kwargs) -> dict:
    """``C(r)`` of the displacements of the fiber points or the tracers over several lags.

    Parameters
    ----------
    run : Run
    lags : sequence of int, optional
        Lags in frames (default :func:`default_lags`).
    which : {"fiber", "tracers"}
    bins : int
        Equal distance bins on ``[0, 2 R]`` (R the sphere radius).
    max_origins : int
        Time origins averaged over: up to this many frames evenly spaced in ``[0, F - 1 - lag]``
        for each lag (``analysis.displacement_correlation_lags`` with those origins).
    **kwargs
        Passed to ``analysis.displacement_correlation`` (``method``, ``n_pairs``, ``seed``).

    Returns
    -------
    dict with ``r`` (nbins,) bin centres, ``C`` (len(lags), nbins), ``lags`` (len(lags),) in
    frames and ``dt`` (len(lags),) the lags in time units.
    """
    x = _frames(run, which)
    if lags is None:
        lags = default_lags(len(x))
    lags = [int(a) for a in lags]
    if not lags or min(lags) < 1 or max(lags) >= len(x):
        raise ValueError(f"lags = {lags}; expected lags in 1 .. {len(x) - 1} (the run has "
                         f"{len(x)} frames)")
    edges = np.linspace(0.0, 2.0 * sphere_radius(run), int(bins) + 1)
    curves = []
    for lag in lags:
        last = len(x) - 1 - lag
        origins = np.unique(np.round(np.linspace(0, last, min(max_origins, last + 1))).astype(int))
        with warnings.catch_warnings():  # bins that no pair reaches are NaN
            warnings.filterwarnings("ignore", "Mean of empty slice", RuntimeWarning)
            r, c = an.displacement_correlation_lags(x, [lag], edges, origins=origins, **kwargs)
        curves.append(c[0])
    times = np.asarray(run.times)
    dt = np.array([np.mean(times[lag:] - times[:-lag]) for lag in lags])
    return {"r": r, "C": np.array(curves), "lags": np.array(lags), "dt": dt}


def lattice_centers(radius: float = 1.0, spacing: float = DEFAULT_LATTICE_SPACING) -> np.ndarray:
    """Points of the cubic lattice of ``spacing`` through the origin inside the closed ball of
    ``radius``, shape (K, 3)."""
    k = int(np.floor(radius / spacing + 1e-9))
    a = spacing * np.arange(-k, k + 1)
    pts = np.stack(np.meshgrid(a, a, a, indexing="ij"), axis=-1).reshape(-1, 3)
    return pts[np.einsum("ij,ij->i", pts, pts) <= radius**2 * (1 + 1e-12)]


def fiber_order(run, radius: float = an.DEFAULT_NEMATIC_RADIUS,
                spacing: float = DEFAULT_LATTICE_SPACING) -> dict:
    """Fiber nematic order ``s_f(t)``: the mean of ``analysis.fiber_nematic``'s ``s_f`` over the
    balls of ``radius`` centred on :func:`lattice_centers` that hold some fiber.

    Returns
    -------
    dict with ``t`` (F,), ``s_f`` (F,), ``centers`` (K, 3) and ``occupied`` (F,) the number of
    balls holding fiber.
    """
    x = _frames(run, "fiber")
    centers = lattice_centers(sphere_radius(run), spacing)
    res = an.fiber_nematic_series(x, centers, radius, offsets=run.fiber_offsets)
    return {"t": np.asarray(run.times), "s_f": res["s_f_mean"], "centers": centers,
            "occupied": (res["count"] > 0).sum(axis=1)}


def fiber_order_section(run, frame: int = -1, n: int = 24, axis: int = 2, offset: float = 0.0,
                        radius: float = an.DEFAULT_NEMATIC_RADIUS) -> dict:
    """``s_f`` and the director on an ``n × n`` grid of ball centres covering the sphere's
    cross section ``x_axis = offset`` (``analysis.section_points``); NaN outside the sphere and
    in balls without fiber.

    Returns
    -------
    dict with ``u``, ``v`` (n,), ``s_f`` (n, n), ``director`` (n, n, 3), ``count`` (n, n) and
    ``time`` (the frame's time).
    """
    x = _frames(run, "fiber")[frame]
    rad = sphere_radius(run)
    u, v, pts = an.section_points(n, rad, axis, offset)
    res = an.fiber_nematic(x, pts, radius, offsets=run.fiber_offsets)
    outside = ~an.disk_mask(u, v, rad, offset)
    s, d = res["s_f"].copy(), res["director"].copy()
    s[outside], d[outside] = np.nan, np.nan
    return {"u": u, "v": v, "s_f": s, "director": d, "count": res["count"],
            "time": float(run.times[frame])}


def _grid_mask(run) -> np.ndarray:
    d = run.scene.domain
    x = an.cell_centers(d.n, d.length)
    xx, yy, zz = np.meshgrid(x, x, x, indexing="ij")
    return xx**2 + yy**2 + zz**2 < sphere_radius(run) ** 2 if d.kind == "sphere" else np.ones_like(xx, bool)


def suspension_order(run, source: str = "auto") -> dict:
    """Suspension order ``s(t)``, the mean of ``(3 λ_max(Q) - 1)/2`` over the fluid inside the
    sphere (the whole box for a periodic scene).

    Parameters
    ----------
    source : {"auto", "diagnostic", "Q", "Q_mid"}
        ``"diagnostic"``: the run's ``order_mean`` (computed by the simulator over the cells inside
        the sphere); ``"Q"``: from the stored full fields; ``"Q_mid"``: the mean over the
        in-sphere disk of the stored mid-plane sections only; ``"auto"``: the first available of
        these in that order.

    Returns
    -------
    dict with ``t`` (F,), ``s`` (F,) and ``source`` (the one used).
    """
    order = ("diagnostic", "Q", "Q_mid") if source == "auto" else (source,)
    if any(o not in ("diagnostic", "Q", "Q_mid") for o in order):
        raise ValueError(f"source = {source!r}; expected 'auto', 'diagnostic', 'Q' or 'Q_mid'")
    t = np.asarray(run.times)
    for src in order:
        if src == "diagnostic" and run.diagnostic("order_mean") is not None:
            s = np.asarray(run.diagnostic("order_mean"))
        elif src == "Q" and run.field("Q") is not None:
            s = an.suspension_order_series(run.field("Q"), "sym6", 0, _grid_mask(run))
        elif src == "Q_mid" and run.field("Q_mid") is not None:
            d = run.scene.domain
            x = an.cell_centers(d.n, d.length)
            mask = an.disk_mask(x, x, sphere_radius(run)) if d.kind == "sphere" else None
            s = an.suspension_order_series(run.field("Q_mid"), "sym6", 0, mask)
        else:
            continue
        return {"t": t, "s": s, "source": src}
    raise ValueError(f"{run.path}: the run has no suspension order ({', '.join(order)} missing)")


def suspension_order_section(run, frame: int = -1) -> dict:
    """``s`` and the director of Q on the mid-plane z = 0 (from ``Q_mid``, or the section of the
    full ``Q``); NaN outside the sphere.

    Returns
    -------
    dict with ``u``, ``v`` (n,), ``s`` (n, n), ``director`` (n, n, 3) and ``time``.
    """
    d = run.scene.domain
    if run.field("Q_mid") is not None:
        q = np.asarray(run.field("Q_mid")[frame], dtype=np.float64)
        u = v = an.cell_centers(d.n, d.length)
    elif run.field("Q") is not None:
        u, v, q = an.cross_section(run.field("Q")[frame], d.length, 2, 0.0)
    else:
        raise ValueError(f"{run.path}: the run stores no Q field (output.fields = 'none')")
    full = an._full_tensor(q, "sym6", 0)
    lam, vec = np.linalg.eigh(full)
    s = 0.5 * (3.0 * lam[..., -1] - 1.0)
    director = vec[..., :, -1]
    if d.kind == "sphere":
        outside = ~an.disk_mask(u, v, sphere_radius(run))
        s[outside], director[outside] = np.nan, np.nan
    return {"u": u, "v": v, "s": s, "director": director, "time": float(run.times[frame])}


def persistence_length(run, window: int = 5, statistic: str = "mean") -> dict:
    """The fiber's persistence length ``ℓ_p(t)`` (``analysis.persistence_length_series``).

    Returns
    -------
    dict with ``t`` (F,), ``ell_p`` (F,) over the windows of all fibers and ``ell_p_per_fiber``
    (F, C) over each fiber's own.
    """
    x, offsets = _frames(run, "fiber"), run.fiber_offsets
    return {"t": np.asarray(run.times),
            "ell_p": an.persistence_length_series(x, window, statistic, offsets=offsets),
            "ell_p_per_fiber": an.persistence_length_series(x, window, statistic, offsets=offsets, per_fiber=True)}


def fiber_extent(run) -> dict:
    """How far the fiber spreads: ``mean_radius`` (F,) the mean distance ``|X_i|`` of its points
    from the sphere's centre, and ``gyration`` (F,) its radius of gyration
    ``sqrt(mean |X_i - mean X|²)``, with ``t`` (F,). A fiber condensing toward the centre shows
    both decreasing. With several fibers both are over all points, and ``mean_radius_per_fiber``
    and ``gyration_per_fiber`` (F, C) are each fiber's own."""
    x = _frames(run, "fiber")
    o = run.fiber_offsets
    radius = np.linalg.norm(x, axis=2)

    def gyration(p):
        centred = p - p.mean(axis=1, keepdims=True)
        return np.sqrt(np.einsum("fij,fij->f", centred, centred) / p.shape[1])

    return {"t": np.asarray(run.times), "mean_radius": radius.mean(axis=1), "gyration": gyration(x),
            "mean_radius_per_fiber": np.stack([radius[:, a:b].mean(axis=1) for a, b in zip(o[:-1], o[1:])], axis=1),
            "gyration_per_fiber": np.stack([gyration(x[:, a:b]) for a, b in zip(o[:-1], o[1:])], axis=1)}
