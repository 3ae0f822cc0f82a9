"""The run file: one HDF5 file per run, written frame by frame, readable after any crash.

Layout (format version 2, documented in ``docs/output.md``)::

    /                      attrs: format, format_version, code_version, scene (TOML text)
    /time (F,)             simulated time of each frame (format 1: /frames/time)
    /x, /y, /z, /component, /sym, /point, /tracer
                           coordinates of the other dimensions (HDF5 dimension scales)
    /frames/step (F,)      step index of each frame; written last in a frame (fill value -1)
    /fiber/X (F, N, 3)     when the scene has fibers: all their points, one fiber after the other
    /fiber_offsets (C+1,)  fiber c is points fiber_offsets[c] .. fiber_offsets[c+1] of /fiber/X
                           (absent in files written before several fibers: one fiber)
    /tracers/X (F, T, 3)   when the scene has tracers
    /fields/<name>         (F, ...) full fields or mid-plane (z = 0) cross sections
    /diagnostics/<name>    (F,) per-frame diagnostics
    /timings/<phase>       (F,) seconds spent per phase since the previous frame
    /geometry/<name>       node coordinates of the stored fields' cells, for the XDMF sidecar:
                           cell_nodes (n+1, n+1, n+1, 3) or section_nodes (n+1, n+1, 3)
    /checkpoint/slot0, slot1   two alternating copies of the exact state
    /checkpoint/meta (2, 4)    per slot: valid, step, frames written, time

The file is written in HDF5's single-writer/multiple-reader (SWMR) mode and flushed after every
frame and checkpoint, so a run killed at any moment leaves a file that :func:`open_run` reads up
to the last complete frame, and whose newest valid checkpoint a resumed run restarts from. A file
cut short (an interrupted copy, a full disk) is refused with the frames and checkpoint that
survive; :func:`recover` copies those into a new run file.
"""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np

from ._engine import CARRIED_STATE
from .tensors import SYM_NAMES

FORMAT = "activefiber-run"
FORMAT_VERSION = 2


#: The groups holding one row per frame.
SERIES_GROUPS = ("frames", "fiber", "tracers", "fields", "diagnostics", "timings")


def time_name(f: h5py.File) -> str:
    """The frame times' dataset: ``/time`` (format 2), ``/frames/time`` (format 1)."""
    return "time" if "time" in f else "frames/time"


def series_names(f: h5py.File) -> list[str]:
    """Every per-frame dataset of a run file; the checkpoint group is never opened."""
    root = ["time"] if "time" in f else []
    return root + [f"{group}/{name}" for group in SERIES_GROUPS if group in f for name in f[group]]


#: Scene fields that do not change a run's trajectory, so a resume may change them.
NOT_IDENTITY = {("output", "path"), ("fiber", "max_stretch")}


def scene_differences(stored: str, current: str) -> list[str]:
    """The fields in which two scenes (TOML text) differ, as ``"section.field: stored A, now B"``.

    A scene's identity is its content: the scene's ``name`` (a file's stem), ``output.path``
    (where the file is) and the run guard ``fiber.max_stretch`` (it stops a run, it does not
    change one) do not count, so a copied or renamed scene file resumes the same run, and a run
    stopped by the guard resumes with a looser one.
    """
    from .errors import SceneError
    from .scene import Scene

    try:
        a, b = Scene.from_toml(stored).to_dict(), Scene.from_toml(current).to_dict()
    except SceneError:
        return [] if stored == current else ["the stored scene is not readable"]
    out = []
    for section in a.keys() - {"name"}:
        for key in a[section]:
            if (section, key) in NOT_IDENTITY:
                continue
            if a[section][key] != b[section][key]:
                out.append(f"{section}.{key}: stored {a[section][key]!r}, now {b[section][key]!r}")
    return sorted(out)


class NoCheckpointError(ValueError):
    """A run file to resume holds no complete checkpoint (the run was killed before its first)."""


class RunFormatError(ValueError):
    """A file that is not an activefiber run file, or one written in a newer run-file format."""


class DamagedRunError(ValueError):
    """A run file that is shorter than HDF5's own record of its end: cut by an interrupted copy,
    a full disk or a crash of the storage. Its data cannot be trusted and it is not read."""


