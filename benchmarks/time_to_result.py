"""Time to result: a paper scene at n = 64 to t = 100 with the implicit fiber scheme.

Runs the built-in `paper-beta0.2` (n = 64) with `time.fiber_scheme = "implicit"` and dt = 0.05
(2000 steps, C = 356 h²/K, below the scheme's limit of 400) through `activefiber run`, on the
given number of threads, and records the wall time of the whole command (build with the
sphere's factors from the cache, fiber relaxation, stepping, output). The first run of a new dt
forms the Helmholtz factor for its κ = D_T dt; run once before timing, or pass --warm.

Usage: python benchmarks/time_to_result.py [--threads 2] [--warm]
Writes results/time_to_result.md. The accuracy this dt costs is in work_precision_long.md.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import header, table, write


def scene_file(directory: Path) -> Path:
    from activefiber import Scene

    d = Scene.builtin("paper-beta0.2").to_dict()
    d["time"].update(dt=0.05, t_end=100.0, fiber_scheme="implicit")
    d["output"].update(path=str(directory / "run.h5"), every=20, checkpoint_every=200)
    path = directory / "paper-beta0.2-implicit.toml"
    path.write_text(Scene.from_dict(d, name="paper-beta0.2").to_toml())
    return path


def timed_run(toml: Path, threads: int) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "activefiber", "run", str(toml), "--threads", str(threads), "--overwrite", "-q"],
                   check=True)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--warm", action="store_true", help="run once untimed first (forms and caches the factors)")
    args = ap.parse_args()
    directory = Path(tempfile.mkdtemp())
    toml = scene_file(directory)
    if args.warm:
        timed_run(toml, args.threads)
    wall = timed_run(toml, args.threads)
    rows = [["paper-beta0.2, implicit, dt = 0.05", 64, 2000, args.threads, f"{wall:.0f}", f"{wall / 60:.1f}"]]
    notes = ("The whole `activefiber run` command to t = 100 (sphere factors from the cache, fiber relaxation, "
             "2000 steps, frames every Δt = 1 and checkpoints). The explicit scheme needs 20 000 steps at "
             "dt = 0.005 for the same scene (docs/reproduction.md: 1.8-2.5 h per run on one thread with other "
             "work). The implicit scheme's fiber statistics differ from the explicit ones: "
             "results/work_precision_long.md.")
    write("time_to_result", header("Time to result: the n = 64 paper scene to t = 100, implicit fiber scheme", notes)
          + "\n" + table(["scene", "n", "steps", "threads", "wall (s)", "wall (min)"], rows))


if __name__ == "__main__":
    main()
