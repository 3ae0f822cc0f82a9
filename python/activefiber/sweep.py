"""Parameter sweeps: many runs of one base scene, executed on ``dask.distributed``.

A sweep file (TOML) names a base scene and lists values for dotted scene fields::

    base = "periodic-suspension"        # a built-in name, or a path relative to this file
    mode = "product"                    # every combination; "zip": the i-th values together
    [parameters]
    "suspension.beta" = [0.0, 0.1]
    "suspension.seed" = [0, 1]
    [set]                               # optional: the same value at every point
    "time.t_end" = 20.0

Every point is validated before anything runs (all problems at once, as one ``SceneError``).
Each point is a normal run file ``DIR/NAME.h5`` named by its parameters (``beta0.1_seed1``),
with its scene in ``DIR/scenes/NAME.toml``; ``DIR/sweep.json`` holds the expanded points and
their states, ``DIR/summary.csv`` one row per run (the parameters, then the final value and the
time average of every diagnostic). Running the same sweep again skips finished runs and resumes
interrupted ones; a failed point is recorded with its error and does not stop the others. A
worker lost in the middle of a point (killed, out of memory) is replaced by its nanny and dask
runs the point again on a worker, which resumes its run file from the newest checkpoint (the
result equals an uninterrupted run bit for bit); a point whose workers die more often than dask
retries a task is recorded as failed, with the others' summary complete.

Runs execute on a ``dask.distributed`` cluster: a local one by default (one run per worker
process, workers × threads fitted to the machine's cores), or an existing scheduler. Needs
``pip install "activefiber[sweep]"``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
import tomllib
from dataclasses import dataclass
from itertools import product
from pathlib import Path

from .errors import SceneError
from .scene import SECTIONS, Scene

MODES = ("product", "zip")


@dataclass(frozen=True)
class Point:
    """One run of the sweep: its name and the values of the swept fields."""

    name: str
    values: dict

    def label(self) -> str:
        """The point's parameter values as ``"field = value, ..."``."""
        return ", ".join(f"{k} = {v!r}" for k, v in self.values.items())


def _set(data: dict, dotted: str, value, problems: list, where: str):
    section, _, key = dotted.partition(".")
    if section not in SECTIONS or not key:
        problems.append((f"{where}{dotted}", value, f"not a scene field; allowed: SECTION.FIELD with a section of "
                         f"{', '.join(SECTIONS)}"))
        return
    data.setdefault(section, {})[key] = value


def _names(points_values: list[dict]) -> list[str]:
    """File-name-safe names from the swept values: the last part of each field's name and the
    value (``beta0.1_seed1``), or the full dotted names where last parts collide."""
    if not points_values:
        return []
    keys = list(points_values[0])
    short = [k.split(".")[-1] for k in keys]
    labels = short if len(set(short)) == len(short) else [k.replace(".", "-") for k in keys]

    def fmt(v):
        return f"{v:g}" if isinstance(v, float) else str(v).replace("/", "-").replace(" ", "")

    return ["_".join(f"{lab}{fmt(p[k])}" for lab, k in zip(labels, keys)) for p in points_values]


