"""The paper's figure set from run files, and a movie of the conformation.

``make_figures(paths, outdir)`` draws, for the runs given (each one PNG plus the numbers behind it
in an ``.npz`` of the same name):

per run
    ``<run>_conformation``          fiber snapshots in 3-D (first, middle, last frame);
    ``<run>_displacement``          displacement map on the mid-plane and C(r) for several Δt
                                    (fiber runs: the fiber points; tracer runs: the tracers);
    ``<run>_fiber_order_section``   s_f on the mid-plane with the director (fiber runs);
    ``<run>_suspension_section``    s on the mid-plane with the director (runs storing Q);
across runs (one curve per run, labelled by its β)
    ``fiber_order``                 s_f(t);
    ``suspension_order``            s(t);
    ``persistence_length``          ℓ_p(t);
    ``fiber_extent``                the fiber's mean distance from the centre, mean |X|(t);
    ``correlation_fiber_tracers``   C(r) of every run at its longest lag (fiber and tracers).

The numbers are those of ``activefiber.runs``. Figures are drawn on matplotlib's Agg canvas
(no display needed). ``write_movie`` encodes :func:`conformation_image` frames with the optional
``imageio-ffmpeg`` package (``pip install activefiber[movie]``).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from . import runs

DPI = 100


@dataclass
class Report:
    """What ``make_figures`` wrote and what it skipped (figure, run, reason)."""

    written: list[Path] = field(default_factory=list)
    skipped: list[tuple[str, str, str]] = field(default_factory=list)


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, numbers: dict, outdir: Path, name: str, report: Report) -> None:
    png, npz = outdir / f"{name}.png", outdir / f"{name}.npz"
    fig.savefig(png, dpi=DPI)
    np.savez(npz, **numbers)
    report.written += [png, npz]


def _label(run) -> str:
    return f"β = {runs.beta(run):g} ({run.path.stem})"


def _circle(ax, radius: float) -> None:
    phi = np.linspace(0, 2 * np.pi, 200)
    ax.plot(radius * np.cos(phi), radius * np.sin(phi), color="0.5", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlim(-1.05 * radius, 1.05 * radius)
    ax.set_ylim(-1.05 * radius, 1.05 * radius)


# ------------------------------------------------------------------------------- conformation


def _draw_conformation(ax, X, radius: float, title: str, offsets=None) -> None:
    """One fiber coloured by arclength; several (``offsets``) each in its own colour."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    o = [0, len(X)] if offsets is None else list(offsets)
    seg = np.concatenate([np.stack([X[a:b - 1], X[a + 1:b]], axis=1) for a, b in zip(o[:-1], o[1:])])
    if len(o) == 2:
        lines = Line3DCollection(seg, cmap="viridis", linewidths=0.8)
        lines.set_array(np.linspace(0.0, 1.0, len(seg)))
    else:
        lines = Line3DCollection(seg, cmap="tab10", linewidths=0.8)
        lines.set_array(np.repeat(np.arange(len(o) - 1) % 10, np.diff(o) - 1).astype(float))
        lines.set_clim(0, 9)
    ax.add_collection3d(lines)
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 25), np.linspace(0, np.pi, 13))
    ax.plot_wireframe(radius * np.cos(u) * np.sin(v), radius * np.sin(u) * np.sin(v),
                      radius * np.cos(v), color="0.8", linewidth=0.3)
    for set_lim in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        set_lim(-radius, radius)
    ax.set_box_aspect((1, 1, 1), zoom=1.3)
    ax.set_axis_off()
    ax.set_title(title, fontsize=9)


