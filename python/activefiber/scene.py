"""Scenes: everything a run needs, as TOML in and out, validated before any heavy work.

A scene has the sections ``domain``, ``suspension``, ``fiber``, ``tracers``, ``time`` and
``output``. Every field has a default, a unit and an allowed range, listed in the dataclass
docstrings below and in ``docs/scenes.md``. Lengths are in units of the sphere radius R
(the paper's non-dimensionalization); times in units of the active time scale.

``Scene.from_toml`` reports every invalid or unknown field at once as a
:class:`~activefiber.errors.SceneError`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import reprlib
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from . import _engine
from .errors import SceneError

#: The most steps a run may take (t_end / dt): beyond it the step count is no longer exact in the
#: run file's float64 times, and no run on one machine gets there.
MAX_STEPS = 10**9
#: The most fibers a scene may hold (each is relaxed and its statistics analysed separately).
MAX_FIBERS = 10_000


#: Seconds per unit of work on two cores of the machine class the tables were measured on
#: (benchmarks/results/step.md, docs/sphere.md), each rounded down to a lower bound: a step costs
#: at least 0.3 µs per grid cell (periodic suspension, n = 64, 2 threads: 97 ms / 64³ = 0.37 µs)
#: and 1 µs per fiber point (the sphere scene's fiber phase, 9 ms for 3518 points: 2.6 µs); a
#: relaxation step 1 µs per point; forming the boundary matrices 0.1 µs per marker and cell
#: (S + H at n = 64, 1.75h: 208 s for 2820 markers: 0.28 µs).
WORK_RATES = {"step_cell": 0.3e-6, "step_point": 1e-6, "relax_point_step": 1e-6, "formation_column_cell": 0.1e-6}
#: Largest lower bounds on the setup and the run a scene may have without ``time.allow_long_run``:
#: 4 hours (the paper scene's setup is a few minutes) and 7 days (its runs take hours).
WORK_BOUNDS = {"setup": 4 * 3600.0, "run": 7 * 86400.0}


def _hours(seconds: float) -> str:
    return f"{seconds / 3600:.3g} h" if seconds < 86400 * 10 else f"{seconds / 86400:.3g} days"


@functools.lru_cache(maxsize=None)
def _radius_over_h(kernel: str) -> float:
    """The kernel's hydrodynamic radius in grid spacings, measured once (``ib.hydrodynamic_radius``)."""
    from .ib import hydrodynamic_radius

    return hydrodynamic_radius(kernel)


def _spec(default, doc, check=None, choices=None):
    """A scene field: default, one-line doc with unit and range, and a validity check."""
    return field(default=default, metadata={"doc": doc, "check": check, "choices": choices})


def _positive(v):
    return v > 0


def _nonneg(v):
    return v >= 0


@dataclass
class Domain:
    """Where the fluid lives.

    kind            "sphere" (no slip, anchored Q on |x| = radius) or "periodic" (triply periodic box)
    n               cells per side of the periodic box, even, >= 16 (h = length / n)
    length          box side [R], > 0; a sphere needs length > 2 (radius + (max(0, -marker_inset) + support) h)
    radius          sphere radius [R], > 0 (sphere only)
    marker_spacing  boundary marker spacing [h], in (0, 4] (sphere only; 1.75 from benchmarks/results/sphere.md)
    marker_inset    markers sit at radius - marker_inset h, in [-2, 2]; -0.45 (outside) measured best
    kernel          regularized delta function: "bkp6" (6-point C3, default) or "peskin4"
    tikhonov        relative diagonal shift of the boundary mobility matrices, >= 0 (0: none)
    markers         boundary marker set: "symmetric" (mirror-symmetric, factors in 8 blocks: 1/8 of
                    the memory) or "fibonacci" (dense factors); docs/sphere.md compares them
    """

    kind: str = _spec("sphere", "sphere or periodic", choices=("sphere", "periodic"))
    n: int = _spec(64, "cells per side, even, >= 16", lambda v: v >= 16 and v % 2 == 0)
    length: float = _spec(2.4, "box side [R], > 0", _positive)
    radius: float = _spec(1.0, "sphere radius [R], > 0", _positive)
    marker_spacing: float = _spec(_engine.DEFAULT_MARKER_SPACING_H, f"marker spacing [h], in (0, {_engine.MAX_MARKER_SPACING_H:g}]",
                                  lambda v: 0 < v <= _engine.MAX_MARKER_SPACING_H)
    marker_inset: float = _spec(_engine.DEFAULT_MARKER_INSET_H, "marker inset [h], in [-2, 2]", lambda v: -2 <= v <= 2)
    kernel: str = _spec("bkp6", "bkp6 or peskin4", choices=("bkp6", "peskin4"))
    tikhonov: float = _spec(0.0, ">= 0", _nonneg)
    markers: str = _spec(_engine.DEFAULT_MARKERS, " or ".join(_engine.MARKER_SETS), choices=tuple(_engine.MARKER_SETS))

    @property
    def h(self) -> float:
        """Grid spacing ``length / n`` [R]."""
        return self.length / self.n


