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
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np

from ._engine import CARRIED_STATE
from .tensors import SYM_NAMES

FORMAT = "activefiber-run"
FORMAT_VERSION = 2


#: HDF5 object versions a new run file is written in: those of HDF5 1.10, the oldest that SWMR
#: needs. ParaView 5.11 (HDF5 1.10.8) reads the frames through the virtual datasets of the
#: sidecar; with the newest versions of HDF5 2.0 its reader returned NaN for every dataset that
#: carries a checksum (a filter pipeline of a newer version).
WRITE_LIBVER = ("v110", "v110")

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


def _superblock(path: Path) -> tuple[int, bytes] | None:
    """(offset, first 64 bytes) of the HDF5 superblock, or None if the file has none."""
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        base = 0
        while base + 64 <= size:
            f.seek(base)
            head = f.read(64)
            if head[:8] == _SIGNATURE:
                return base, head
            base = 512 if base == 0 else 2 * base
    return None


def _end_of_file_address(path: Path) -> tuple[int, int, bool] | None:
    """(superblock offset, end-of-file address, a writer holds the file) from the HDF5
    superblock, or None if unknown."""
    found = _superblock(path)
    if found is None:
        return None
    base, head = found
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


def first_bad_row(ds: h5py.Dataset, rows: int | None = None) -> int | None:
    """The first of the leading ``rows`` rows (first-axis entries) of ``ds`` whose chunk fails
    to read (a checksum that does not verify), or None if all read. A chunk is read at a time."""
    rows = (ds.shape[0] if ds.ndim else 1) if rows is None else rows
    if not ds.ndim:
        try:
            ds[()]
            return None
        except OSError:
            return 0
    step = ds.chunks[0] if ds.chunks else max(rows, 1)
    for start in range(0, rows, step):
        try:
            ds[start:min(start + step, rows)]
        except OSError:
            return start
    return None


def verified_read(path, ds: h5py.Dataset, rows: int | None = None) -> np.ndarray:
    """``ds[:rows]`` (all of it when None), or :class:`DamagedRunError` naming the dataset and
    the first frame (row) whose data fails its Fletcher-32 checksum: bytes changed on disk
    after they were written (a failing disk, a bad copy) are damage, never data."""
    try:
        return ds[...] if rows is None else ds[:rows]
    except OSError as e:
        bad = first_bad_row(ds, rows)
        if bad is None:
            raise
        where = f"frame {bad}" if ds.name.lstrip("/") in series_names(ds.file) else f"row {bad}"
        raise DamagedRunError(f"{path}: damaged: {ds.name.lstrip('/')} {where} fails its checksum (its bytes changed "
                              f"on disk after they were written: HDF5: {_hdf5_reason(e)}). `activefiber recover "
                              f"{path} -o RECOVERED.h5` copies the frames that verify into a new run file") from None


def _hdf5_reason(error: Exception) -> str:
    text = str(error)
    return text[text.find("(") + 1:text.rfind(")")] if "(" in text else (text or type(error).__name__)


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


#: What every run file holds whatever its scene (format 1 keeps its times in /frames/time).
REQUIRED = ("frames/step", "checkpoint/meta", "checkpoint/slot0", "checkpoint/slot1")


def check_format(path, f: h5py.File) -> None:
    """Raise :class:`RunFormatError` unless ``f`` is a run file of a format this version reads,
    with its format version and every part of the layout that all run files have."""
    if f.attrs.get("format") != FORMAT:
        raise RunFormatError(f"{path}: not an activefiber run file")
    raw = f.attrs.get("format_version")
    try:
        version = int(raw)
    except (TypeError, ValueError):
        raise RunFormatError(f"{path}: not an activefiber run file: its format_version attribute is "
                             f"{'missing' if raw is None else repr(raw)}; allowed: an integer from 1 to "
                             f"{FORMAT_VERSION}") from None
    if version > FORMAT_VERSION:
        raise RunFormatError(f"{path}: written in run-file format {version} by a newer activefiber; "
                             f"this version reads formats 1 to {FORMAT_VERSION}: upgrade activefiber")
    missing = [name for name in REQUIRED + ("time" if version >= 2 else "frames/time",) if name not in f]
    if missing:
        raise RunFormatError(f"{path}: not a complete activefiber run file: it lacks {', '.join(missing)} "
                             f"(format {version} has them all)")


class OutputExistsError(FileExistsError):
    """The output file exists and neither resume nor overwrite was asked for."""