class Sweep:
    """A validated sweep: the base scene and its points (see the module docstring)."""

    def __init__(self, base: Scene, points: list[Point], fixed: dict, source: str = ""):
        self.base, self.points, self.fixed, self.source = base, points, fixed, source

    @classmethod
    def load(cls, path) -> "Sweep":
        """Read a sweep file (TOML, ``docs/sweeps.md``); a relative ``base`` scene is found
        beside it. Raises SceneError listing every problem."""
        path = Path(path)
        try:
            text = path.read_text()
            data = tomllib.loads(text)
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError) as e:
            raise SceneError([("sweep", str(path), f"cannot be read as TOML: {e}")]) from None
        return cls.from_dict(data, root=path.parent, source=text)

    @classmethod
    def from_dict(cls, data: dict, root=Path("."), source: str = "") -> "Sweep":
        """Build and validate a sweep from the mapping of a sweep file.

        Parameters
        ----------
        data : dict
            The keys ``base``, ``mode``, ``parameters``, ``set`` (``docs/sweeps.md``).
        root : pathlib.Path
            Folder a relative ``base`` scene path is taken from.
        source : str
            The sweep file's text, kept with the runs' summary.
        """
        problems: list = []
        unknown = set(data) - {"base", "mode", "parameters", "set"}
        for key in sorted(unknown):
            problems.append((key, data[key], "unknown sweep key; allowed: base, mode, parameters, set"))
        base_spec = data.get("base")
        base = None
        if not isinstance(base_spec, str):
            problems.append(("base", base_spec, "needed: a built-in scene name or a scene file path"))
        else:
            try:
                candidate = Path(root) / base_spec
                base = Scene.load(str(candidate) if candidate.exists() else base_spec)
            except SceneError as e:
                problems += [(f"base: {f}" if f else "base", v, a) for f, v, a in e.problems]
        mode = data.get("mode", "product")
        if mode not in MODES:
            problems.append(("mode", mode, f"allowed: {', '.join(MODES)}"))
        params = data.get("parameters")
        if not isinstance(params, dict) or not params:
            problems.append(("parameters", params, "needed: a table of dotted scene fields, each with a list of values"))
            params = {}
        for key, values in params.items():
            if not isinstance(values, list) or not values:
                problems.append((f"parameters.{key}", values, "must be a non-empty list of values"))
        lists = {k: v for k, v in params.items() if isinstance(v, list) and v}
        if mode == "zip" and len({len(v) for v in lists.values()}) > 1:
            problems.append(("parameters", {k: len(v) for k, v in lists.items()}, "mode = \"zip\" needs lists of one length"))
        fixed = data.get("set", {})
        if not isinstance(fixed, dict):
            problems.append(("set", fixed, "must be a table of dotted scene fields and values"))
            fixed = {}
        if problems or base is None:
            raise SceneError(problems)
        keys = list(lists)
        combos = list(product(*lists.values())) if mode == "product" else list(zip(*lists.values()))
        values = [dict(zip(keys, c)) for c in combos]
        points = [Point(name, v) for name, v in zip(_names(values), values)]
        sweep = cls(base, points, dict(fixed), source)
        for point in points:  # every point validated before anything runs
            try:
                sweep.scene(point, Path("."))
            except SceneError as e:
                problems += [(f"[{point.label()}] {f}" if f else f"[{point.label()}]", v, a) for f, v, a in e.problems]
        if problems:
            raise SceneError(problems)
        return sweep

    def scene(self, point: Point, directory: Path) -> Scene:
        """The point's scene, writing to ``DIR/NAME.h5``."""
        data = self.base.to_dict()
        problems: list = []
        for k, v in self.fixed.items():
            _set(data, k, v, problems, "set.")
        for k, v in point.values.items():
            _set(data, k, v, problems, "parameters.")
        if problems:
            raise SceneError(problems)
        data["output"]["path"] = str(Path(directory) / f"{point.name}.h5")
        return Scene.from_dict(data, name=point.name)


# ---- running ----------------------------------------------------------------------------------
def _run_point(scene_toml: str, path: str, threads: int) -> dict:
    """Run (or resume) one point in a worker; never raises: failures come back as a state."""
    from . import set_num_threads
    from .reproduce import run_status
    from .simulation import Simulation

    t0 = time.perf_counter()
    try:
        set_num_threads(threads)
        scene = Scene.from_toml(scene_toml)
        state = run_status(Path(path), scene.time.total_steps())
        if state == "finished":
            return {"state": "finished", "seconds": 0.0}
        Simulation(scene, output=path, resume=state == "partial", overwrite=state == "unreadable",
                   cache_dir=None).run()
        return {"state": "finished", "seconds": time.perf_counter() - t0}
    except Exception as e:  # recorded in sweep.json; the other points go on
        return {"state": "failed", "error": f"{type(e).__name__}: {e}", "seconds": time.perf_counter() - t0}