@dataclass
class Suspension:
    """The active suspension of force dipoles (Q-tensor model with the Bingham closure).

    enabled        false for a passive fluid with no Q field
    sigma_a        sign of the dipole strength: -1 extensile (pushers), +1 contractile, 0 passive
    D_T            translational diffusion, >= 0
    D_R            rotational diffusion, >= 0
    nu             boundary anchoring Q_b = nu nn + (1 - nu)/2 (I - nn), in [0, 1]
    beta           fiber-suspension alignment strength, >= 0
    perturbation   amplitude of the random traceless perturbation of the isotropic initial Q, in [0, 0.1]
    seed           seed of that perturbation, integer >= 0
    tangent_field  "vector" (the paper's pi r_h^2 S[tau ds]) or "tensor" (head-tail symmetric S[tau tau ds])
    sigma_b        particle constraint stress sigma_b S_B(Q):E, >= 0 (0: the paper's dilute model; inside the sphere only)
    zeta           steric (Maier-Saupe) alignment 4 zeta (Q.Q - S_B(Q):Q), >= 0 (its stress inside the sphere only)
    """

    enabled: bool = _spec(True, "true or false")
    sigma_a: float = _spec(-1.0, "one of -1, 0, 1", lambda v: v in (-1.0, 0.0, 1.0))
    D_T: float = _spec(5e-4, ">= 0", _nonneg)
    D_R: float = _spec(1e-3, ">= 0", _nonneg)
    nu: float = _spec(0.1, "in [0, 1]", lambda v: 0 <= v <= 1)
    beta: float = _spec(0.0, ">= 0", _nonneg)
    perturbation: float = _spec(0.01, "in [0, 0.1]", lambda v: 0 <= v <= 0.1)
    seed: int = _spec(0, "integer >= 0", _nonneg)
    tangent_field: str = _spec("vector", "vector or tensor", choices=("vector", "tensor"))
    sigma_b: float = _spec(0.0, ">= 0", _nonneg)
    zeta: float = _spec(0.0, ">= 0", _nonneg)


@dataclass
class Fiber:
    """The elastic fibers.

    enabled      false for a scene without a fiber (no spreading is done at all)
    count        number of fibers, integer in [1, 10000]
    phi          volume fraction of all fibers, pi r_h^2 L_total / (4 pi R^3 / 3), in (0, 1);
                 shared equally among the fibers unless length > 0 or lengths is given
    length       length of each fiber [R]; 0 means "from phi"
    lengths      each fiber's length [R] as a list of count numbers > 0; empty means "from length or phi"
    E            bending modulus, >= 0
    K            stretching modulus, >= 0
    ds_over_h    point spacing ds in units of h, in (0, 2]
    seed         seed of the random initial walk, integer >= 0
    relax_steps  relaxation iterations of the initial walk, integer >= 0
    max_stretch  the run stops if a segment's stretch |X_s| - 1 leaves [-max_stretch, max_stretch]
                 at a frame, >= 0 (0: no limit); a run guard, not physics (a resume may change it)
    """

    enabled: bool = _spec(True, "true or false")
    count: int = _spec(1, "integer in [1, 10000]", lambda v: 1 <= v <= MAX_FIBERS)
    phi: float = _spec(0.15, "in (0, 1)", lambda v: 0 < v < 1)
    length: float = _spec(0.0, ">= 0 (0: from phi)", _nonneg)
    lengths: tuple = _spec((), "a list of fiber.count lengths [R], each > 0 (empty: from length or phi)",
                           lambda v: all(x > 0 for x in v))
    E: float = _spec(1e-4, ">= 0", _nonneg)
    K: float = _spec(10.0, ">= 0", _nonneg)
    ds_over_h: float = _spec(0.5, "in (0, 2]", lambda v: 0 < v <= 2)
    seed: int = _spec(0, "integer >= 0", _nonneg)
    relax_steps: int = _spec(2000, "integer >= 0", _nonneg)
    max_stretch: float = _spec(0.25, ">= 0 (0: no limit)", _nonneg)


