"""What survives of a cut run file, and copying it into a new, valid one.

A run file cut short (an interrupted copy, a full disk) is refused by HDF5, which checks the
file's length against the end recorded in its superblock. Read through :class:`_Padded` (as long
as recorded, the lost bytes reading as zeros) it opens, and then tells what survives: run files
are written in HDF5's latest format, whose metadata blocks are checksummed, so a block that lay
past the cut fails its checksum and raises instead of being read; and each dataset's storage
(its chunks' or its contiguous block's byte offset and size) says which frames lie wholly inside
the bytes on disk. No byte past the cut is ever used as data. Files written with checksums
(Fletcher-32 on every chunk, format 2 since they were added) also lose the frames from the
first one whose chunk does not verify: a bit changed in place is damage, not data.
"""

from __future__ import annotations

import io
import itertools
import os
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from .output import (DamagedRunError, OutputExistsError, RunFormatError, RunWriter, _end_of_file_address,
                     _hdf5_reason, check_format, first_bad_row, prepare_path, read_state, series_names, time_name)

#: What h5py raises when HDF5 meets a block it cannot read (a failed checksum, a missing object).
_UNREADABLE = (OSError, RuntimeError, KeyError, ValueError)


class _Padded(io.RawIOBase):
    """A file read as if it were ``length`` bytes long, the bytes past its end reading as zeros:
    HDF5 opens it (it refuses a file shorter than its recorded end), and the zeros fail every
    checksum, so lost metadata raises; lost data is recognized by its offset, never read as data."""

    def __init__(self, path, length: int):
        super().__init__()
        self._file = open(path, "rb")  # read only: the damaged file is never modified
        self._length = max(length, os.fstat(self._file.fileno()).st_size)
        self._pos = 0

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        self._pos = {io.SEEK_SET: 0, io.SEEK_CUR: self._pos, io.SEEK_END: self._length}[whence] + offset
        return self._pos

    def tell(self) -> int:
        return self._pos

    def readinto(self, buffer) -> int:
        view = memoryview(buffer).cast("B")
        n = max(0, min(len(view), self._length - self._pos))
        self._file.seek(self._pos)
        got = self._file.readinto(view[:n]) or 0
        view[got:n] = bytes(n - got)
        self._pos += n
        return n

    def close(self) -> None:
        self._file.close()
        super().close()


@contextmanager
def _open_padded(path: Path, length: int):
    """The file opened read-only by HDF5 as if it were ``length`` bytes long (no SWMR: its
    retries of a failed checksum would take minutes)."""
    with _Padded(path, length) as raw, h5py.File(raw, "r") as f:
        yield f


def _storage_inside(ds: h5py.Dataset, size: int, offset=None) -> bool:
    """Whether a dataset's contiguous storage (or, given ``offset``, the chunk there) lies wholly
    inside the first ``size`` bytes. Unallocated and compact storage has no bytes to lose."""
    try:
        if offset is None:
            start, length = ds.id.get_offset(), ds.id.get_storage_size()
        else:
            info = ds.id.get_chunk_info_by_coord(offset)
            start, length = info.byte_offset, info.size
            if start is None:  # a row never written: its frame is not on disk
                return False
    except _UNREADABLE:  # the chunk index itself lay past the cut
        return False
    return start is None or start + length <= size


def rows_inside(ds: h5py.Dataset, size: int, limit: int | None = None) -> int:
    """How many leading rows (first-axis entries, at most ``limit``) of a dataset lie wholly
    inside the first ``size`` bytes of the file: a row counts only if every chunk it touches does."""
    rows = ds.shape[0] if ds.ndim else 1
    rows = rows if limit is None else min(rows, limit)
    if ds.chunks is None:
        return rows if _storage_inside(ds, size) else 0
    for start in range(0, rows, ds.chunks[0]):
        others = [range(0, n, c) for n, c in zip(ds.shape[1:], ds.chunks[1:])]
        if not all(_storage_inside(ds, size, (start, *rest)) for rest in itertools.product(*others)):
            return start
    return rows


def all_inside(ds: h5py.Dataset, size: int) -> bool:
    """Whether every byte of a dataset's data lies inside the first ``size`` bytes of the file."""
    return rows_inside(ds, size) == (ds.shape[0] if ds.ndim else 1)