class RunInUseError(OutputExistsError):
    """Another process is writing the run file: a second writer is refused at once."""


class RunWriteError(OSError):
    """Writing a frame or a checkpoint failed (a full disk, a quota, a file-size limit): the
    run stops; every frame and checkpoint written before it is kept."""


def _seal(path: Path) -> None:
    """Replace every descriptor this process holds on ``path`` by a read-only one, so that no
    later write (HDF5's flushes, its close at exit) reaches the file. HDF5's own handle of the
    descriptor is not used: after a failed write h5py may not give it."""
    target = os.path.realpath(path)
    read_only = os.open(path, os.O_RDONLY)
    try:
        for name in os.listdir("/proc/self/fd"):
            fd = int(name)
            if fd == read_only:
                continue
            try:
                if os.path.realpath(f"/proc/self/fd/{fd}") == target:
                    os.dup2(read_only, fd)
            except OSError:
                pass
    finally:
        os.close(read_only)


def _lock_path(path: Path) -> Path:
    return path.with_name(path.name + ".lock")


class _WriterLock:
    """An exclusive ``flock`` on ``OUT.lock`` held while a writer has ``OUT`` open, with the
    holder's pid in it. HDF5's own lock cannot serve: it is lifted once the file is in SWMR
    mode (so readers can open it), and a live writer's file then looks like a killed writer's,
    which a resume rewrites. The kernel releases the lock when its process dies (``kill -9``
    included), so a killed writer never blocks a resume."""

    def __init__(self, path: Path):
        import fcntl

        self.path = _lock_path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(self.fd, 32, 0).decode(errors="replace").strip() or "another"
            os.close(self.fd)
            raise RunInUseError(f"{path}: process {holder} is writing it; allowed: one writer per run file (wait "
                                "for it to finish, or stop it, then --resume); open_run reads it meanwhile") from None
        os.ftruncate(self.fd, 0)
        os.pwrite(self.fd, str(os.getpid()).encode(), 0)

    def release(self):
        if self.fd is not None:
            try:
                self.path.unlink()
            except OSError:
                pass
            os.close(self.fd)  # closing releases the lock
            self.fd = None


def check_not_in_use(path) -> None:
    """Raise :class:`RunInUseError` if another process is writing the run file ``path``."""
    path = Path(path)
    if _lock_path(path).exists():
        _WriterLock(path).release()


def _open_for_append(path: Path) -> h5py.File:
    """Open an existing run file for writing. A file left by a killed SWMR writer (HDF5 refuses
    to reopen it for writing), or rewritten with an older superblock than SWMR writing needs
    (version 3, HDF5 1.10: by h5repack or another HDF5 configuration), is first rewritten from a
    read; a file that is not a run file is refused before anything is rewritten."""
    if not h5py.is_hdf5(path):
        raise RunFormatError(f"{path}: not an activefiber run file (not even HDF5)")
    found = _superblock(path)
    swmr_ready = found is not None and found[1][8] >= 3
    if swmr_ready:
        try:
            return h5py.File(path, "r+", libver="latest")
        except OSError:
            pass
    tmp = path.with_name(path.name + ".recovering")
    with h5py.File(path, "r", libver="latest", swmr=swmr_ready) as src:
        check_format(path, src)
        with h5py.File(tmp, "w", libver=WRITE_LIBVER) as dst:
            for key, value in src.attrs.items():
                dst.attrs[key] = value
            for name in src:
                src.copy(src[name], dst, name=name)
    os.replace(tmp, path)
    return h5py.File(path, "r+", libver="latest")