@dataclass
class Tracers:
    """Passive Lagrangian tracers moving with the interpolated velocity.

    count  number of tracers, integer >= 0
    seed   seed of their uniform random initial positions, integer >= 0
    """

    count: int = _spec(0, "integer >= 0", _nonneg)
    seed: int = _spec(1, "integer >= 0", _nonneg)


@dataclass
class Time:
    """Time stepping (first-order IMEX).

    dt                 time step, > 0 (default 0.005, the paper scenes' value); refused beyond the fiber scheme's limit unless allowed
                       (adaptive: the largest step; its smallest, dt/2^(adaptive_levels-1), must be within the limit)
    steps              number of steps, integer >= 1; ignored when t_end > 0
    t_end              final time (0: use steps), >= 0
    allow_unstable_dt  run with a dt beyond the fiber stability limit
    fiber_scheme       "explicit" (forward Euler), "implicit" (linearly implicit in the fiber's own
                       elastic force through a local self-mobility; stable at larger dt, first order)
                       or "sbdf2" (the same local operator by second-order SBDF, the rest
                       extrapolated from the last two steps; docs/fiber.md)
    adaptive           step adaptively: dt is then the largest step, each step of dt is made of
                       substeps dt/2^k (k < adaptive_levels), each accepted or undone and halved by
                       the two controls below (docs/time.md)
    adaptive_levels    number of step sizes dt, dt/2, ..., integer 1..8 (the sphere forms one Q
                       factor per level)
    cfl                largest max|u| dt/h of a substep, > 0
    max_dstretch       largest change of a fiber segment's stretch in a substep, > 0
    allow_long_run     run a scene whose work estimate exceeds the bounds (setup 4 h, run 7 days
                       on this machine class; docs/scenes.md, "Work estimate")
    """

    dt: float = _spec(0.005, "> 0", _positive)
    steps: int = _spec(100, "integer >= 1", lambda v: v >= 1)
    t_end: float = _spec(0.0, ">= 0 (0: use steps)", _nonneg)
    allow_unstable_dt: bool = _spec(False, "true or false")
    fiber_scheme: str = _spec("explicit", "explicit, implicit or sbdf2", choices=("explicit", "implicit", "sbdf2"))
    adaptive: bool = _spec(False, "true or false")
    adaptive_levels: int = _spec(4, "integer from 1 to 8", lambda v: 1 <= v <= 8)
    cfl: float = _spec(0.5, "> 0", _positive)
    max_dstretch: float = _spec(0.001, "> 0", _positive)
    allow_long_run: bool = _spec(False, "true or false")

    def total_steps(self) -> int:
        """Number of steps the run takes: ``round(t_end / dt)`` (at least 1) when ``t_end`` is
        set, else ``steps``."""
        return max(1, round(self.t_end / self.dt)) if self.t_end > 0 else self.steps


@dataclass
class Output:
    """What a run writes.

    path              HDF5 output file (relative paths are relative to the working directory)
    every             steps between frames, integer >= 1
    fields            "full" (whole Q and u), "midplane" (z = 0 cross sections) or "none"
    checkpoint_every  steps between checkpoints, integer >= 1
    """

    path: str = _spec("run.h5", "a file path, not empty", lambda v: bool(v.strip()))
    every: int = _spec(10, "integer >= 1", lambda v: v >= 1)
    fields: str = _spec("midplane", "full, midplane or none", choices=("full", "midplane", "none"))
    checkpoint_every: int = _spec(100, "integer >= 1", lambda v: v >= 1)


SECTIONS = {"domain": Domain, "suspension": Suspension, "fiber": Fiber, "tracers": Tracers,
            "time": Time, "output": Output}


