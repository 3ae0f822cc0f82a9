"""Cost of the run file's Fletcher-32 checksums: write time per frame and file size, with and
without them, in the same run.

Writes frames of two layouts through ``activefiber.output.RunWriter`` exactly as a run does (one
resize and one write per dataset, a flush per frame, a checkpoint every 10 frames), in a
temporary folder: the paper scene's (n = 64 mid-plane sections, a fiber of 3518 points, 21
diagnostics) and the same with full fields (n = 64, 19 MB per frame). Writers with and without
checksums alternate, repeated, and the median time per frame is reported, with the time to read
every frame back. Writes ``benchmarks/results/run_file_checksums.md``.

Usage: ``python benchmarks/run_file_checksums.py [--frames 40] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

from activefiber.output import RunWriter, open_run

from _common import header, table, write

N, POINTS = 64, 3518
DIAGNOSTICS = [f"d{i}" for i in range(21)]
TIMINGS = ["transforms", "closure", "spreading", "constrained", "fiber", "pointwise"]


def layout(kind: str) -> dict:
    fields = ({"Q_mid": (6, N, N), "u_mid": (3, N, N)} if kind == "midplane"
              else {"Q": (6, N, N, N), "u": (3, N, N, N)})
    return {"fiber": POINTS, "tracers": 0, "fields": fields, "diagnostics": DIAGNOSTICS, "timings": TIMINGS,
            "state": {"q": ((6, N, N, N), "f8"), "fiber": ((POINTS, 3), "f8")}}


def frame(lay: dict, rng) -> dict:
    data = {"fiber/X": rng.standard_normal((POINTS, 3))}
    data |= {f"fields/{k}": rng.standard_normal(shape) for k, shape in lay["fields"].items()}
    data |= {f"diagnostics/{k}": float(rng.standard_normal()) for k in DIAGNOSTICS}
    data |= {f"timings/{k}": 0.01 for k in TIMINGS}
    return data


def write_run(path: Path, lay: dict, frames: int, checksums: bool) -> tuple[float, int, float]:
    """(seconds per frame, file bytes, seconds to read every frame back)."""
    rng = np.random.default_rng(0)
    data = [frame(lay, rng) for _ in range(3)]
    state = {"q": rng.standard_normal((6, N, N, N)), "fiber": rng.standard_normal((POINTS, 3)), "carried": np.zeros(0)}
    w = RunWriter(path, lay, "name = 'bench'\n", "bench", checksums=checksums)
    t0 = time.perf_counter()
    for i in range(frames):
        w.write_frame(i, 0.1 * i, data[i % 3])
        if i % 10 == 0:
            w.write_checkpoint(i, 0.1 * i, state)
    per_frame = (time.perf_counter() - t0) / frames
    w.close()
    size = path.stat().st_size
    t0 = time.perf_counter()
    with open_run(path) as run:
        run.fiber
        for name in run.names("fields"):
            run.field(name)
    read = time.perf_counter() - t0
    path.unlink()
    for side in (".lock",):
        path.with_name(path.name + side).unlink(missing_ok=True)
    return per_frame, size, read


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(dir=os.environ.get("TMPDIR")) as tmp:
        for kind in ("midplane", "full"):
            lay = layout(kind)
            frames = args.frames if kind == "midplane" else max(4, args.frames // 4)
            got = {False: [], True: []}
            for _ in range(args.repeats):  # interleaved: the machine's load hits both alike
                for checksums in (False, True):
                    got[checksums].append(write_run(Path(tmp) / "run.h5", lay, frames, checksums))
            med = {c: [float(np.median([r[k] for r in got[c]])) for k in range(3)] for c in got}
            frame_mb = sum(8 * np.prod(s) for s in lay["fields"].values()) / 1e6 + 8 * POINTS * 3 / 1e6
            rows.append([kind, f"{frame_mb:.2f}", frames, 1e3 * med[False][0], 1e3 * med[True][0],
                         med[True][0] / med[False][0], med[False][1] / 1e6, med[True][1] / 1e6,
                         med[True][1] / med[False][1], med[False][2], med[True][2]])
    cols = ["layout", "MB/frame", "frames", "write ms/frame (no checksum)", "write ms/frame (Fletcher-32)",
            "ratio", "file MB (no checksum)", "file MB (Fletcher-32)", "size ratio", "read s (no)", "read s (F-32)"]
    notes = (f"RunWriter frames as a run writes them (flush per frame, checkpoint every 10 frames), n = {N}, "
             f"{POINTS} fiber points; median of {args.repeats} interleaved repeats; h5py {h5py.__version__}, "
             f"HDF5 {h5py.version.hdf5_version}; 1 thread (HDF5 writes serially); temporary folder on "
             f"{os.environ.get('TMPDIR', '/tmp')}.")
    write("run_file_checksums", header("Run file checksums: write cost and size", notes) + "\n" + table(cols, rows))


if __name__ == "__main__":
    main()