def conformation_image(X, radius: float = 1.0, title: str = "", size: int = 480, offsets=None) -> np.ndarray:
    """One movie frame: the fiber ``X`` (N, 3) in 3-D inside the sphere, coloured by arclength
    (several fibers, ``offsets`` as ``Run.fiber_offsets``: one colour each).

    Returns
    -------
    ndarray, shape (size, size, 3), uint8
        RGB pixels (``size`` a multiple of 16 suits video encoders).
    """
    fig = _figure(size / DPI, size / DPI)
    ax = fig.add_axes((0, 0, 1, 0.95), projection="3d")
    _draw_conformation(ax, np.asarray(X, float), radius, title, offsets)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def conformation(run, outdir: Path, report: Report) -> None:
    """Draw the fiber of ``run`` (an open :class:`~activefiber.output.Run`) at its first, middle
    and last frames into ``outdir`` (PNG and ``.npz`` of the points [R]), noted in ``report``."""
    x = run.fiber
    idx = sorted({0, len(x) // 2, len(x) - 1})
    fig = _figure(3.0 * len(idx), 3.2)
    for k, i in enumerate(idx):
        ax = fig.add_axes((k / len(idx), 0.0, 1.0 / len(idx), 0.88), projection="3d")
        _draw_conformation(ax, x[i], runs.sphere_radius(run), f"t = {run.times[i]:.3g}", run.fiber_offsets)
    fig.suptitle(f"conformation, {_label(run)}", fontsize=10)
    _save(fig, {"frames": np.array(idx), "t": run.times[idx], "X": x[idx], "offsets": run.fiber_offsets}, outdir,
          f"{run.path.stem}_conformation", report)


# ------------------------------------------------------------------------------ displacement


def displacement_map(run, which: str, lag: int, origin: int = 0, half_width: float = 0.15) -> dict:
    """Points within ``half_width`` of the mid-plane z = 0 at frame ``origin`` and their
    displacements to frame ``origin + lag``: ``points`` (P, 3), ``d`` (P, 3)."""
    x = runs._frames(run, which)
    from .analysis import near_plane

    keep = near_plane(x[origin], 2, 0.0, half_width)
    return {"points": x[origin][keep], "d": x[origin + lag][keep] - x[origin][keep]}


def displacement(run, which: str, outdir: Path, report: Report) -> dict:
    """Draw the displacement map near z = 0 and the correlation ``C(r)`` of ``which``
    (``"fiber"`` or ``"tracers"``) over the run's longest lag into ``outdir`` (PNG and
    ``.npz``), noted in ``report``; returns the correlation (``runs.displacement_correlation``)."""
    corr = runs.displacement_correlation(run, which=which)
    lag = int(corr["lags"][-1])
    dmap = displacement_map(run, which, lag)
    fig = _figure(9.0, 4.0)
    ax = fig.add_subplot(1, 2, 1)
    p, d = dmap["points"], dmap["d"]
    mag = np.linalg.norm(d, axis=1)
    gain = 0.15 * runs.sphere_radius(run) / max(float(mag.max(initial=0.0)), 1e-300)
    q = ax.quiver(p[:, 0], p[:, 1], d[:, 0], d[:, 1], mag, cmap="magma", angles="xy",
                  scale_units="xy", scale=1.0 / gain, width=0.004)
    fig.colorbar(q, ax=ax, label="|d|")
    _circle(ax, runs.sphere_radius(run))
    ax.set_title(f"{which} displacement, |z| < 0.15, Δt = {corr['dt'][-1]:.3g} "
                 f"(arrows ×{gain:.3g})", fontsize=9)
    ax = fig.add_subplot(1, 2, 2)
    for c, dt in zip(corr["C"], corr["dt"]):
        ax.plot(corr["r"], c, label=f"Δt = {dt:.3g}")
    ax.axhline(0, color="0.6", lw=0.6)
    ax.set_xlabel("r")
    ax.set_ylabel("C(r)")
    ax.legend(fontsize=8)
    ax.set_title(f"C(r), {which}, {_label(run)}", fontsize=9)
    fig.tight_layout()
    _save(fig, {**corr, "map_points": p, "map_d": d, "map_lag": lag}, outdir,
          f"{run.path.stem}_displacement", report)
    return corr


# ------------------------------------------------------------------------------ order sections


def _section(fig, ax, u, v, s, director, radius, label):
    im = ax.pcolormesh(u, v, s.T, cmap="viridis", vmin=0.0, vmax=max(1e-3, float(np.nanmax(s))),
                       shading="nearest")
    fig.colorbar(im, ax=ax, label=label)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    ok = np.isfinite(s)
    ax.quiver(uu[ok], vv[ok], director[..., 0][ok], director[..., 1][ok], headaxislength=0,
              headlength=0, pivot="mid", color="w", width=0.003)
    _circle(ax, radius)


_SECTIONS = {"fiber": (runs.fiber_order_section, "s_f", "fiber order", "fiber_order_section"),
             "suspension": (runs.suspension_order_section, "s", "suspension order", "suspension_section")}


def order_section(run, kind: str, outdir: Path, report: Report) -> None:
    """The mid-plane order (``kind`` "fiber" or "suspension") with its director, last frame."""
    compute, key, what, name = _SECTIONS[kind]
    sec = compute(run)
    fig = _figure(5.0, 4.2)
    ax = fig.add_subplot(1, 1, 1)
    _section(fig, ax, sec["u"], sec["v"], sec[key], sec["director"], runs.sphere_radius(run), key)
    ax.set_title(f"{what}, z = 0, t = {sec['time']:.3g}, {_label(run)}", fontsize=9)
    _save(fig, sec, outdir, f"{run.path.stem}_{name}", report)


# ------------------------------------------------------------------------------ time series


def _series(items, key: str, ylabel: str, title: str, outdir: Path, name: str, report: Report,
            log: bool = False) -> None:
    """One curve per (run, series dict) in ``items``, sorted by β; a run with several fibers
    adds a thin curve per fiber (``<key>_per_fiber``) in its colour."""
    items = sorted(items, key=lambda it: runs.beta(it[0]))
    fig = _figure(5.5, 3.8)
    ax = fig.add_subplot(1, 1, 1)
    numbers = {"beta": np.array([runs.beta(r) for r, _ in items]),
               "runs": np.array([r.path.stem for r, _ in items])}
    for k, (run, res) in enumerate(items):
        (line,) = ax.plot(res["t"], res[key], label=_label(run))
        numbers[f"t_{k}"], numbers[f"{key}_{k}"] = res["t"], res[key]
        per_fiber = res.get(f"{key}_per_fiber")
        if per_fiber is not None and per_fiber.shape[1] > 1:
            ax.plot(res["t"], per_fiber, color=line.get_color(), lw=0.5, alpha=0.6)
            numbers[f"{key}_per_fiber_{k}"] = per_fiber
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("t")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, numbers, outdir, name, report)


def correlation_compare(items, outdir: Path, report: Report) -> None:
    """Draw the last-lag ``C(r)`` of several runs on one axis into ``outdir``; ``items`` holds
    ``(run, which, correlation)`` triples as :func:`displacement` returns them."""
    fig = _figure(5.5, 3.8)
    ax = fig.add_subplot(1, 1, 1)
    numbers = {"runs": np.array([r.path.stem for r, _, _ in items]),
               "which": np.array([w for _, w, _ in items])}
    for k, (run, which, corr) in enumerate(items):
        ax.plot(corr["r"], corr["C"][-1], label=f"{which}, Δt = {corr['dt'][-1]:.3g}, {_label(run)}")
        numbers[f"r_{k}"], numbers[f"C_{k}"], numbers[f"dt_{k}"] = corr["r"], corr["C"][-1], corr["dt"][-1]
    ax.axhline(0, color="0.6", lw=0.6)
    ax.set_xlabel("r")
    ax.set_ylabel("C(r)")
    ax.set_title("displacement correlation at the longest lag", fontsize=10)
    ax.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, numbers, outdir, "correlation_fiber_tracers", report)