@dataclass
class Survey:
    """What survives of a run file: ``intact`` leading frames of the ``frames`` it records, and
    the checkpoints (``{"slot", "step", "frames", "time"}``, oldest first) whose frames are among
    them and whose data lies inside the file. ``lost`` says why nothing is readable, if so."""

    size: int
    recorded: int
    frames: int = 0
    intact: int = 0
    checkpoints: list = field(default_factory=list)
    lost: str | None = None

    def describe(self) -> str:
        """One sentence for the messages: which frames and checkpoint survive."""
        if self.lost:
            return f"its metadata is lost too ({self.lost}): nothing can be recovered"
        frames = {0: f"none of its {self.frames} frames intact", 1: f"frame 0 intact of {self.frames}"}.get(
            self.intact, f"frames 0..{self.intact - 1} intact of {self.frames}")
        if self.checkpoints:
            ck = self.checkpoints[-1]
            return f"{frames}; the checkpoint at step {ck['step']} (after frame {ck['frames'] - 1}) survives"
        return f"{frames}; no checkpoint survives" + ("" if self.recoverable else ": nothing can be recovered")

    @property
    def recoverable(self) -> bool:
        return not self.lost and bool(self.intact or self.checkpoints)


def _intact_frames(f: h5py.File, size: int) -> tuple[int, int]:
    """(frames the file records, leading frames wholly on disk and complete)."""
    names = series_names(f)
    recorded = min(f[name].shape[0] for name in names)
    intact = recorded
    for name in names:
        intact = rows_inside(f[name], size, intact)
    for name in names:  # then every byte of those rows must verify (Fletcher-32 where present)
        bad = first_bad_row(f[name], intact)
        intact = intact if bad is None else bad
    steps = f["frames/step"][:intact]
    incomplete = np.flatnonzero(steps < 0)  # a frame whose step was never written
    return recorded, int(incomplete[0]) if incomplete.size else intact


def _static_data_outside(f: h5py.File, size: int) -> str | None:
    """The first dataset written once at creation (coordinates, geometry) whose data is not
    wholly inside the file, or None: a recovered file copies them, so they must survive whole."""
    frames = set(series_names(f))
    static = []

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset) and name not in frames and not name.startswith("checkpoint/"):
            static.append(name)

    f.visititems(visit)
    return next((name for name in static if not all_inside(f[name], size)), None)


def _datasets(group: h5py.Group) -> list:
    """Every dataset below ``group`` (a checkpoint slot holds the carried pieces in a subgroup)."""
    found = []
    group.visititems(lambda _, obj: found.append(obj) if isinstance(obj, h5py.Dataset) else None)
    return found


def _surviving_checkpoints(f: h5py.File, size: int, intact: int) -> list:
    """Valid checkpoint slots whose frames all survive and whose every byte lies inside the file."""
    out = []
    try:
        meta_ds = f["checkpoint/meta"]
        if not all_inside(meta_ds, size):
            return []
        meta = meta_ds[...]
        for slot in range(meta.shape[0]):
            valid, step, frames, time = meta[slot]
            group = f[f"checkpoint/slot{slot}"]
            if valid != 1 or frames > intact:
                continue
            if all(all_inside(ds, size) and first_bad_row(ds) is None for ds in _datasets(group)):
                out.append({"slot": slot, "step": int(step), "frames": int(frames), "time": float(time)})
    except _UNREADABLE:
        return []
    return sorted(out, key=lambda ck: ck["step"])


def survey(path) -> Survey:
    """What survives of the run file at ``path`` (cut or not; a file a writer holds is not
    surveyed). Raises :class:`~activefiber.output.RunFormatError` if it is not an activefiber run
    file or is of a newer format: that is not damage."""
    path = Path(path)
    size = path.stat().st_size
    found = _end_of_file_address(path)
    if found is None:
        return Survey(size, 0, lost="no HDF5 superblock")
    base, end, _ = found
    result = Survey(size, base + end)
    try:
        with _open_padded(path, base + end) as f:
            check_format(path, f)
            layout_of(f)  # a recovered file needs the whole layout
            outside = _static_data_outside(f, size)
            if outside:
                result.lost = f"{outside} lies past the cut"
                return result
            result.frames, result.intact = _intact_frames(f, size)
            result.checkpoints = _surviving_checkpoints(f, size, result.intact)
    except RunFormatError:
        raise  # not a run file, or a newer format: not damage
    except _UNREADABLE as e:
        result.lost = _reason(e)
    return result


def _reason(error: Exception) -> str:
    """HDF5's reason, without the call that met it: "HDF5: incorrect metadata checksum ..."."""
    return "HDF5: " + _hdf5_reason(error)


def _strings_or_values(ds: h5py.Dataset) -> np.ndarray:
    """A coordinate dataset's values, strings decoded (as RunWriter takes them)."""
    return np.asarray(ds.asstr()[...] if h5py.check_string_dtype(ds.dtype) else ds[...])


