"""The discrete fiber: energy, exact forces, tangents, initial conformations and their relaxation.

The fiber is ``M + 1`` points ``X`` of shape ``(M + 1, 3)`` (``M`` segments of rest length ``ds``).
Its discrete energy (dimensionless; docs/model.md §2.4, corrections 2 and 3) is

    ℰ_h = (E/(2 ds³)) Σ_{k=1}^{M-1} |X_{k+1} - 2X_k + X_{k-1}|²
        + (K ds/2) Σ_m (|D_m| - 1)²  -  (β ds/2) Σ_m Q_m : τ̂_m τ̂_m,

with ``D_m = (X_{m+1} - X_m)/ds``, ``τ̂_m = D_m/|D_m|`` and ``Q_m`` the suspension's second moment
at the midpoint of segment ``m``, held fixed (not differentiated through ``X``). The free ends
``X_ss = X_sss = 0`` are imposed by linear ghost points ``X_{-1} = 2X_0 - X_1``,
``X_{-2} = 3X_0 - 2X_1`` (and likewise past ``X_M``), which make the discrete ``X_ss`` vanish at the
end points and the first ghosts (:func:`ghost_points`, :func:`second_differences`).

:func:`forces` returns the exact point forces ``F_m = -∂ℰ_h/∂X_m`` (a force; the line density of
the paper's ``F`` is ``F_m / ds``). Everything runs in the Rust engine (``activefiber_fiber``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from . import _engine
from ._arrays import fiber_offsets, real_input
from .tensors import to_sym6

#: Default fiber spacing as a fraction of the grid spacing h (IB markers at h/2 do not leak).
DS_FRACTION_OF_H = 0.5


@dataclass(frozen=True)
class FiberParams:
    """Fiber moduli and spacing (dimensionless).

    Parameters
    ----------
    E : float
        Bending modulus, ``>= 0`` (paper: 1e-4).
    K : float
        Stretching modulus, ``>= 0`` (paper: 10).
    beta : float
        Alignment strength with the suspension, finite (paper: 0 to 0.2; negative favours normal
        alignment).
    ds : float
        Rest spacing of the points, ``> 0`` (default ``h/2`` of the 64³ paper scene, 0.01875).
    """

    E: float = 1e-4
    K: float = 10.0
    beta: float = 0.0
    ds: float = DS_FRACTION_OF_H * 2.4 / 64

    def __post_init__(self):
        for name, allowed, ok in (
            ("E", "a finite bending modulus >= 0", lambda v: v >= 0),
            ("K", "a finite stretching modulus >= 0", lambda v: v >= 0),
            ("beta", "a finite alignment strength", lambda v: True),
            ("ds", "a finite spacing > 0", lambda v: v > 0),
        ):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"{name} = {value!r} is not allowed; expected {allowed}") from None
            if not (math.isfinite(value) and ok(value)):
                raise ValueError(f"{name} = {value!r} is not allowed; expected {allowed}")
            object.__setattr__(self, name, value)


def as_params(params) -> FiberParams:
    """A :class:`FiberParams` from itself or a mapping with keys ``E``, ``K``, ``beta``, ``ds``."""
    if isinstance(params, FiberParams):
        return params
    if isinstance(params, Mapping):
        missing = {"E", "K", "beta", "ds"} - set(params)
        extra = set(params) - {"E", "K", "beta", "ds"}
        if missing or extra:
            raise ValueError(
                f"params: keys {sorted(params)} are not allowed; expected exactly E, K, beta, ds"
                + (f" (missing {sorted(missing)})" if missing else "")
                + (f" (unknown {sorted(extra)})" if extra else "")
            )
        return FiberParams(**params)
    raise ValueError(f"params = {params!r} is not allowed; expected a FiberParams or a mapping")


def _points(X) -> np.ndarray:
    X = real_input("X", X, check_finite=False)  # complex refused here; the engine checks the values
    if X.ndim != 2 or X.shape[1] != 3:
        raise ValueError(f"X: shape {X.shape} is not allowed; expected (M + 1, 3)")
    if X.shape[0] < 3:
        raise ValueError(f"X: {X.shape[0]} points is not allowed; a fiber needs at least 3 points")
    if not np.isfinite(X).all():
        bad = int(np.argwhere(~np.isfinite(X))[0, 0])
        raise ValueError(f"X: point {bad} is {X[bad].tolist()}; coordinates must be finite")
    return X


def sym6(Q) -> np.ndarray:
    """Symmetric components (``activefiber.tensors`` order) of ``Q`` of shape ``(..., 3, 3)``,
    along the last axis.

    The symmetric part is taken (``Q : τ̂τ̂`` only sees it).
    """
    return to_sym6(Q, axis=-1)


def _q_mid(Q_mid, M: int):
    if Q_mid is None:
        return None
    Q = real_input("Q_mid", Q_mid)
    if Q.shape == (M, 3, 3):
        Q = sym6(Q)
    elif Q.shape != (M, 6):
        raise ValueError(f"Q_mid: shape {Q.shape} is not allowed; expected (M, 3, 3) or (M, 6) with M = {M}")
    return np.ascontiguousarray(Q)


def _call(fn, X, params, Q_mid):
    p = as_params(params)
    X = _points(X)
    return fn(X, _q_mid(Q_mid, X.shape[0] - 1), p.E, p.K, p.beta, p.ds)


def energy(X, params, Q_mid=None, parts: bool = False):
    """The discrete energy ``ℰ_h``.

    Parameters
    ----------
    X : array_like, shape (M + 1, 3)
        Fiber points.
    params : FiberParams or mapping
        Moduli ``E``, ``K``, ``beta`` and spacing ``ds``.
    Q_mid : array_like, shape (M, 3, 3) or (M, 6), optional
        Suspension second moment at the segment midpoints (components ``xx, xy, xz, yy, yz, zz``
        for ``(M, 6)``); ``None`` drops the alignment term.
    parts : bool
        Return ``{"bending", "stretching", "alignment"}`` instead of the total.
    """
    b, s, a = _call(_engine.fiber_energy, X, params, Q_mid)
    if parts:
        return {"bending": b, "stretching": s, "alignment": a}
    return b + s + a


def forces(X, params, Q_mid=None) -> np.ndarray:
    """Exact point forces ``F_m = -∂ℰ_h/∂X_m``, shape ``(M + 1, 3)``.

    Same arguments as :func:`energy`. The line force density is ``F / ds``; its spread onto the
    grid is ``Σ_m F_m δ_h(x - X_m)``.
    """
    return _call(_engine.fiber_forces, X, params, Q_mid)[0]


class FiberForces:
    """Reusable force evaluator for a time loop: holds the engine's work buffers and writes the
    forces into a caller-provided array (no allocation per call at a fixed ``M``).

    Parameters
    ----------
    params : FiberParams or mapping

    Examples
    --------
    >>> ff = FiberForces(FiberParams(ds=0.02))          # doctest: +SKIP
    >>> F = np.empty_like(X); e = ff(X, Q_mid, out=F)   # doctest: +SKIP
    """

    def __init__(self, params):
        self.params = as_params(params)
        p = self.params
        self._core = _engine.FiberMechanics(p.E, p.K, p.beta, p.ds)

    def __call__(self, X, Q_mid=None, out=None) -> float:
        """Write ``F_m = -∂ℰ_h/∂X_m`` into ``out`` (allocated if ``None``) and return ``ℰ_h``.

        ``X``: float64, C-contiguous, shape ``(M + 1, 3)`` (non-finite points are reported by the
        engine); ``Q_mid``: ``(M, 6)`` float64 C-contiguous or ``(M, 3, 3)``; ``out``: float64,
        C-contiguous, shape of ``X``. Use ``out=`` to avoid the allocation.
        """
        X = np.ascontiguousarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != 3:
            raise ValueError(f"X: shape {X.shape} is not allowed; expected (M + 1, 3)")
        Q = Q_mid
        if Q is not None and not (isinstance(Q, np.ndarray) and Q.shape == (X.shape[0] - 1, 6)):
            Q = _q_mid(Q, X.shape[0] - 1)
        if out is None:
            out = np.empty_like(X)
        return sum(self._core.forces_into(X, Q, out))


def tangents(X) -> np.ndarray:
    """Unit tangents ``τ̂_m`` of the ``M`` segments, shape ``(M, 3)``."""
    return _engine.fiber_tangents(_points(X))


def stretch(X, ds: float) -> dict:
    """``{"min", "max", "mean"}`` of the stretch ``|X_s| - 1`` over the segments."""
    lo, hi, mean = _engine.fiber_stretch(_points(X), float(ds))
    return {"min": lo, "max": hi, "mean": mean}


def ghost_points(X) -> np.ndarray:
    """Ghost points ``[X_{-2}, X_{-1}, X_{M+1}, X_{M+2}]`` of the free ends, shape ``(4, 3)``."""
    return _engine.fiber_ghost_points(_points(X))


def second_differences(X, ds: float) -> np.ndarray:
    """Discrete ``X_ss`` at the points with the ghost points, shape ``(M + 1, 3)`` (ends zero)."""
    return _engine.fiber_second_differences(_points(X), float(ds))


def random_conformation(M: int, ds: float, radius: float = 1.0, seed: int = 0) -> np.ndarray:
    """A reproducible random walk of ``M`` steps of length ``ds`` inside the sphere of ``radius``.

    Starts at the origin; each step is a uniform direction, redrawn if the point would lie
    farther than ``radius - ds`` from the centre or if the walk turns back by more than 120°
    (SplitMix64 generator; the same seed gives the same walk on every platform). Not yet
    relaxed: see :func:`relax` and :func:`initial_conformation`.

    Returns
    -------
    X : ndarray, shape (M + 1, 3)
    """
    if int(M) != M or M < 2:
        raise ValueError(f"M = {M!r} is not allowed; expected an integer number of segments >= 2")
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed = {seed!r} is not allowed; expected an integer >= 0")
    from ._resources import require_memory

    require_memory(24.0 * (M + 1), f"a random walk of M = {M} segments")
    return _engine.fiber_random_walk(int(M) + 1, float(ds), float(radius), int(seed) % 2**64)


def random_conformations(segments, ds: float, radius: float = 1.0, seed: int = 0):
    """Several fibers' random walks, ``segments[c]`` steps of length ``ds`` each, inside the
    sphere of ``radius``, one after the other in one array.

    One fiber is :func:`random_conformation` (from the centre). Several start at points drawn
    uniformly in the ball of half the radius (so that they begin apart, as chromosome
    territories do), each walk with its own seed drawn from ``seed``. Not yet relaxed: pass the
    offsets to :func:`relax`, whose excluded volume then also keeps the fibers from crossing.

    Returns
    -------
    X : ndarray, shape (N, 3)
        ``N = Σ (segments[c] + 1)`` points.
    offsets : ndarray of int64, shape (C + 1,)
        Fiber ``c`` is ``X[offsets[c]:offsets[c + 1]]``.
    """
    segments = list(segments)
    if not segments or any(int(m) != m or m < 2 for m in segments):
        raise ValueError(f"segments = {segments!r} is not allowed; expected a non-empty list of integers >= 2")
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed = {seed!r} is not allowed; expected an integer >= 0")
    from ._resources import require_memory

    total = sum(int(m) + 1 for m in segments)
    require_memory(24.0 * total, f"random walks of {total} points")
    x, offsets = _engine.fiber_random_walks([int(m) + 1 for m in segments], float(ds), float(radius), int(seed) % 2**64)
    return x, np.asarray(offsets, dtype=np.int64)


@dataclass
class RelaxInfo:
    """What :func:`relax` did.

    ``energies`` holds the total energy ``ℰ_h + ℰ_ev + ℰ_wall`` before the first and after every
    accepted step (non-increasing); ``min_distance`` is the smallest distance between points
    ``|i - j| >= 2`` at the end (capped at the cut-off); ``options`` the options used.
    """

    steps: int
    rejected: int
    energies: np.ndarray
    max_force: float
    converged: bool
    min_distance: float
    options: dict = field(default_factory=dict)


def relax_defaults(params, radius: float = 1.0) -> dict:
    """Default options of :func:`relax`: ``ev_strength = 0.01 K ds³``, ``cutoff = 2 ds``,
    ``dt = 0.9 min(ds/(2K), ds³/(8E))``, ``max_steps = 5000``, ``force_tol = 1e-4 K``."""
    p = as_params(params)
    return _engine.fiber_relax_defaults(p.E, p.K, p.beta, p.ds, float(radius))


def relax(X, params, radius: float = 1.0, Q_mid=None, offsets=None, **options):
    """Relax a conformation by ``∂X/∂t = F - ∂(ℰ_ev + ℰ_wall)/∂X`` inside the sphere.

    ``ℰ_ev = ε Σ_{i≠j, |i-j|≥2} φ(|X_i - X_j|)`` with ``φ`` the force-shifted cut-off ``1/r²``
    (zero beyond ``cutoff``; pairs from a cell list, O(M) per step), and a soft wall
    ``ε Σ_i φ(radius - |X_i|)``, infinite on the sphere. Forward Euler with backtracking: a step
    is accepted only if the total energy does not increase, so the energy decreases monotonically
    and no point reaches the sphere.

    Parameters
    ----------
    X : array_like, shape (M + 1, 3)
        Start, strictly inside the sphere.
    params : FiberParams or mapping
    radius : float
        Sphere radius (centred at the origin).
    Q_mid : array_like, shape (M, 3, 3) or (M, 6), optional
        Alignment tensor at the midpoints (usually ``None`` for the initial conformation).
    offsets : array_like of int, optional
        Several fibers in ``X`` (fiber ``c`` at points ``offsets[c] .. offsets[c + 1]``, as
        :func:`random_conformations` returns): each fiber's own energy, and the excluded volume
        between all points that are not neighbours along one fiber, so that fibers do not cross
        either. ``Q_mid`` then holds the segments of all fibers (``N - C`` rows).
    **options
        ``ev_strength``, ``cutoff``, ``dt``, ``max_steps``, ``force_tol`` overriding
        :func:`relax_defaults`.

    Returns
    -------
    X : ndarray, shape (M + 1, 3)
    info : RelaxInfo
    """
    p = as_params(params)
    X = _points(X)
    opts = relax_defaults(p, radius)
    unknown = set(options) - (set(opts) - {"radius"})
    if unknown:
        raise ValueError(f"relax: options {sorted(unknown)} are not allowed; expected {sorted(set(opts) - {'radius'})}")
    opts.update({k: v for k, v in options.items() if v is not None})
    offsets = None if offsets is None else [int(o) for o in fiber_offsets(offsets, X.shape[0], min_points=3)]
    segments = X.shape[0] - (1 if offsets is None else len(offsets) - 1)
    Xr, rep = _engine.fiber_relax(
        X, _q_mid(Q_mid, segments), p.E, p.K, p.beta, p.ds, float(opts["radius"]),
        float(opts["ev_strength"]), float(opts["cutoff"]), float(opts["dt"]),
        int(opts["max_steps"]), float(opts["force_tol"]), offsets,
    )
    return Xr, RelaxInfo(options=opts, **rep)


def initial_conformation(M: int, params, radius: float = 1.0, seed: int = 0, **options):
    """:func:`random_conformation` followed by :func:`relax`; returns ``(X, info)``."""
    p = as_params(params)
    return relax(random_conformation(M, p.ds, radius, seed), p, radius, **options)


def min_nonneighbour_distance(X, cutoff: float, offsets=None):
    """Smallest distance between points closer than ``cutoff`` that are not neighbours along one
    fiber (``|i - j| >= 2`` within a fiber; any two points of different fibers, with ``offsets``
    as in :func:`relax`), else ``None``."""
    X = _points(X)
    offsets = None if offsets is None else [int(o) for o in fiber_offsets(offsets, X.shape[0], min_points=3)]
    return _engine.fiber_min_nonneighbour_distance(X, float(cutoff), offsets)


def fiber_length(phi: float, r_h: float, radius: float = 1.0) -> float:
    """Fiber length from the volume fraction, ``L = φ (4π R³/3) / (π r_h²)``.

    Parameters
    ----------
    phi : float
        Effective volume fraction in ``(0, 1)`` (paper: 0.15).
    r_h : float
        Hydrodynamic radius of the regularized delta on the scene's grid
        (:func:`activefiber.ib.hydrodynamic_radius`; 1.4685 h for the 6-point kernel).
    radius : float
        Sphere radius ``R`` (the length unit, 1).
    """
    for name, v in (("phi", phi), ("r_h", r_h), ("radius", radius)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} = {v!r} is not allowed; expected a finite value > 0")
    if phi >= 1:
        raise ValueError(f"phi = {phi!r} is not allowed; expected a volume fraction in (0, 1)")
    length = phi * (4.0 * math.pi * radius**3 / 3.0) / (math.pi * r_h * r_h) if r_h * r_h > 0 else math.inf
    if not math.isfinite(length):
        raise ValueError(f"r_h = {r_h!r}, radius = {radius!r} is not allowed; they give no finite fiber length")
    return length


def default_ds(h: float) -> float:
    """Default fiber spacing for grid spacing ``h``: ``DS_FRACTION_OF_H * h``."""
    return DS_FRACTION_OF_H * float(h)


def n_segments(length: float, ds: float) -> int:
    """Number of segments ``M = round(L / ds)`` (at least 2); ``ValueError`` for a length and
    spacing that give no finite count (a zero, non-finite or negative one)."""
    count = length / ds if ds > 0 else math.inf
    if not (length >= 0 and math.isfinite(count)):
        raise ValueError(f"length = {length!r}, ds = {ds!r} is not allowed; expected a finite length >= 0 and "
                         "a spacing ds > 0 giving a finite number of segments")
    return max(2, int(round(count)))


def euler_time_step_limit(h: float, K: float, E: float, kernel: str = "bkp6") -> dict:
    """Forward-Euler time-step limits of the IB-advected fiber (docs/model.md §2.9).

    Linear-stability limits for the 6-point kernel: ``Δt < 50 h²/K`` (stretching; measured in the
    coupled step up to n = 64, the published 140 is too permissive here) and ``Δt < 70 h⁴/E``
    (bending), nearly independent of ``ds`` in ``[h/2, h]``. A zero modulus gives ``inf``.

    Returns
    -------
    dict
        ``{"stretching", "bending", "dt"}`` with ``dt`` the smaller of the two.
    """
    return time_step_limit(h, K, E, "explicit", kernel)


def time_step_limit(h: float, K: float, E: float, scheme: str = "explicit", kernel: str = "bkp6") -> dict:
    """Time-step limits of the fiber scheme ``"explicit"`` (forward Euler, as
    :func:`euler_time_step_limit`), ``"implicit"`` (the linearly implicit step, ``Δt < 400 h²/K``
    and ``2100 h⁴/E``) or ``"sbdf2"`` (its second-order form, ``Δt < 200 h²/K`` and ``2100 h⁴/E``;
    docs/fiber.md, "Time schemes"), for the 6-point kernel.

    Returns
    -------
    dict
        ``{"stretching", "bending", "dt"}`` with ``dt`` the smaller of the two.
    """
    if kernel != "bkp6":
        raise ValueError(f"kernel = {kernel!r} is not allowed; limits are known for 'bkp6' only")
    if scheme not in _engine.FIBER_DT_CONSTANTS:
        raise ValueError(f"scheme = {scheme!r} is not allowed; expected one of {sorted(_engine.FIBER_DT_CONSTANTS)}")
    for name, v in (("h", h), ("K", K), ("E", E)):
        if not (math.isfinite(v) and v >= 0) or (name == "h" and v <= 0):
            raise ValueError(f"{name} = {v!r} is not allowed; expected a finite value >= 0 (h > 0)")
    stretching, bending = _engine.fiber_dt_limit(float(h), float(K), float(E), scheme)
    return {"stretching": stretching, "bending": bending, "dt": min(stretching, bending)}