# ------------------------------------------------------------------------------ the set


def make_figures(paths, outdir) -> Report:
    """Draw every figure the run files support into ``outdir``; see the module docstring.

    Returns
    -------
    Report
        ``written`` files and ``skipped`` (figure, run, reason) entries.
    """
    from .output import open_run

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    report = Report()
    opened = [open_run(p) for p in paths]
    try:
        order, spread, persistence, extent, corrs = [], [], [], [], []
        for run in opened:
            name = run.path.stem
            if run.frames == 0:
                report.skipped.append(("all", name, "no complete frame"))
                continue
            has_fiber = run.fiber is not None
            if has_fiber:
                conformation(run, outdir, report)
                order_section(run, "fiber", outdir, report)
                order.append((run, runs.fiber_order(run)))
                persistence.append((run, runs.persistence_length(run)))
                extent.append((run, runs.fiber_extent(run)))
            else:
                for fig in ("conformation", "fiber_order_section", "fiber_order", "persistence_length",
                            "fiber_extent"):
                    report.skipped.append((fig, name, "no fiber in the run"))
            which = "fiber" if has_fiber else "tracers" if run.tracers is not None else None
            if which is None:
                report.skipped.append(("displacement", name, "neither fiber nor tracers"))
            elif run.frames < 2:
                report.skipped.append(("displacement", name, "fewer than two frames"))
            else:
                corrs.append((run, which, displacement(run, which, outdir, report)))
            if run.field("Q_mid") is not None or run.field("Q") is not None:
                order_section(run, "suspension", outdir, report)
            else:
                report.skipped.append(("suspension_section", name, "no Q field stored"))
            try:
                spread.append((run, runs.suspension_order(run)))
            except ValueError:
                report.skipped.append(("suspension_order", name, "no suspension order stored"))
        if order:
            _series(order, "s_f", "s_f", "fiber nematic order (balls of radius 0.2)", outdir,
                    "fiber_order", report)
            _series(persistence, "ell_p", "ℓ_p", "persistence length", outdir,
                    "persistence_length", report, log=True)
            _series(extent, "mean_radius", "mean |X|", "fiber: mean distance from the centre", outdir,
                    "fiber_extent", report)
        if spread:
            _series(spread, "s", "s", "suspension order (mean inside the sphere)", outdir,
                    "suspension_order", report)
        if corrs:
            correlation_compare(corrs, outdir, report)
    finally:
        for run in opened:
            run.close()
    return report


