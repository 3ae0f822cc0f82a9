"""The driver: from a validated scene to a run file, one Rust call per chunk of steps.

:class:`Simulation` builds the initial state (perturbed isotropic Q, relaxed random fiber,
uniform tracers), the engine's stepper (which forms or loads the sphere's matrices) and the run
file, then advances in chunks between events of its handlers. Handlers act on a cadence in steps,
as Dedalus' file handlers do: the frame writer, the checkpoint and the progress display are three
handlers of one mechanism (:class:`Handler`).
"""

from __future__ import annotations

import math
import sys
import warnings
from abc import ABC, abstractmethod
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__, _engine, analysis
from .errors import ActiveFiberError, NumericalError
from .output import NoCheckpointError, RunWriteError, RunWriter, prepare_path, split_carried
from .scene import Scene
from .tensors import DIAGONAL, SYM_NAMES

#: The engine's per-frame diagnostics by group (``_engine.DIAGNOSTICS``: ``always``, ``fiber``,
#: ``suspension``, ``constraint`` with σ_b ≠ 0, ``adaptive`` with ``time.adaptive``), and the
#: driver's own wall time per step.
DIAGNOSTIC_GROUPS = {group: tuple(names) for group, names in _engine.DIAGNOSTICS.items()}
DIAGNOSTICS_WALL = ("seconds_per_step",)
PHASES = ("transforms", "closure", "spreading", "constrained", "fiber", "pointwise")


def default_cache_dir() -> Path:
    """``$ACTIVEFIBER_CACHE``, else ``$XDG_CACHE_HOME/activefiber``, else ``~/.cache/activefiber``."""
    import os

    if os.environ.get("ACTIVEFIBER_CACHE"):
        return Path(os.environ["ACTIVEFIBER_CACHE"])
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return base / "activefiber"


def isotropic_q(n: int, amplitude: float, seed: int, grid) -> np.ndarray:
    """``I/3`` plus a smooth random traceless symmetric perturbation of max amplitude
    ``amplitude``: white noise smoothed over about two cells by a screened Poisson solve."""
    q = np.zeros((6, n, n, n))
    q[list(DIAGONAL)] = 1.0 / 3.0
    if amplitude == 0:
        return q
    rng = np.random.default_rng(seed)
    noise = grid.solve_helmholtz(np.ascontiguousarray(rng.standard_normal((6, n, n, n))), (2 * grid.h) ** 2)
    trace = noise[list(DIAGONAL)].sum(axis=0) / 3.0
    for c in DIAGONAL:
        noise[c] -= trace
    noise *= amplitude / np.abs(noise).max()
    return np.ascontiguousarray(q + noise)