#: HDF5's file signature; the superblock sits at 0 or at a power of two from 512 on.
_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _end_of_file_address(path: Path) -> tuple[int, int, bool] | None:
    """(superblock offset, end-of-file address, a writer holds the file) from the HDF5
    superblock, or None if unknown."""
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        base = 0
        while base + 64 <= size:
            f.seek(base)
            head = f.read(64)
            if head[:8] == _SIGNATURE:
                break
            base = 512 if base == 0 else 2 * base
        else:
            return None
    version = head[8]
    offsets = head[13] if version < 2 else head[9]
    if offsets not in (4, 8):
        return None
    # the end-of-file address is the third address of the superblock (after the base and the
    # extension or free-space address), whose fixed fields are longer in versions 0 and 1
    start = {0: 24, 1: 28, 2: 12, 3: 12}.get(version)
    if start is None:
        return None
    at = start + 2 * offsets
    # version 3 records an open writer in its consistency flags (write access, SWMR write)
    writing = version >= 3 and bool(head[11] & 0b101)
    return base, int.from_bytes(head[at:at + offsets], "little"), writing


def check_intact(path) -> None:
    """Raise :class:`DamagedRunError` if a closed file is shorter than the end HDF5 recorded,
    saying which frames and checkpoint survive and how to recover them.

    HDF5 checks this itself, except when a file is opened for SWMR reading (as run files are, so
    that they can be read while written): a cut file then read missing rows as zeros or made the
    library search for minutes. A file a writer holds (or held when it was killed) is not
    checked: its recorded end runs ahead of the bytes on disk between flushes.
    """
    from ._salvage import survey

    path = Path(path)
    found = _end_of_file_address(path)
    if found is None:
        return
    base, end, writing = found
    size = path.stat().st_size
    if writing or size >= base + end:
        return
    survived = survey(path)
    todo = "use a complete copy, or --overwrite to start the run again"
    if survived.recoverable:
        todo = f"`activefiber recover {path} -o RECOVERED.h5` copies them into a new run file; or {todo}"
    raise DamagedRunError(f"{path}: damaged: {size} bytes on disk of the {base + end} HDF5 recorded "
                          f"(the file was cut, e.g. by an interrupted copy or a full disk); it is not read: "
                          f"{survived.describe()}. {todo[0].upper()}{todo[1:]}")


def recover(path, out, overwrite: bool = False):
    """Copy the intact frames and checkpoints of a damaged (cut) run file into a new run file.

    ``out`` then reads with :func:`open_run` and continues with ``activefiber run --resume`` if
    a checkpoint survived (otherwise a resume starts the run again). ``path`` is only read.
    Returns the survey (``intact`` frames of ``frames``, surviving ``checkpoints``); raises
    :class:`DamagedRunError` if the file's metadata is lost or nothing survives,
    :class:`OutputExistsError` if ``out`` exists and ``overwrite`` is false.
    """
    from ._salvage import recover as _recover

    return _recover(path, out, overwrite=overwrite)


def check_format(path, f: h5py.File) -> None:
    """Raise :class:`RunFormatError` unless ``f`` is a run file of a format this version reads."""
    if f.attrs.get("format") != FORMAT:
        raise RunFormatError(f"{path}: not an activefiber run file")
    version = int(f.attrs["format_version"])
    if version > FORMAT_VERSION:
        raise RunFormatError(f"{path}: written in run-file format {version} by a newer activefiber; "
                             f"this version reads formats 1 to {FORMAT_VERSION}: upgrade activefiber")


class OutputExistsError(FileExistsError):
    """The output file exists and neither resume nor overwrite was asked for."""


def _open_for_append(path: Path) -> h5py.File:
    """Open an existing run file for writing; a file left by a killed SWMR writer is first
    rewritten from a SWMR read (HDF5 refuses to reopen it for writing otherwise)."""
    if not h5py.is_hdf5(path):
        raise RunFormatError(f"{path}: not an activefiber run file (not even HDF5)")
    try:
        return h5py.File(path, "r+", libver="latest")
    except OSError:
        tmp = path.with_name(path.name + ".recovering")
        with h5py.File(path, "r", libver="latest", swmr=True) as src, h5py.File(tmp, "w", libver="latest") as dst:
            for key, value in src.attrs.items():
                dst.attrs[key] = value
            for name in src:
                src.copy(src[name], dst, name=name)
        os.replace(tmp, path)
        return h5py.File(path, "r+", libver="latest")