def _type_ok(value, typ) -> bool:
    if typ is bool:
        return isinstance(value, bool)
    if typ is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if typ is float:
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            return False
        try:
            return math.isfinite(float(value))
        except OverflowError:  # an integer of hundreds of digits: beyond every float
            return False
    if typ is str:
        return isinstance(value, str)
    if typ is tuple:
        return isinstance(value, (list, tuple)) and all(_type_ok(v, float) for v in value)
    return True


_TYPE_NAMES = {bool: "a boolean", int: "an integer", float: "a finite number", str: "a string",
               tuple: "a list of finite numbers"}


@dataclass
class Scene:
    """A complete run description; see the section classes for fields, units and ranges."""

    name: str = "custom"
    domain: Domain = field(default_factory=Domain)
    suspension: Suspension = field(default_factory=Suspension)
    fiber: Fiber = field(default_factory=Fiber)
    tracers: Tracers = field(default_factory=Tracers)
    time: Time = field(default_factory=Time)
    output: Output = field(default_factory=Output)

    # ---- construction -------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any], name: str | None = None) -> "Scene":
        """Build and validate a scene from nested mappings; raise SceneError listing every problem.

        Parameters
        ----------
        data : dict
            ``{section: {field: value}}`` for the sections ``domain``, ``suspension``, ``fiber``,
            ``tracers``, ``time``, ``output`` (any omitted section or field takes its default;
            fields, units and ranges in ``docs/scenes.md``), and optionally ``name``.
        name : str, optional
            The scene's name when ``data`` has none (default ``"custom"``).
        """
        problems: list[tuple[str | None, Any, str]] = []
        data = dict(data)
        scene_name = data.pop("name", name or "custom")
        if not isinstance(scene_name, str):
            problems.append(("name", scene_name, "must be a string"))
            scene_name = "custom"
        sections = {}
        for key, value in data.items():
            if key not in SECTIONS:
                home = [s for s, c in SECTIONS.items() if key in {f.name for f in dataclasses.fields(c)}]
                where = f" ({key} is a field of {' and '.join(f'[{s}]' for s in home)}: write it below that header)" if home else ""
                problems.append((key, value, f"unknown section; allowed: {', '.join(SECTIONS)}{where}"))
        for sname, scls in SECTIONS.items():
            raw = data.get(sname, {})
            if not isinstance(raw, dict):
                problems.append((sname, raw, "must be a table"))
                raw = {}
            fields = {f.name: f for f in dataclasses.fields(scls)}
            kwargs = {}
            for key, value in raw.items():
                fname = f"{sname}.{key}"
                if key not in fields:
                    problems.append((fname, value, f"unknown field; allowed: {', '.join(fields)}"))
                    continue
                f = fields[key]
                typ = type(f.default)
                if not _type_ok(value, typ):
                    problems.append((fname, value, f"must be {_TYPE_NAMES[typ]} ({f.metadata['doc']})"))
                    continue
                kwargs[key] = float(value) if typ is float else tuple(map(float, value)) if typ is tuple else value
            sections[sname] = scls(**kwargs)
        scene = cls(name=scene_name, **sections)
        problems += scene._range_problems(skip={p[0] for p in problems if p[0]})
        if problems:
            raise SceneError(problems)
        return scene

    @classmethod
    def from_toml(cls, source: str | Path) -> "Scene":
        """Read a scene from a TOML file path or TOML text.

        Any failure of the parser is a :class:`SceneError` naming the file (for a file) and
        the parser's line and column where it gives them. A file that sets no field is refused
        (far more often a mistake than a wish for the default scene); a file that does not set
        ``output.path`` writes ``STEM.h5`` in the working directory, as the built-in scenes are
        named after themselves.

        Parameters
        ----------
        source : str or pathlib.Path
            A path (a ``Path``, or a one-line string ending in ``.toml``) or the TOML text itself.
        """
        text, name = _read_source(source)
        is_file = name is not None
        what = ("scene", str(source)) if is_file else (None, None)
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise SceneError([(*what, f"not valid TOML: {e}")]) from None
        except RecursionError:
            raise SceneError([(*what, "not a scene: the TOML is nested too deeply")]) from None
        except Exception as e:  # noqa: BLE001 -- a parser failure of any other kind is still a bad file
            raise SceneError([(*what, f"not valid TOML ({type(e).__name__}: {e})")]) from None
        if is_file:
            if not {k for k in data if k != "name"}:
                raise SceneError([(*what, "sets no field; allowed: a scene with at least one section (a file that "
                                   "sets nothing is a mistake more often than a wish for the defaults: to run "
                                   "a default scene, name a built-in one: " + ", ".join(builtin_names()) + ")")])
            output = data.get("output")
            if output is None or (isinstance(output, dict) and "path" not in output):
                data = {**data, "output": {**(output or {}), "path": f"{name}.h5"}}
        return cls.from_dict(data, name=name)

    @classmethod
    def builtin(cls, name: str) -> "Scene":
        """One of the scenes shipped with the package (see :func:`builtin_names`)."""
        names = builtin_names()
        if name not in names:
            raise SceneError([("scene", name, f"unknown built-in scene; available: {', '.join(names)}")])
        text = resources.files("activefiber").joinpath("scenes", f"{name}.toml").read_text()
        return cls.from_dict(tomllib.loads(text), name=name)

    @classmethod
    def load(cls, spec: str | Path) -> "Scene":
        """A built-in scene by name, or a TOML file.

        Parameters
        ----------
        spec : str or pathlib.Path
            A name from :func:`builtin_names` or the path of a scene's TOML file.
        """
        if isinstance(spec, str) and spec in builtin_names():
            return cls.builtin(spec)
        path = Path(spec)
        if not path.exists():
            raise SceneError([("scene", str(spec), "neither a TOML file nor a built-in scene; built-in: "
                               + ", ".join(builtin_names()))])
        return cls.from_toml(path)

    def to_dict(self) -> dict[str, Any]:
        """The scene as nested dicts, one per section plus ``name``: what :meth:`from_dict`
        reads back and :meth:`to_toml` writes."""
        out: dict[str, Any] = {"name": self.name}
        for sname in SECTIONS:
            out[sname] = dataclasses.asdict(getattr(self, sname))
        return out

    def to_toml(self) -> str:
        """TOML text that :meth:`from_toml` reads back to an equal scene."""
        lines = [f"name = {_toml_value(self.name)}"]
        for sname in SECTIONS:
            lines.append(f"\n[{sname}]")
            for key, value in dataclasses.asdict(getattr(self, sname)).items():
                lines.append(f"{key} = {_toml_value(value)}")
        return "\n".join(lines) + "\n"

    # ---- derived quantities ---------------------------------------------------------------
    def walk_radius(self) -> float:
        """Radius of the ball the fiber's initial random walk and the tracers fill: the sphere,
        or 0.4 of a periodic box's side."""
        return self.domain.radius if self.domain.kind == "sphere" else 0.4 * self.domain.length

    def fiber_points(self) -> int:
        """Number of points of all fibers (0 without a fiber)."""
        return sum(self.fiber_point_counts())

    def fiber_point_counts(self) -> list[int]:
        """Each fiber's number of points ``M_c + 1`` (``M_c = round(L_c / ds)``, at least 2),
        from :meth:`fiber_lengths`; empty without a fiber."""
        if not self.fiber.enabled:
            return []
        from .fiber import n_segments

        ds = self.fiber.ds_over_h * self.domain.h
        return [n_segments(length, ds) + 1 for length in self.fiber_lengths()]

    def fiber_lengths(self) -> list[float]:
        """Each fiber's length: ``fiber.lengths``, else ``fiber.length`` for every fiber, else
        the length from φ (``L = φ (4π R³/3) / (π r_h²)``, r_h the kernel's hydrodynamic
        radius) shared equally among ``fiber.count`` fibers."""
        f = self.fiber
        if f.lengths:
            return list(f.lengths)
        if f.length > 0:
            return [f.length] * f.count
        r_h = _radius_over_h(self.domain.kernel) * self.domain.h
        radius = self.walk_radius()
        area = r_h * r_h  # products: inf or 0, not OverflowError, for absurd grids
        total = f.phi * (4.0 / 3.0) * radius * radius * radius / area if area > 0 else math.inf
        return [total / f.count] * f.count

    def fiber_length(self) -> float:
        """The length of all fibers together."""
        return sum(self.fiber_lengths())

    def _size_problems(self, valid) -> list:
        """A fiber that cannot fit, a walk step too long for its ball, and a scene larger than
        the machine's memory, each named by the field that sets it."""
        problems = []
        d, f = self.domain, self.fiber
        radius = self.walk_radius()
        fiber_ok = f.enabled and valid("fiber.ds_over_h", "fiber.length", "fiber.lengths", "fiber.count", "fiber.phi",
                                       "domain.radius", "domain.kernel")
        if fiber_ok:
            ds = f.ds_over_h * d.h
            if not radius > 4 * ds:
                problems.append(("fiber.ds_over_h", f.ds_over_h, f"gives a walk step ds = {ds:.4g}, too long inside "
                                 f"radius {radius:g}; allowed: below {radius / (4 * d.h):.3g} here (ds < radius/4)"))
            r_h = _radius_over_h(d.kernel) * d.h
            volume = 4.0 / 3.0 * math.pi * radius * radius * radius
            fraction = math.pi * r_h * r_h * self.fiber_length() / volume if volume > 0 else math.inf
            given = "fiber.lengths" if f.lengths else "fiber.length" if f.length > 0 else None
            if given and not fraction < 1:
                value = list(f.lengths) if f.lengths else f.length
                problems.append((given, value, f"{'together fill' if f.lengths or f.count > 1 else 'fills'} {fraction:.3g} times the volume of radius {radius:g} "
                                 f"(cross-section π r_h², r_h = {r_h:.4g}); allowed: below "
                                 f"{volume / (math.pi * r_h * r_h):.4g} in all (volume fraction < 1)"))
        from ._resources import SHARE, available_memory, boundary_matrix_bytes_at_least

        avail = available_memory()
        if avail is None or not valid("tracers.count"):
            return problems
        # per grid cell: about 80 float64 fields (Q and its work arrays, u, forces, spectra); per
        # fiber point: its coordinates, forces, spreading weights and the relaxation's lists
        parts = {"domain.n": (d.n, 640.0 * float(d.n) ** 3),
                 "tracers.count": (self.tracers.count, 400.0 * self.tracers.count)}
        matrices = 0.0
        if d.kind == "sphere" and valid("domain.radius", "domain.marker_spacing", "domain.marker_inset", "domain.markers"):
            # n and the spacing (in h) set the marker count together: blame the spacing if lowered
            levels = self.time.adaptive_levels if self.time.adaptive and valid("time.adaptive_levels") else 1
            matrices = boundary_matrix_bytes_at_least(d.radius, d.marker_spacing, d.marker_inset, d.h, levels, d.markers)
            key = "domain.marker_spacing" if d.marker_spacing < _engine.DEFAULT_MARKER_SPACING_H else "domain.n"
            value, grid = parts.get(key, (d.marker_spacing, 0.0))
            parts[key] = (value, grid + matrices)
        if fiber_ok:
            key = "fiber.lengths" if f.lengths else "fiber.length" if f.length > 0 else "fiber.ds_over_h"
            ds = f.ds_over_h * d.h
            parts[key] = (getattr(f, key[6:]), 2000.0 * (self.fiber_length() / ds + f.count) if ds > 0 else math.inf)
        total = sum(b for _, b in parts.values())
        if total > SHARE * avail:
            name, (value, _) = max(parts.items(), key=lambda kv: kv[1][1])
            why = (" (mostly the sphere's boundary matrices: lower domain.n or raise domain.marker_spacing)"
                   if matrices > total / 2 else "")
            problems.append((name, value, f"the scene needs about {total / 1e9:.3g} GB, more than the "
                             f"{SHARE * avail / 1e9:.3g} GB this machine has available{why}"))
        return problems


    def work_estimate(self) -> dict:
        """Lower bounds on the wall time, in seconds on two cores of this machine class, of the
        setup (``relaxation`` of the initial fibers, ``factors``: forming the sphere's boundary
        matrices) and of the ``run`` (every step), from the committed step and formation tables
        (:data:`WORK_RATES`); each a lower bound, so a scene refused by them takes at least as
        long as the message says."""
        d, f = self.domain, self.fiber
        cells = float(d.n) ** 3
        points = float(self.fiber_points()) if f.enabled else 0.0
        relax = WORK_RATES["relax_point_step"] * points * f.relax_steps
        factors = 0.0
        if d.kind == "sphere" and (f.enabled or self.suspension.enabled):
            from ._resources import boundary_matrix_bytes_at_least

            # markers (a lower bound, as the memory check counts them) from the bytes of the matrices
            markers = math.sqrt(boundary_matrix_bytes_at_least(d.radius, d.marker_spacing, d.marker_inset, d.h) / 80.0)
            factors = WORK_RATES["formation_column_cell"] * markers * cells
        run = self.time.total_steps() * (WORK_RATES["step_cell"] * cells + WORK_RATES["step_point"] * points)
        return {"relaxation": relax, "factors": factors, "run": run}

    def _work_problems(self) -> list:
        """A scene whose setup or run would exceed :data:`WORK_BOUNDS`, named by the field that
        costs most, unless ``time.allow_long_run``."""
        if self.time.allow_long_run:
            return []
        est = self.work_estimate()
        d, f, t = self.domain, self.fiber, self.time
        setup = est["relaxation"] + est["factors"]
        problems = []
        if setup > WORK_BOUNDS["setup"]:
            if est["relaxation"] >= est["factors"]:
                what = f"relaxing the initial fibers: {self.fiber_points():.3g} points, {f.relax_steps} steps"
                default = Fiber()
                name = ("fiber.ds_over_h" if f.ds_over_h < default.ds_over_h else "fiber.relax_steps"
                        if f.relax_steps > default.relax_steps else "fiber.lengths" if f.lengths
                        else "fiber.length" if f.length > 0 else "fiber.phi")
                value = getattr(f, name[6:])
            else:
                name, value, what = ("domain.marker_spacing", d.marker_spacing, "forming the sphere's boundary matrices") \
                    if d.marker_spacing < _engine.DEFAULT_MARKER_SPACING_H else ("domain.n", d.n, "forming the sphere's boundary matrices")
            problems.append((name, value, f"the setup ({what}) would take at least {_hours(setup)} on this machine "
                             f"class, beyond the {_hours(WORK_BOUNDS['setup'])} allowed; a smaller scene, or set "
                             "time.allow_long_run = true"))
        if est["run"] > WORK_BOUNDS["run"]:
            field = "time.t_end" if t.t_end > 0 else "time.steps"
            problems.append((field, getattr(t, field[5:]), f"the run ({t.total_steps():.3g} steps of a {d.n}³ grid"
                             f"{f' and {self.fiber_points():.3g} fiber points' if f.enabled else ''}) would take at least "
                             f"{_hours(est['run'])} on this machine class, beyond the {_hours(WORK_BOUNDS['run'])} "
                             "allowed; fewer steps, a coarser grid, or set time.allow_long_run = true"))
        return problems

    def fiber_dt_limit(self) -> float:
        """Largest stable fiber time step of this grid and ``time.fiber_scheme`` (inf without a
        fiber): the engine's limits dt < C_K h²/K, C_E h⁴/E (docs/model.md §2.9)."""
        if not self.fiber.enabled:
            return math.inf
        return min(_engine.fiber_dt_limit(float(self.domain.h), float(self.fiber.K), float(self.fiber.E), self.time.fiber_scheme))

    # ---- validation -----------------------------------------------------------------------
    def _range_problems(self, skip=frozenset()):
        """Every field out of its range, then the checks across fields whose inputs are all
        valid (``skip``: fields already reported, e.g. of the wrong type): one problem is
        reported once, never echoed by a check that read its default instead."""
        problems = []
        for sname in SECTIONS:
            sec = getattr(self, sname)
            for f in dataclasses.fields(sec):
                value = getattr(sec, f.name)
                check, choices = f.metadata["check"], f.metadata["choices"]
                bad = (choices is not None and value not in choices) or (check is not None and not check(value))
                if bad:
                    allowed = f"allowed: {', '.join(choices)}" if choices else f"allowed: {f.metadata['doc']}"
                    problems.append((f"{sname}.{f.name}", value, allowed))
        invalid = set(skip) | {p[0] for p in problems}

        def valid(*names):
            return not any(n in invalid for n in names)

        d = self.domain
        if not valid("domain.n", "domain.length"):
            return problems  # every check below needs h
        if valid("output.path"):
            try:
                if Path(self.output.path).is_dir():
                    problems.append(("output.path", self.output.path, "is a directory; allowed: a file path"))
            except (OSError, ValueError) as e:  # a name too long for the file system, a NUL byte
                problems.append(("output.path", self.output.path[:80], f"cannot be a file path ({e}); allowed: a file path"))
        t = self.time
        steps = t.t_end / t.dt if t.t_end > 0 else t.steps
        if valid("time.dt", "time.t_end", "time.steps") and not steps <= MAX_STEPS:
            field = "time.t_end" if t.t_end > 0 else "time.steps"
            problems.append((field, getattr(t, field[5:]), f"gives {steps:.3g} steps of dt = {t.dt:g}; "
                             f"allowed: at most {MAX_STEPS:.0e} steps"))
        if d.kind == "sphere" and valid("domain.radius", "domain.marker_inset", "domain.kernel"):
            support = 3 if d.kernel == "bkp6" else 2
            need = 2 * (d.radius + (max(0.0, -d.marker_inset) + support) * d.h)
            if d.length <= need:
                problems.append(("domain.length", d.length,
                                 f"the sphere of radius {d.radius} with its markers ({-d.marker_inset:g}h outside), the "
                                 f"kernel support ({support}h) needs a box side larger than {need:.4g}"))
        if not self.suspension.enabled and not self.fiber.enabled and self.tracers.count == 0:
            problems.append((None, None, "the scene has no suspension, no fiber and no tracers: nothing to simulate"))
        f = self.fiber
        if f.enabled and f.length == 0 and not f.lengths and f.phi <= 0:
            problems.append(("fiber.phi", f.phi, "needed (> 0) when fiber.length = 0 and fiber.lengths is empty"))
        if f.enabled and f.lengths and valid("fiber.count", "fiber.lengths") and len(f.lengths) != f.count:
            problems.append(("fiber.lengths", list(f.lengths), f"gives {len(f.lengths)} lengths for fiber.count = {f.count}; "
                             "allowed: one length per fiber, or an empty list"))
        problems += self._size_problems(valid)
        if not problems and not skip:  # the estimate reads every field: only for a scene valid so far
            problems += self._work_problems()
        if not valid("time.dt", "fiber.K", "fiber.E", "fiber.enabled", "time.allow_unstable_dt", "time.fiber_scheme",
                     "time.adaptive_levels"):
            return problems
        limit = self.fiber_dt_limit()
        # an adaptive step needs a stable step on its ladder, the smallest: the stretch control
        # undoes the growing steps above it (docs/time.md)
        smallest = self.time.dt / 2 ** (self.time.adaptive_levels - 1) if self.time.adaptive else self.time.dt
        if smallest >= limit and not self.time.allow_unstable_dt:
            scheme = self.time.fiber_scheme
            c_k, c_e = _engine.FIBER_DT_CONSTANTS[scheme]
            hint = " or time.fiber_scheme = \"implicit\"" if scheme == "explicit" else ""
            what = (f"gives a smallest adaptive step dt/2^{self.time.adaptive_levels - 1} = {smallest:.4g}, "
                    if self.time.adaptive else "")
            more = ", raise time.adaptive_levels" if self.time.adaptive else ""
            problems.append(("time.dt", self.time.dt,
                             f"{what}beyond the {scheme} fiber stability limit {limit:.4g} "
                             f"(min of {c_k:g} h²/K and {c_e:g} h⁴/E at h = {self.domain.h:.4g}); "
                             f"lower dt{hint}{more}, or set time.allow_unstable_dt = true"))
        return problems

    def validate(self) -> "Scene":
        """Raise SceneError if any field is invalid; return self."""
        problems = self._range_problems()
        if problems:
            raise SceneError(problems)
        return self


def builtin_names() -> list[str]:
    """Names of the scenes shipped in the package."""
    folder = resources.files("activefiber").joinpath("scenes")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def _read_source(source) -> tuple[str, str | None]:
    if isinstance(source, Path) or (isinstance(source, str) and "\n" not in source and source.endswith(".toml")):
        path = Path(source)
        try:
            return path.read_text(), path.stem
        except OSError as e:
            raise SceneError([("scene", str(path), f"cannot be read: {e.strerror}")]) from None
        except UnicodeDecodeError:
            raise SceneError([("scene", str(path), "is not a text file (not UTF-8); allowed: a TOML scene file")]) from None
    return str(source), None


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")