def layout_of(f: h5py.File) -> dict:
    """The :class:`~activefiber.output.RunWriter` layout a run file was written with, read back
    from its datasets, so that a copy has the same datasets, dimensions and checkpoint slots."""
    names = [n for n in series_names(f) if n not in ("frames/step", time_name(f))]

    def group(g):
        return [n.split("/", 1)[1] for n in names if n.startswith(g + "/")]

    fields = {name: f[f"fields/{name}"].shape[1:] for name in group("fields")}
    scales = [name for name in f if name != "time" and isinstance(f[name], h5py.Dataset)
              and h5py.h5ds.is_scale(f[name].id)]
    slot = f["checkpoint/slot0"]
    return {
        "fiber": f["fiber/X"].shape[1] if "fiber/X" in f else 0,
        "tracers": f["tracers/X"].shape[1] if "tracers/X" in f else 0,
        "fields": fields,
        "single_precision_fields": any(f[f"fields/{n}"].dtype == np.float32 for n in fields),
        "diagnostics": group("diagnostics"),
        "timings": group("timings"),
        "state": {k: (slot[k].shape, slot[k].dtype.str) for k in slot if k != "carried"},
        "carried": "flat" if isinstance(slot.get("carried"), h5py.Dataset) else "named",
        "geometry": {k: v[...] for k, v in f["geometry"].items()} if "geometry" in f else {},
        "coords": {name: _strings_or_values(f[name]) for name in scales},
        "dims": {n: tuple(f[n].dims[a].keys()[0] for a in range(1, f[n].ndim)) for n in names
                 if all(f[n].dims[a].keys() for a in range(1, f[n].ndim))},
        "static": {"fiber_offsets": f["fiber_offsets"][...]} if "fiber_offsets" in f else {},
    }


def _copy(src: h5py.File, out: Path, survived: Survey) -> None:
    """Write the surviving frames and checkpoints of ``src`` into a new run file ``out``, each
    checkpoint after exactly the frames it counts (as the run wrote them)."""
    layout = layout_of(src)
    series = [n for n in series_names(src) if n not in ("frames/step", time_name(src))]
    steps, times = src["frames/step"], src[time_name(src)]
    writer = RunWriter(out, layout, src.attrs["scene"], str(src.attrs["code_version"]))
    try:
        for ck in survived.checkpoints + [None]:
            until = survived.intact if ck is None else ck["frames"]
            for i in range(writer.frames, until):
                writer.write_frame(int(steps[i]), float(times[i]), {n: src[n][i] for n in series})
            if ck is not None:
                g = src[f"checkpoint/slot{ck['slot']}"]
                writer.write_checkpoint(ck["step"], ck["time"], read_state(g))
        frames_written = writer.times
    finally:
        writer.close()
    _write_sidecar(out, src.attrs["scene"], frames_written, layout)


def _write_sidecar(out: Path, scene_toml: str, times, layout: dict) -> None:
    """The recovered file's XDMF sidecar, as a run writes it (skipped if the stored scene no
    longer reads: then neither can the run be resumed, but its frames stay readable)."""
    from .errors import SceneError
    from .scene import Scene
    from .xdmf import write_xdmf

    try:
        scene = Scene.from_toml(scene_toml)
    except SceneError:
        return
    write_xdmf(out, scene, times, layout["fiber"], layout["tracers"], nodes=bool(layout["geometry"]),
               fiber_offsets=layout["static"].get("fiber_offsets"))


def recover(path, out, overwrite: bool = False) -> Survey:
    """Copy what survives of the run file ``path`` (see :func:`survey`) into a new run file
    ``out``; ``path`` is only read. Raises :class:`DamagedRunError` if nothing survives."""
    path, out = Path(path), Path(out)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such run file")
    if out.resolve() == path.resolve():
        raise ValueError(f"-o {out}: is the damaged file itself; allowed: a new file "
                         "(the damaged one is never modified)")
    found = _end_of_file_address(path)
    if found is None:
        raise RunFormatError(f"{path}: not an activefiber run file (not even HDF5)")
    if found[2]:
        raise ValueError(f"{path}: a writer holds it, or was killed while writing it: nothing to recover; "
                         "open_run reads it and `activefiber run --resume` continues it")
    survived = survey(path)
    if not survived.recoverable:
        raise DamagedRunError(f"{path}: {survived.size} bytes on disk of the {survived.recorded} HDF5 recorded; "
                              f"{survived.describe()}")
    if out.exists() and not overwrite:
        raise OutputExistsError(f"{out} exists: pass --overwrite to replace it")
    prepare_path(out, resume=False, overwrite=overwrite)
    with _open_padded(path, survived.recorded) as src:
        _copy(src, out, survived)
    return survived