def read_state(slot: h5py.Group) -> dict:
    """A checkpoint slot's exact state: its arrays by name, and ``"carried"`` as a dict of the
    engine's named pieces holding values (a flat array in a file written before they were
    named; see :func:`split_carried`)."""
    state = {}
    for name, obj in slot.items():
        if isinstance(obj, h5py.Group):
            state[name] = {piece: ds[...] for piece, ds in obj.items() if ds.shape[0]}
        else:
            state[name] = obj[...]
    return state


def carried_flat(carried: dict) -> np.ndarray:
    """The named pieces one after the other in the engine's order (``CARRIED_STATE``): the
    layout of the single ``carried`` dataset of earlier files."""
    parts = [np.ravel(carried[name]) for name in CARRIED_STATE if name in carried]
    return np.concatenate(parts) if parts else np.empty(0)


def split_carried(flat: np.ndarray, like: dict) -> dict:
    """The pieces of a flat ``carried`` array (:func:`carried_flat` of the same scene), cut to
    the sizes of ``like`` (the stepper's own ``carried()``)."""
    sizes = [(name, like[name].size) for name in CARRIED_STATE if name in like]
    if flat.size != sum(n for _, n in sizes):
        raise RunFormatError(f"the checkpoint's carried state holds {flat.size} values; this scene carries "
                             f"{sum(n for _, n in sizes)} ({', '.join(f'{k}: {n}' for k, n in sizes) or 'nothing'})")
    pieces, start = {}, 0
    for name, n in sizes:
        pieces[name] = flat[start:start + n]
        start += n
    return pieces


def _write_resizable(ds: h5py.Dataset, value) -> None:
    """Write ``value`` over ``ds``, resizing a chunked dataset to its shape first."""
    if ds.maxshape[0] is None and ds.shape != np.shape(value):
        ds.resize(np.shape(value))
    ds[...] = value