def read_state(slot: h5py.Group, read=lambda ds: ds[...]) -> dict:
    """A checkpoint slot's exact state: its arrays by name, and ``"carried"`` as a dict of the
    engine's named pieces holding values (a flat array in a file written before they were
    named; see :func:`split_carried`); ``read`` reads one dataset (e.g. verifying it)."""
    state = {}
    for name, obj in slot.items():
        if isinstance(obj, h5py.Group):
            state[name] = {piece: read(ds) for piece, ds in obj.items() if ds.shape[0]}
        else:
            state[name] = read(obj)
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
    checksums : bool
        A Fletcher-32 checksum on every chunk of every dataset of a new file (default), so a
        bit changed on disk reads as damage, not as data (cost: ``benchmarks/results/
        run_file_checksums.md``). False only for that benchmark's baseline.
    """

    def __init__(self, path, layout, scene_toml: str, code_version: str, resume: bool = False,
                 checksums: bool = True):
        self.path = Path(path)
        self.layout = layout
        self.checksums = checksums
        self.time_name = "time"
        self.broken = False  # a write failed: nothing more is written (see _guard)
        self._lock = _WriterLock(self.path)
        try:
            self._open(scene_toml, code_version, resume)
        except BaseException:
            self._lock.release()
            raise

    def _open(self, scene_toml, code_version, resume):
        if resume:
            check_intact(self.path)
            self.f = _open_for_append(self.path)
            try:
                self._check_compatible(scene_toml)
                self.time_name = time_name(self.f)  # a format-1 file keeps its layout
                self.checkpoint = self._latest_checkpoint()
                if self.checkpoint is None:
                    raise NoCheckpointError(f"{self.path}: no complete checkpoint to resume from")
                self._truncate(self.checkpoint["frames"])
            except BaseException:
                self.f.close()
                raise
        else:
            # built under a temporary name and moved into place once in SWMR mode, so a reader
            # polling for the file never finds it locked or half-created
            self.path.parent.mkdir(parents=True, exist_ok=True)
            creating = self.path.with_name(self.path.name + ".creating")
            self.f = h5py.File(creating, "w", libver=WRITE_LIBVER)
            self._create(scene_toml, code_version)
            self.checkpoint = None
        self.f.swmr_mode = True
        if not resume:
            os.replace(creating, self.path)

    # ---- creation ---------------------------------------------------------------------------
    def _series(self, name, shape, dtype="f8", fill=np.nan):
        return self.f.create_dataset(name, shape=(0, *shape), maxshape=(None, *shape), dtype=dtype,
                                     chunks=(1 if shape else 256, *shape), fillvalue=fill,
                                     fletcher32=self.checksums)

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
                g.create_dataset(name, data=np.zeros(tuple(shape), dtype=dtype), fletcher32=self.checksums)
            # the engine's carried state, one dataset per named piece (its size is the engine's
            # business): chunked and resizable, which SWMR mode allows to grow
            if lay.get("carried") == "flat":  # a recovered copy of a file from before the names
                g.create_dataset("carried", shape=(0,), maxshape=(None,), chunks=(1 << 13,), dtype="f8",
                                 fletcher32=self.checksums)
                continue
            carried = g.create_group("carried")
            for name in CARRIED_STATE:
                carried.create_dataset(name, shape=(0,), maxshape=(None,), chunks=(1 << 13,), dtype="f8",
                                       fletcher32=self.checksums)
        ck.create_dataset("meta", data=np.zeros((2, 4)), fletcher32=self.checksums)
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
        ``frames/step`` is written last, after the frame's data is flushed, so a partly written
        frame is never counted: with one flush for both, a write that failed for want of space
        (measured: a file-size limit during frame 6) left the small step's chunk written and
        the large fields' chunks not, a counted frame without its data."""
        frame = self.frames
        need = sum(np.asarray(v).nbytes for v in data.values()) + 16
        with self._guard(lambda: f"frame {frame} (step {step})", need):
            for name, value in data.items():
                self._append(name, value)
            self._append(self.time_name, time)
            self.f.flush()
            self._append("frames/step", step)
            self.f.flush()

    #: Bytes a write may add to the file beyond its data (chunk index and metadata blocks).
    METADATA_MARGIN = 1 << 16

    def _room(self) -> float:
        """Bytes the file may still grow by: the file system's free space for this user and the
        process's file-size limit (what a quota or `ulimit -f` sets)."""
        import resource

        st = os.statvfs(self.path)
        room = float(st.f_bavail * st.f_frsize)
        limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
        if limit != resource.RLIM_INFINITY:
            room = min(room, float(limit - self.path.stat().st_size))
        return room

    @contextmanager
    def _guard(self, what, need: int = 0):
        """Turn a failed write into :class:`RunWriteError` and make sure nothing more is written.

        HDF5 reports a full disk, a quota or a file-size limit as a RuntimeError (or OSError)
        from the write or the flush, and then, in its state after the failure, a later flush or
        the close at exit (measured: a segmentation fault) may write a frame's step without its
        data. So the file's descriptor is replaced at once by a read-only one: no byte reaches
        the file after the failure, which is left as a killed writer leaves it (every frame and
        checkpoint flushed before it readable, ``--resume`` continuing from the newest one)."""
        if self.broken:
            raise RunWriteError(f"{self.path}: an earlier write failed; nothing more is written")
        before = self.frames  # flushed by the previous write
        kept = f"frames 0..{before - 1}" if before > 1 else "frame 0" if before == 1 else "no frame"
        todo = (f"The run stops; {kept} and the newest checkpoint are kept: free space, then --resume continues "
                "the run")
        # refused before HDF5 writes a byte when the room is known to be short: after a failed
        # write HDF5's state is broken (its close at exit crashed the process, measured)
        room = self._room()
        if room < need + self.METADATA_MARGIN:
            raise RunWriteError(f"{self.path}: no space to write {what()}: {max(room, 0):.0f} bytes left for the file "
                                f"(free space, quota or file-size limit), {need + self.METADATA_MARGIN} needed. {todo}")
        try:
            yield
        except (OSError, RuntimeError) as e:
            self.broken = True
            _seal(self.path)
            raise RunWriteError(f"{self.path}: writing {what()} failed (HDF5: {_hdf5_reason(e)}): the disk is full, "
                                f"a quota or a file-size limit is reached, or the storage failed. {todo}") from None

    def _truncate(self, frames: int):
        for name in series_names(self.f):
            if self.f[name].shape[0] > frames:
                self.f[name].resize(frames, axis=0)

    # ---- checkpoints ------------------------------------------------------------------------
    def _latest_checkpoint(self):
        """The newest valid checkpoint whose data verifies; one that fails its checksum is
        skipped for the other slot, with a warning; DamagedRunError if none verifies."""
        import warnings

        meta = verified_read(self.path, self.f["checkpoint/meta"])
        valid = sorted((i for i in range(2) if meta[i, 0] == 1), key=lambda i: -meta[i, 1])
        if not valid:
            return None
        for slot in valid:
            g = self.f[f"checkpoint/slot{slot}"]
            try:
                state = read_state(g, lambda ds: verified_read(self.path, ds))
            except DamagedRunError as e:
                warnings.warn(f"{e}; the checkpoint at step {int(meta[slot, 1])} is skipped", stacklevel=3)
                continue
            return {"step": int(meta[slot, 1]), "frames": int(meta[slot, 2]), "time": float(meta[slot, 3]),
                    "state": state}
        raise DamagedRunError(f"{self.path}: damaged: no checkpoint verifies; `activefiber recover {self.path} -o "
                              "RECOVERED.h5` copies the frames that do, or use --overwrite to start the run again")

    def write_checkpoint(self, step: int, time: float, state: dict) -> None:
        """Write the exact state into the older slot; the slot is marked invalid while it is written."""
        slots = self.f["checkpoint/slot0"]
        def growing(k, v):  # the bytes written to resizable datasets (the carried pieces)
            if isinstance(v, dict):
                return sum(np.asarray(p).nbytes for p in v.values())
            return np.asarray(v).nbytes if isinstance(slots[k], h5py.Dataset) and slots[k].maxshape[0] is None else 0

        grows = sum(growing(k, v) for k, v in state.items() if k in slots)
        with self._guard(lambda: f"the checkpoint at step {step}", grows):
            self._write_checkpoint(step, time, state)

    def _write_checkpoint(self, step: int, time: float, state: dict) -> None:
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
            try:
                self.f.close()
            except (OSError, RuntimeError):
                if not self.broken:  # after a failed write the close fails on the read-only descriptor
                    raise
        self._lock.release()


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
        try:
            steps = verified_read(self.path, self.f["frames/step"])
        except DamagedRunError:
            self.f.close()
            raise
        complete = np.flatnonzero(steps >= 0)
        self.frames = int(complete[-1] + 1) if complete.size else 0
        # a frame counts only if every series has its row
        for name in series_names(self.f):
            self.frames = min(self.frames, self.f[name].shape[0])
        self.steps = steps[: self.frames]
        try:
            self.times = verified_read(self.path, self.f[time_name(self.f)], self.frames)
        except DamagedRunError:
            self.f.close()
            raise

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
        """The complete frames of dataset ``name`` (None if absent); a frame whose data fails its
        checksum raises :class:`DamagedRunError` naming it."""
        return verified_read(self.path, self.f[name], self.frames) if name in self.f else None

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
    check_not_in_use(path)  # before anything is removed: --overwrite of a live run is refused too
    stale = path.with_name(path.name + ".creating")  # left by a run killed while creating its file
    if stale.exists():
        stale.unlink()
    if overwrite and path.exists():
        path.unlink()
        for side in (path.with_suffix(".xdmf"), path.with_suffix(".view"), path.with_name(path.name + ".recovering")):
            if side.exists():
                side.unlink()