def local_cluster_shape(cores: int | None = None, threads_per_run: int = 1) -> tuple[int, int]:
    """(workers, threads per worker) for a local cluster: one run per worker process."""
    cores = cores or os.cpu_count() or 1
    threads = max(1, min(threads_per_run, cores))
    return max(1, cores // threads), threads


def run(sweep: Sweep, directory, scheduler: str | None = None, workers: int | None = None,
        threads_per_run: int = 1, stream=sys.stderr) -> dict:
    """Run every unfinished point of ``sweep`` into ``directory``; returns ``{name: state}``.

    ``scheduler``: the address of a running ``dask.distributed`` scheduler; without it a local
    cluster of ``workers`` processes (default: the machine's cores / ``threads_per_run``) is
    started and stopped.
    """
    try:
        from distributed import Client, LocalCluster, as_completed
    except ModuleNotFoundError:
        raise ModuleNotFoundError('sweeps run on dask.distributed: pip install "activefiber[sweep]"') from None
    from .reproduce import run_status

    directory = Path(directory)
    (directory / "scenes").mkdir(parents=True, exist_ok=True)
    if sweep.source:
        (directory / "sweep.toml").write_text(sweep.source)
    record = _load_record(directory)
    scenes = {}
    for p in sweep.points:
        text = sweep.scene(p, directory).to_toml()
        (directory / "scenes" / f"{p.name}.toml").write_text(text)
        scenes[p.name] = text
        state = run_status(directory / f"{p.name}.h5", sweep.scene(p, directory).time.total_steps())
        entry = record.setdefault(p.name, {})
        entry.update(values=p.values, state="finished" if state == "finished" else entry.get("state", "pending"))
    _save_record(directory, record)
    todo = [p for p in sweep.points if record[p.name]["state"] != "finished"]
    for p in sweep.points:
        if record[p.name]["state"] == "finished":
            stream.write(f"{p.name}: finished, skipped\n")
    if todo:
        n_workers, threads = local_cluster_shape(threads_per_run=threads_per_run)
        if workers:
            n_workers = workers
        cluster = None if scheduler else LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                                      dashboard_address=None)
        client = Client(scheduler or cluster)
        try:
            futures = {client.submit(_run_point, scenes[p.name], str(directory / f"{p.name}.h5"), threads,
                                     key=f"activefiber-{p.name}-{time.time_ns()}", pure=False): p for p in todo}
            for p in todo:
                record[p.name]["state"] = "running"
            _save_record(directory, record)
            done = 0
            for fut in as_completed(futures):
                p = futures[fut]
                try:
                    result = fut.result()
                except Exception as e:  # noqa: BLE001 -- its worker died more often than dask retries a task
                    result = {"state": "failed", "error": f"{type(e).__name__}: {e}", "seconds": math.nan}
                done += 1
                record[p.name].update(result)
                _save_record(directory, record)
                extra = f": {result['error']}" if result["state"] == "failed" else ""
                stream.write(f"[{done}/{len(todo)}] {p.name}: {result['state']} after {result['seconds']:.0f} s{extra}\n")
                stream.flush()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    write_summary(sweep, directory, record)
    return {name: entry["state"] for name, entry in record.items() if name in {p.name for p in sweep.points}}


def _load_record(directory: Path) -> dict:
    path = directory / "sweep.json"
    if path.exists():
        try:
            return json.loads(path.read_text())["points"]
        except (ValueError, KeyError):
            pass
    return {}


def _save_record(directory: Path, record: dict) -> None:
    tmp = directory / "sweep.json.tmp"
    tmp.write_text(json.dumps({"points": record}, indent=1, default=str))
    tmp.replace(directory / "sweep.json")


def write_summary(sweep: Sweep, directory, record: dict | None = None) -> Path:
    """``DIR/summary.csv``: per point its parameters, state, and for each diagnostic the final
    value and the time average over the frames (empty for runs without frames)."""
    import numpy as np

    from .output import open_run

    directory = Path(directory)
    record = record if record is not None else _load_record(directory)
    rows, diag_names = [], []
    for p in sweep.points:
        row = {"name": p.name, **p.values, "state": record.get(p.name, {}).get("state", "pending")}
        path = directory / f"{p.name}.h5"
        if path.exists():
            try:
                with open_run(path) as r:
                    row["frames"], row["t_final"] = r.frames, float(r.times[-1]) if r.frames else math.nan
                    for name in r.names("diagnostics"):
                        v = r.diagnostic(name)
                        if name not in diag_names:
                            diag_names.append(name)
                        row[f"{name}_final"] = float(v[-1]) if len(v) else math.nan
                        row[f"{name}_mean"] = float(np.nanmean(v)) if len(v) and np.isfinite(v).any() else math.nan
            except (OSError, ValueError):
                pass
        rows.append(row)
    columns = ["name", *(sweep.points[0].values if sweep.points else []), "state", "frames", "t_final"]
    columns += [f"{d}_{kind}" for d in diag_names for kind in ("final", "mean")]
    out = directory / "summary.csv"
    with out.open("w", newline="") as f:
        w = csv.DictWriter(f, columns, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return out


def run_files(directory) -> list[Path]:
    """The run files of a sweep directory's finished points (for ``activefiber figures DIR``)."""
    directory = Path(directory)
    record = _load_record(directory)
    return [directory / f"{name}.h5" for name, e in record.items() if e.get("state") == "finished"]