# ------------------------------------------------------------------------------ movie


def _progress(done: int, total: int, stream) -> None:
    frac = done / max(total, 1)
    stream.write(f"\r[{'#' * int(30 * frac):<30}] {done}/{total} frames")
    if done == total:
        stream.write("\n")
    stream.flush()


def write_movie(path, out=None, fps: int = 15, size: int = 480, progress: bool = True,
                stream=sys.stderr) -> Path:
    """Encode the fiber conformation of every frame of a run file as an H.264 MP4.

    Parameters
    ----------
    path : path-like
        A run file with a fiber.
    out : path-like, optional
        Output file (default: the run file with suffix ``.mp4``).
    fps : int
        Frames per second.
    size : int
        Frame side in pixels (a multiple of 16).
    progress : bool
        Show a progress bar on ``stream``.

    Raises
    ------
    ModuleNotFoundError
        Without the optional ``imageio-ffmpeg`` package.
    """
    try:
        import imageio_ffmpeg
    except ModuleNotFoundError as e:
        raise ModuleNotFoundError("activefiber movie needs the optional package imageio-ffmpeg: "
                                  "pip install 'activefiber[movie]' (or pip install imageio-ffmpeg)") from e
    if size % 16:
        raise ValueError(f"size = {size}; expected a multiple of 16 pixels")
    from .output import open_run

    path = Path(path)
    out = Path(out) if out else path.with_suffix(".mp4")
    with open_run(path) as run:
        x = run.fiber
        if x is None or len(x) == 0:
            raise ValueError(f"{path}: the run has no fiber frames to draw")
        radius, times, beta, offsets = runs.sphere_radius(run), run.times, runs.beta(run), run.fiber_offsets
        writer = imageio_ffmpeg.write_frames(str(out), (size, size), fps=fps, macro_block_size=16)
        writer.send(None)
        try:
            for i in range(len(x)):
                img = conformation_image(x[i], radius, f"β = {beta:g}, t = {times[i]:.3g}", size, offsets)
                writer.send(np.ascontiguousarray(img).tobytes())
                if progress:
                    _progress(i + 1, len(x), stream)
        finally:
            writer.close()
    return out