class RunWriter:
    """Appends frames and checkpoints to a run file.

    Parameters
    ----------
    path : path-like
        The HDF5 file.
    layout : dict
        ``{"fiber": M+1 or 0, "tracers": T or 0, "fields": {name: shape}, "diagnostics": [names],
        "timings": [names], "state": {name: (shape, dtype)}}``: what every frame and checkpoint
        holds; optionally ``"coords": {dimension: values}`` and ``"dims": {dataset: (dimension,
        ...)}`` naming each per-frame dataset's axes after the first (``time``), attached as HDF5
        dimension scales so that netCDF tools and xarray see named dimensions.
    scene_toml : str
        The scene, stored verbatim.
    code_version : str
    resume : bool
        Reopen an existing file and continue after its newest valid checkpoint.
    """

    def __init__(self, path, layout, scene_toml: str, code_version: str, resume: bool = False):
        self.path = Path(path)
        self.layout = layout
        self.time_name = "time"
        if resume:
            check_intact(self.path)
            self.f = _open_for_append(self.path)
            self._check_compatible(scene_toml)
            self.time_name = time_name(self.f)  # a format-1 file keeps its layout
            self.checkpoint = self._latest_checkpoint()
            if self.checkpoint is None:
                self.f.close()
                raise NoCheckpointError(f"{self.path}: no complete checkpoint to resume from")
            self._truncate(self.checkpoint["frames"])
        else:
            # built under a temporary name and moved into place once in SWMR mode, so a reader
            # polling for the file never finds it locked or half-created
            self.path.parent.mkdir(parents=True, exist_ok=True)
            creating = self.path.with_name(self.path.name + ".creating")
            self.f = h5py.File(creating, "w", libver="latest")
            self._create(scene_toml, code_version)
            self.checkpoint = None
        self.f.swmr_mode = True
        if not resume:
            os.replace(creating, self.path)

    # ---- creation ---------------------------------------------------------------------------
    def _series(self, name, shape, dtype="f8", fill=np.nan):
        return self.f.create_dataset(name, shape=(0, *shape), maxshape=(None, *shape), dtype=dtype,
                                     chunks=(1 if shape else 256, *shape), fillvalue=fill)

    def _create(self, scene_toml, code_version):
        f, lay = self.f, self.layout
        f.attrs.update(format=FORMAT, format_version=FORMAT_VERSION, code_version=code_version, scene=scene_toml)
        self._series("frames/step", (), "i8", fill=-1)
        self._series("time", ())
        if lay.get("fiber"):
            self._series("fiber/X", (lay["fiber"], 3))
        if lay.get("tracers"):
            self._series("tracers/X", (lay["tracers"], 3))
        for name, shape in lay.get("fields", {}).items():
            self._series(f"fields/{name}", tuple(shape), "f4" if lay.get("single_precision_fields") else "f8")
        for name, coords in lay.get("geometry", {}).items():
            f.create_dataset(f"geometry/{name}", data=coords)
        for name, values in lay.get("static", {}).items():
            f.create_dataset(name, data=values)
        for name in lay.get("diagnostics", []):
            self._series(f"diagnostics/{name}", ())
        for name in lay.get("timings", []):
            self._series(f"timings/{name}", ())
        self._attach_dimensions()
        ck = f.create_group("checkpoint")
        for slot in ("slot0", "slot1"):
            g = ck.create_group(slot)
            for name, (shape, dtype) in lay["state"].items():
                # storage allocated now, before SWMR mode: space allocated later (at the first
                # checkpoint) lies past the end of file a concurrent reader has cached, and
                # opening the dataset then fails with "invalid dataset size"
                g.create_dataset(name, data=np.zeros(tuple(shape), dtype=dtype))
            # the engine's carried state, one dataset per named piece (its size is the engine's
            # business): chunked and resizable, which SWMR mode allows to grow
            if lay.get("carried") == "flat":  # a recovered copy of a file from before the names
                g.create_dataset("carried", shape=(0,), maxshape=(None,), chunks=(1 << 13,), dtype="f8")
                continue
            carried = g.create_group("carried")
            for name in CARRIED_STATE:
                carried.create_dataset(name, shape=(0,), maxshape=(None,), chunks=(1 << 13,), dtype="f8")
        ck.create_dataset("meta", data=np.zeros((2, 4)))
        f.flush()

    def _attach_dimensions(self):
        """HDF5 dimension scales (before SWMR mode: attaching writes attributes): ``time`` on the
        first axis of every per-frame dataset, the layout's coordinates on the others."""
        f, lay = self.f, self.layout
        time = f["time"]
        time.make_scale("time")
        scales = {}
        for dim, values in lay.get("coords", {}).items():
            values = np.asarray(values)
            data = values.astype(h5py.string_dtype()) if values.dtype.kind in "US" else values
            scales[dim] = f.create_dataset(dim, data=data)
            scales[dim].make_scale(dim)
        for name in series_names(f):
            if name == "time":
                continue
            ds = f[name]
            ds.dims[0].attach_scale(time)
            for axis, dim in enumerate(lay.get("dims", {}).get(name, ()), start=1):
                ds.dims[axis].attach_scale(scales[dim])

    def _check_compatible(self, scene_toml):
        check_format(self.path, self.f)
        differ = scene_differences(self.f.attrs.get("scene", ""), scene_toml)
        if differ:
            raise ValueError(f"{self.path}: was written for a different scene ({'; '.join(differ)}); "
                             "use --overwrite to start over")

    # ---- frames -----------------------------------------------------------------------------
    @property
    def frames(self) -> int:
        """Number of frames written so far."""
        return int(self.f["frames/step"].shape[0])

    @property
    def times(self) -> np.ndarray:
        """Times of the frames written so far."""
        return self.f[self.time_name][...]

    def _append(self, name, value):
        ds = self.f[name]
        i = ds.shape[0]
        ds.resize(i + 1, axis=0)
        ds[i] = value

    def write_frame(self, step: int, time: float, data: dict) -> None:
        """Append one frame; ``data`` maps dataset names (e.g. ``"fiber/X"``) to values.
        ``frames/step`` is written last so a partly written frame is never counted."""
        for name, value in data.items():
            self._append(name, value)
        self._append(self.time_name, time)
        self._append("frames/step", step)
        self.f.flush()

    def _truncate(self, frames: int):
        for name in series_names(self.f):
            if self.f[name].shape[0] > frames:
                self.f[name].resize(frames, axis=0)

    # ---- checkpoints ------------------------------------------------------------------------
    def _latest_checkpoint(self):
        meta = self.f["checkpoint/meta"][...]
        valid = [i for i in range(2) if meta[i, 0] == 1]
        if not valid:
            return None
        slot = max(valid, key=lambda i: meta[i, 1])
        g = self.f[f"checkpoint/slot{slot}"]
        return {"step": int(meta[slot, 1]), "frames": int(meta[slot, 2]), "time": float(meta[slot, 3]),
                "state": read_state(g)}

    def write_checkpoint(self, step: int, time: float, state: dict) -> None:
        """Write the exact state into the older slot; the slot is marked invalid while it is written."""
        meta = self.f["checkpoint/meta"]
        m = meta[...]
        invalid = [i for i in range(2) if m[i, 0] != 1]
        slot = invalid[0] if invalid else int(np.argmin(m[:, 1]))
        meta[slot] = (0, 0, 0, 0)
        self.f.flush()
        g = self.f[f"checkpoint/slot{slot}"]
        for name, value in state.items():
            if name not in g:  # "carried" in a file written before it existed
                continue
            if name == "carried" and isinstance(g[name], h5py.Group):
                for piece, ds in g[name].items():
                    _write_resizable(ds, value.get(piece, np.empty(0)))
                continue
            if name == "carried" and isinstance(value, dict):  # a file from before the names
                value = carried_flat(value)
            _write_resizable(g[name], value)
        self.f.flush()
        meta[slot] = (1, step, self.frames, time)
        self.f.flush()

    def close(self):
        """Close the file if it is still open."""
        if self.f.id.valid:
            self.f.close()