def midplane(field: np.ndarray) -> np.ndarray:
    """The z = 0 cross section of centre fields ``(c, n, n, n)``: mean of the two middle layers."""
    n = field.shape[-1]
    return 0.5 * (field[..., n // 2 - 1] + field[..., n // 2])


def face_to_centre(u: np.ndarray) -> np.ndarray:
    """Face velocities ``(3, n, n, n)`` averaged to the cell centres."""
    return np.stack([0.5 * (u[d] + np.roll(u[d], -1, axis=d)) for d in range(3)])


# ---- handlers -------------------------------------------------------------------------------
@dataclass
class Handler(ABC):
    """Acts every ``every`` steps (and at the end when ``at_end``)."""

    every: int
    at_end: bool = True

    def due(self, step: int, last: int) -> bool:
        """Whether the handler acts after step ``step`` of a run of ``last`` steps: every
        ``every`` steps, and at the last one if ``at_end``."""
        return step % self.every == 0 or (self.at_end and step == last)

    @abstractmethod
    def __call__(self, sim: "Simulation") -> None:
        """Act on the simulation's current state."""


@dataclass
class FrameWriter(Handler):
    """Appends one frame (positions, fields, diagnostics, timings)."""

    def __call__(self, sim):
        sim.write_frame()


@dataclass
class Checkpointer(Handler):
    """Writes the exact state into the run file's checkpoint slots."""

    def __call__(self, sim):
        sim.write_checkpoint()


@dataclass
class Progress(Handler):
    """Progress every ``every`` steps: a live ``tqdm`` bar on a terminal (steps, rate, time
    left, the current t, the fiber's largest stretch and an adaptive run's current step), one
    plain line per call otherwise
    (a log file, a pipe)."""

    stream: object = field(default=sys.stderr)
    _t0: float = field(default=0.0)
    _s0: int = field(default=0)
    _bar: object = field(default=None)

    def _status(self, sim) -> dict:
        out = {"t": f"{sim.time:.4g}"}
        if sim.last_diagnostics.get("stretch_max") is not None:
            out["max stretch"] = f"{sim.last_diagnostics['stretch_max']:.4f}"
        if sim.last_diagnostics.get("dt") is not None:
            out["dt"] = f"{sim.last_diagnostics['dt']:.3g}"
        return out

    def __call__(self, sim):
        if getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            if self._bar is None:
                self._bar = tqdm(total=sim.total_steps, initial=sim.step, unit="step", file=self.stream,
                                 dynamic_ncols=True, smoothing=0.1)
            self._bar.update(sim.step - self._bar.n)
            self._bar.set_postfix(self._status(sim), refresh=True)
            if sim.step >= sim.total_steps:
                self.close()
            return
        now = _time.perf_counter()
        if not self._t0:
            self._t0, self._s0 = now, sim.step
            return
        rate = (sim.step - self._s0) / max(now - self._t0, 1e-9)
        left = (sim.total_steps - sim.step) / rate if rate > 0 else math.inf
        status = "  ".join(f"{k} = {v}" for k, v in self._status(sim).items())
        self.stream.write(f"step {sim.step}/{sim.total_steps}  {status}  {rate:.3g} steps/s  "
                          f"remaining {_fmt_seconds(left)}\n")
        self.stream.flush()

    def close(self):
        """Close the terminal bar, if one is shown."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _fmt_seconds(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(s)
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class _deferred_interrupt:
    """Ctrl-C during a run sets a flag instead of raising wherever Python happens to be (inside
    an HDF5 write, say); the run loop checks it between chunks of steps."""

    def __enter__(self):
        import signal
        import threading

        self._flag = False
        self._old = None
        if threading.current_thread() is threading.main_thread():
            def handler(signum, frame):
                if self._flag:  # a second Ctrl-C: give up waiting
                    raise KeyboardInterrupt
                self._flag = True

            self._old = signal.signal(signal.SIGINT, handler)
        return lambda: self._flag

    def __exit__(self, *exc):
        if self._old is not None:
            import signal

            signal.signal(signal.SIGINT, self._old)
        return False


# ---- the simulation -------------------------------------------------------------------------
class Simulation:
    """Run a scene.

    Parameters
    ----------
    scene : Scene, str or path-like
        A scene, or what :meth:`Scene.load` takes: a built-in scene's name (``"quickstart"``)
        or a TOML file; anything else is a TypeError.
    output : path-like, optional
        Run file; default ``scene.output.path``.
    resume, overwrite : bool
        Continue an existing run from its newest checkpoint, or replace it. Without either, an
        existing output is an error.
    cache_dir : path-like, optional
        Where the sphere's factors are cached (default :func:`default_cache_dir`); ``False``
        disables the cache.
    progress : bool
        Show progress on stderr.
    """

    def __init__(self, scene: Scene, output=None, resume: bool = False, overwrite: bool = False,
                 cache_dir=None, progress: bool = False):
        if isinstance(scene, (str, Path)):
            scene = Scene.load(scene)
        elif not isinstance(scene, Scene):
            raise TypeError(f"scene = {scene!r:.80}: expected an activefiber.Scene, a built-in scene's name "
                            "or a TOML file path")
        self.scene = scene.validate()
        self.path = Path(output or scene.output.path)
        prepare_path(self.path, resume=resume, overwrite=overwrite)
        self.resume = resume
        self.cache_dir = None if cache_dir is False else Path(cache_dir or default_cache_dir())
        self.total_steps = scene.time.total_steps()
        out = scene.output
        self.handlers: list[Handler] = [FrameWriter(out.every), Checkpointer(out.checkpoint_every)]
        if progress:
            self.handlers.append(Progress(out.every))
        self.stepper = None
        self.writer = None
        self.last_diagnostics: dict = {}
        self._last_wall = None

    # ---- building ---------------------------------------------------------------------------
    def _initial_state(self):
        from .grid import PeriodicGrid

        s, d = self.scene, self.scene.domain
        grid = PeriodicGrid(d.n, d.length)
        q0 = isotropic_q(d.n, s.suspension.perturbation, s.suspension.seed, grid) if s.suspension.enabled else None
        fiber = None
        self.fiber_offsets = None
        radius = s.walk_radius()
        if s.fiber.enabled:
            from . import fiber as fib
            ds = s.fiber.ds_over_h * d.h
            params = fib.FiberParams(E=s.fiber.E, K=s.fiber.K, beta=s.suspension.beta, ds=ds)
            segments = [n - 1 for n in s.fiber_point_counts()]
            fiber, self.fiber_offsets = fib.random_conformations(segments, ds, radius, s.fiber.seed)
            if s.fiber.relax_steps > 0:
                fiber, _ = fib.relax(fiber, params, radius, offsets=self.fiber_offsets,
                                     max_steps=s.fiber.relax_steps)
            self.fiber_params = params
        tracers = None
        if s.tracers.count:
            rng = np.random.default_rng(s.tracers.seed)
            pts = rng.uniform(-1, 1, size=(4 * s.tracers.count + 64, 3))
            pts = pts[np.einsum("ij,ij->i", pts, pts) < 1][: s.tracers.count] * radius
            tracers = np.ascontiguousarray(pts)
        return q0, fiber, tracers

    def _layout(self, q0, fiber, tracers) -> dict:
        n = self.scene.domain.n
        fields = {}
        kind = self.scene.output.fields
        if kind == "full":
            fields = {"u": (3, n, n, n)} | ({"Q": (6, n, n, n)} if q0 is not None else {})
        elif kind == "midplane":
            fields = {"u_mid": (3, n, n)} | ({"Q_mid": (6, n, n)} if q0 is not None else {})
        groups = {"always": True, "fiber": fiber is not None, "suspension": q0 is not None,
                  "constraint": q0 is not None and self.scene.suspension.sigma_b != 0,
                  "adaptive": self.scene.time.adaptive}
        diags = [name for group, names in DIAGNOSTIC_GROUPS.items() if groups[group] for name in names] \
            + list(DIAGNOSTICS_WALL)
        state = {}
        if q0 is not None:
            state["q"] = (q0.shape, "f8")
        if fiber is not None:
            state["fiber"] = (fiber.shape, "f8")
        if tracers is not None:
            state["tracers"] = (tracers.shape, "f8")
        from .xdmf import node_coordinates

        d = self.scene.domain
        geometry = {} if kind == "none" else dict([node_coordinates(d, kind)])
        centres = -d.length / 2 + (np.arange(n) + 0.5) * d.h
        coords = {"component": ["x", "y", "z"]}
        dims = {}
        static = {}
        if fields:
            coords |= {"x": centres, "y": centres, "sym": list(SYM_NAMES)}
            space = ("x", "y", "z") if kind == "full" else ("x", "y")
            if kind == "full":
                coords["z"] = centres
            dims |= {f"fields/{name}": (("sym",) if name.startswith("Q") else ("component",)) + space for name in fields}
        if fiber is not None:
            coords["point"] = np.arange(fiber.shape[0])
            dims["fiber/X"] = ("point", "component")
            static["fiber_offsets"] = np.asarray(self.fiber_offsets, dtype=np.int64)
        if tracers is not None:
            coords["tracer"] = np.arange(tracers.shape[0])
            dims["tracers/X"] = ("tracer", "component")
        return {"fiber": 0 if fiber is None else fiber.shape[0], "tracers": 0 if tracers is None else tracers.shape[0],
                "fields": fields, "diagnostics": diags, "timings": list(PHASES), "state": state,
                "geometry": geometry, "coords": coords, "dims": dims, "static": static}

    def build(self) -> "Simulation":
        """Initial state, stepper (sphere matrices formed or loaded) and run file."""
        from . import _engine
        from .closure import engine_closure

        q0, fiber, tracers = self._initial_state()
        layout = self._layout(q0, fiber, tracers)
        try:
            self.writer = RunWriter(self.path, layout, self.scene.to_toml(), __version__, resume=self.resume)
        except NoCheckpointError:
            # killed before its first checkpoint (the sphere's matrices are formed before it):
            # nothing to continue from, so the run starts over in the same file
            warnings.warn(f"{self.path} holds no checkpoint yet: the run starts from the beginning", stacklevel=2)
            self.resume = False
            self.path.unlink()
            self.writer = RunWriter(self.path, layout, self.scene.to_toml(), __version__)
        closure = engine_closure() if q0 is not None else None
        try:
            self.stepper = _engine.Stepper(self.scene, q0, fiber, tracers, closure,
                                           cache_dir=str(self.cache_dir) if self.cache_dir else None,
                                           fiber_offsets=None if fiber is None else list(map(int, self.fiber_offsets)))
            for operator, info in self.stepper.info.items():
                if isinstance(info, dict) and info.get("cache_note"):
                    note = info["cache_note"]
                    if not info.get("from_cache"):  # formed here: kept in memory whatever the cache did
                        note += "; this run goes on with the factor in memory (the next run forms it again)"
                    warnings.warn(f"sphere {operator} factor: {note}", stacklevel=2)
            if self.resume:
                ck = self.writer.checkpoint
                st = ck["state"]
                carried = st.get("carried")
                if isinstance(carried, np.ndarray):  # a checkpoint from before the pieces were named
                    carried = split_carried(carried, self.stepper.carried()) if carried.size else None
                self.stepper.set_state(ck["step"], ck["time"], st.get("q"), st.get("fiber"), st.get("tracers"), carried)
        except BaseException:
            self.writer.close()
            raise
        self.inside = self.stepper.inside()
        if not self.resume:
            self.write_frame()
            self.write_checkpoint()
        self._last_wall = _time.perf_counter()
        self._last_step = self.step
        return self

    # ---- state ------------------------------------------------------------------------------
    @property
    def step(self) -> int:
        """Number of steps taken since the run began (a resumed run counts its earlier steps)."""
        return self.stepper.step

    @property
    def time(self) -> float:
        """Simulated time reached, in the scene's time unit."""
        return self.stepper.time

    def state(self) -> dict:
        """The exact state a checkpoint saves: ``q`` (6, n, n, n), ``fiber`` (N, 3) [R] and
        ``tracers`` (M, 3) [R] where present, and ``carried``, the stepper's carried state."""
        out = {}
        for name, getter in (("q", self.stepper.q), ("fiber", self.stepper.fiber), ("tracers", self.stepper.tracers)):
            v = getter()
            if v is not None:
                out[name] = v
        out["carried"] = self.stepper.carried()
        return out

    def write_frame(self):
        """Append the current state to the run file as a frame (fiber, tracers, the scene's
        stored fields, diagnostics and phase timings)."""
        st = self.stepper
        data = {}
        fiber, tracers = st.fiber(), st.tracers()
        kind = self.scene.output.fields
        q = st.q() if kind != "none" else None
        if fiber is not None:
            data["fiber/X"] = fiber
        if tracers is not None:
            data["tracers/X"] = tracers
        if kind != "none":
            u = st.velocity()
            if kind == "full":
                data["fields/u"] = u
                if q is not None:
                    data["fields/Q"] = q
            else:
                data["fields/u_mid"] = midplane(face_to_centre(u))
                if q is not None:
                    data["fields/Q_mid"] = midplane(q)
        diag = st.diagnostics()
        timings = diag.pop("timings")
        now = _time.perf_counter()
        steps = self.step - getattr(self, "_last_step", self.step)
        diag["seconds_per_step"] = (now - self._last_wall) / steps if self._last_wall and steps else math.nan
        self._last_wall, self._last_step = now, self.step
        self.last_diagnostics = diag
        names = self.writer.layout["diagnostics"]
        if set(diag) != set(names):  # a renamed or missing name must not be written as NaN
            raise ActiveFiberError(f"internal error: the engine reports the diagnostics {sorted(diag)}, the run "
                                   f"file holds {sorted(names)} (please report)")
        for name in names:
            data[f"diagnostics/{name}"] = float(diag[name])
        for name in PHASES:
            data[f"timings/{name}"] = float(timings.get(name, 0.0))
        self.writer.write_frame(self.step, self.time, data)
        self._check_stretch(diag)

    def _check_stretch(self, diag: dict) -> None:
        """Stop (after the frame is written) when a segment's stretch leaves the scene's
        ``fiber.max_stretch``: the fiber of the model is nearly inextensible (about 1% at K = 10
        in the paper; at most 8% in every paper scene run here), and a fiber stretched by tens of
        percent is a flow the step or the stiffness does not resolve."""
        limit = self.scene.fiber.max_stretch
        if not limit or "stretch_max" not in diag:
            return
        worst = max(diag["stretch_max"], -diag["stretch_min"])
        if worst > limit:
            raise NumericalError(
                f"the fiber's stretch |X_s| - 1 reached {worst:+.3g}, beyond fiber.max_stretch = {limit:g}: the flow "
                "stretches the fiber faster than its stretching modulus restores it, and the nearly inextensible "
                "fiber of the model no longer holds; raise fiber.K, lower time.dt or refine domain.n, or raise "
                "fiber.max_stretch (0: no limit) and resume", step=self.step, time=self.time, field="fiber stretch")

    def write_xdmf(self):
        """Refresh the XDMF sidecar (at checkpoints and when the file closes: rewriting it every
        frame would cost time quadratic in the number of frames)."""
        from .xdmf import write_xdmf

        lay = self.writer.layout
        try:
            write_xdmf(self.path, self.scene, self.writer.times, lay["fiber"], lay["tracers"],
                       nodes="geometry" in self.writer.f, fiber_offsets=lay["static"].get("fiber_offsets"))
        except (OSError, RuntimeError) as e:  # a full disk: the run file itself is unharmed
            raise RunWriteError(f"{self.path.with_suffix('.xdmf')} (the run's ParaView sidecar): cannot be written "
                                f"({e}); the run stops with every frame kept in {self.path}: free space, then "
                                "--resume continues the run and rewrites the sidecar") from None

    def write_checkpoint(self):
        """Save the exact state (:meth:`state`) to the run file and rewrite the XDMF sidecar."""
        self.writer.write_checkpoint(self.step, self.time, self.state())
        self.write_xdmf()

    # ---- running ----------------------------------------------------------------------------
    def run(self, until: int | None = None) -> Path:
        """Advance to the scene's end (or to step ``until``, then stop as an interrupted run
        would); returns the run file's path. The file is closed on return.

        Ctrl-C writes a checkpoint and closes the file before re-raising; a numerical blow-up
        closes the file with every good frame kept and raises :class:`NumericalError`."""
        if self.stepper is None:
            self.build()
        last = self.total_steps if until is None else min(until, self.total_steps)
        with _deferred_interrupt() as interrupted:
            try:
                for h in self.handlers:
                    if isinstance(h, Progress):
                        h(self)
                while self.step < last:
                    nxt = min([last] + [(self.step // h.every + 1) * h.every for h in self.handlers])
                    self.stepper.run(nxt - self.step)
                    for h in self.handlers:
                        if h.due(self.step, self.total_steps):
                            h(self)
                    if interrupted():
                        self.write_checkpoint()
                        raise KeyboardInterrupt
            finally:
                self.close()
        return self.path

    def close(self):
        """Close the progress display and the run file, writing its XDMF sidecar last."""
        for h in self.handlers:
            if isinstance(h, Progress):
                h.close()
        if self.writer is not None and self.writer.f.id.valid:
            try:
                if not self.writer.broken:  # after a failed write nothing more is written
                    self.write_xdmf()
            finally:
                self.writer.close()