class Run:
    """A run file opened for reading (see :func:`open_run`).

    Attributes: ``scene`` (:class:`~activefiber.Scene`), ``times`` (F,), ``steps`` (F,),
    ``fiber`` (F, M+1, 3) or None, ``tracers`` (F, T, 3) or None; ``field(name)``,
    ``diagnostic(name)`` and ``timing(name)`` read one series; arrays cover complete frames only.
    """

    def __init__(self, path):
        self.path = Path(path)
        if not h5py.is_hdf5(self.path):
            raise RunFormatError(f"{self.path}: not an activefiber run file (not even HDF5)")
        check_intact(self.path)
        self.f = h5py.File(self.path, "r", libver="latest", swmr=True)
        try:
            check_format(self.path, self.f)
        except RunFormatError:
            self.f.close()
            raise
        self.format_version = int(self.f.attrs["format_version"])
        steps = self.f["frames/step"][...]
        complete = np.flatnonzero(steps >= 0)
        self.frames = int(complete[-1] + 1) if complete.size else 0
        # a frame counts only if every series has its row
        for name in series_names(self.f):
            self.frames = min(self.frames, self.f[name].shape[0])
        self.steps = steps[: self.frames]
        self.times = self.f[time_name(self.f)][: self.frames]

    @property
    def scene(self):
        """The run's :class:`~activefiber.scene.Scene`, as stored in the file (its TOML text)."""
        from .scene import Scene

        return Scene.from_toml(self.f.attrs["scene"])

    @property
    def code_version(self) -> str:
        """Version of activefiber that wrote the file."""
        return str(self.f.attrs["code_version"])

    def _read(self, name):
        return self.f[name][: self.frames] if name in self.f else None

    @property
    def fiber(self):
        """The fiber points of every complete frame, ``(frames, N, 3)`` float64 [R] (all
        fibers' points in one array, split by :attr:`fiber_offsets`), or None without a fiber."""
        return self._read("fiber/X")

    @property
    def fiber_offsets(self):
        """Where each fiber starts in :attr:`fiber`'s points, ``[0, …, N]`` (int64, C + 1
        values; one fiber in files without ``/fiber_offsets``), or None without a fiber."""
        if "fiber/X" not in self.f:
            return None
        if "fiber_offsets" in self.f:
            return self.f["fiber_offsets"][...]
        return np.array([0, self.f["fiber/X"].shape[1]], dtype=np.int64)

    @property
    def tracers(self):
        """The tracer positions of every complete frame, ``(frames, M, 3)`` float64 [R], or None
        without tracers."""
        return self._read("tracers/X")

    def field(self, name):
        """The stored field ``name`` of every complete frame, or None if not stored.

        Parameters
        ----------
        name : str
            ``"Q"`` ``(frames, 6, n, n, n)`` (order ``xx, xy, xz, yy, yz, zz``, dimensionless),
            ``"u"`` ``(frames, 3, n, n, n)`` [R per time unit], or their z = 0 sections
            ``"Q_mid"``, ``"u_mid"`` (last axis dropped); see :meth:`names` ``("fields")``.
        """
        return self._read(f"fields/{name}")

    def diagnostic(self, name):
        """The per-frame diagnostic ``name``, ``(frames,)``, or None if the file has none of
        that name (``names("diagnostics")`` lists them; ``docs/output.md`` their units)."""
        return self._read(f"diagnostics/{name}")

    def timing(self, name):
        """Seconds spent in the step phase ``name`` since the previous frame, ``(frames,)``, or
        None (``names("timings")`` lists the phases)."""
        return self._read(f"timings/{name}")

    def names(self, group):
        """Sorted dataset names in the file's group ``group`` (``"fields"``, ``"diagnostics"``,
        ``"timings"``); empty if the group is absent."""
        return sorted(self.f[group]) if group in self.f else []

    def to_xarray(self, fields: bool = True):
        """The run as an ``xarray.Dataset`` on its coordinates (needs ``pip install
        "activefiber[xarray]"``).

        Variables: ``step``; ``fiber`` (time, point, component), with the coordinate ``fiber_id``
        (point) numbering the fibers, and ``tracers`` (time, tracer, component) when present; the stored fields ``Q``/``u`` (time, sym or component, x, y, z)
        or ``Q_mid``/``u_mid`` (time, sym or component, x, y) unless ``fields=False``; every
        diagnostic under its name and every timing as ``seconds_<phase>``. Coordinates: ``time``,
        cell-centre ``x``, ``y``, ``z`` [R], ``component`` ("x", "y", "z"), ``sym`` ("xx" …
        "zz"). Arrays are read into memory; the attributes carry the scene (TOML), the code
        version and the format version.
        """
        try:
            import xarray as xr
        except ModuleNotFoundError:
            raise ModuleNotFoundError('Run.to_xarray needs xarray: pip install "activefiber[xarray]"') from None
        d = self.scene.domain
        centres = -d.length / 2 + (np.arange(d.n) + 0.5) * d.h
        coords = {"time": self.times, "component": ["x", "y", "z"], "x": centres, "y": centres, "z": centres,
                  "sym": list(SYM_NAMES)}
        data = {"step": (("time",), self.steps)}
        if self.fiber is not None:
            data["fiber"] = (("time", "point", "component"), self.fiber)
            offsets = self.fiber_offsets
            coords["fiber_id"] = ("point", np.repeat(np.arange(len(offsets) - 1), np.diff(offsets)))
        if self.tracers is not None:
            data["tracers"] = (("time", "tracer", "component"), self.tracers)
        if fields:
            for name in self.names("fields"):
                first = "sym" if name.startswith("Q") else "component"
                space = ("x", "y", "z") if self.f[f"fields/{name}"].ndim == 5 else ("x", "y")
                data[name] = (("time", first) + space, self.field(name))
        for name in self.names("diagnostics"):
            data[name] = (("time",), self.diagnostic(name))
        for name in self.names("timings"):
            data[f"seconds_{name}"] = (("time",), self.timing(name))
        used = {dim for dims, _ in data.values() for dim in dims}
        attrs = {"scene": self.f.attrs["scene"], "code_version": self.code_version,
                 "format_version": self.format_version}
        return xr.Dataset(data, coords={k: v for k, v in coords.items() if k in used or isinstance(v, tuple)}, attrs=attrs)

    def close(self):
        """Close the file (also done on leaving a ``with`` block)."""
        self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def open_run(path) -> Run:
    """Open a run file for reading, also while it is being written or after a crash.

    Parameters
    ----------
    path : str or os.PathLike
        The run file (``.h5``) written by :class:`~activefiber.simulation.Simulation`.

    Returns
    -------
    Run
        Its complete frames; use as a context manager or call ``close()``.
    """
    return Run(path)


def prepare_path(path, resume: bool, overwrite: bool) -> None:
    """Refuse to clobber an existing output unless asked; ``overwrite`` removes it."""
    path = Path(path)
    if resume and overwrite:
        raise ValueError("resume and overwrite exclude each other")
    if path.exists() and not (resume or overwrite):
        raise OutputExistsError(f"{path} exists: pass --resume to continue it or --overwrite to replace it")
    if resume and not path.exists():
        raise FileNotFoundError(f"{path}: nothing to resume")
    stale = path.with_name(path.name + ".creating")  # left by a run killed while creating its file
    if stale.exists():
        stale.unlink()
    if overwrite and path.exists():
        path.unlink()
        for side in (path.with_suffix(".xdmf"), path.with_suffix(".view"), path.with_name(path.name + ".recovering")):
            if side.exists():
                side.unlink()
