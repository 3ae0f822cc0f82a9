"""The portable wheel (baseline x86-64) against a ``target-cpu=native`` build of the same code,
side by side on the step benchmark; writes ``results/wheel_cpu.md``.

Each wheel is unpacked into its own folder (``pip install --no-deps --target``) and put first on
``PYTHONPATH`` of a child process running one configuration of ``step.py`` (its ``--one``
mode: setup, warm-up, best of its batches). Each round runs every configuration once per build,
alternating which build goes first, so both see the same load; the table gives each build's
best round and the ratio of the bests, with the per-phase times of those rounds.

Usage: ``python benchmarks/wheel_cpu.py BASELINE NATIVE [--rounds 3] [--threads 2]``, each a wheel
or a folder holding a built ``activefiber`` package
(build the two with ``maturin build --release --out DIR``, the second with
``RUSTFLAGS="-C target-cpu=native"``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import header, table, write

STEP = Path(__file__).with_name("step.py")
PHASES = ("transforms", "closure", "spreading", "constrained", "fiber", "pointwise")


def unpack(wheel: Path, into: Path) -> Path:
    """The folder to put on PYTHONPATH: the wheel unpacked into ``into``, or ``wheel`` itself
    when it is a folder already holding the ``activefiber`` package with its engine."""
    if wheel.is_dir():
        return wheel
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(into), str(wheel)],
                   check=True)
    return into


def one(site: Path, kind: str, n: int, threads: int, steps: int, cache: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(site))
    code = ("import activefiber._engine as e, sys; "
            f"sys.exit(0 if e.__file__.startswith({str(site)!r}) else 'engine imported from ' + e.__file__)")
    subprocess.run([sys.executable, "-c", code], env=env, check=True)
    out = subprocess.run([sys.executable, str(STEP), "--one", kind, str(n), str(threads), str(steps), cache],
                         env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-2000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("baseline", type=Path)
    ap.add_argument("native", type=Path)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--periodic", type=int, nargs="*", default=[64])
    ap.add_argument("--sphere", type=int, nargs="*", default=[32])
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="wheel-cpu-"))
    sites = {"baseline": unpack(args.baseline, tmp / "baseline"), "native": unpack(args.native, tmp / "native")}
    cache = str(tmp / "cache")
    configs = [("periodic", n) for n in args.periodic] + [("sphere", n) for n in args.sphere]
    best: dict = {}
    spread: dict = {}
    load_start = os.getloadavg()[0]
    for r in range(args.rounds):
        for kind, n in configs:
            order = list(sites) if r % 2 == 0 else list(reversed(sites))
            for build in order:
                res = one(sites[build], kind, n, args.threads, args.steps, cache)
                print(f"round {r} {kind} n={n} {build}: {1e3 * res['per_step']:.2f} ms/step", file=sys.stderr)
                key = (kind, n, build)
                spread.setdefault(key, []).append(1e3 * res["per_step"])
                if key not in best or res["per_step"] < best[key]["per_step"]:
                    best[key] = res
    rows = []
    for kind, n in configs:
        b = best[(kind, n, "baseline")]
        for build, label in (("baseline", "baseline x86-64"), ("native", "target-cpu=native")):
            res, seen = best[(kind, n, build)], spread[(kind, n, build)]
            rows.append([kind, n, label, 1e3 * res["per_step"]] + [1e3 * res["phases"].get(p, 0.0) for p in PHASES]
                        + [f"{min(seen):.0f}–{max(seen):.0f}", res["per_step"] / b["per_step"]])
    notes = (f"Wheels: {args.baseline.name} (baseline) and {args.native.name} (`-C target-cpu=native`), "
             f"{args.threads} threads, {args.rounds} rounds alternating which build runs first; each entry is the "
             f"build's best round (each round itself the best of step.py's batches of {args.steps} steps). "
             "Periodic: the `periodic-suspension` scene; sphere: step.py's paper scene (β = 0.2, φ = 0.15). "
             "'rounds' is the range of the build's round results (the load's spread); 'ratio' is the best time "
             f"per step over the baseline build's. Load average at the start: {load_start:.1f}.")
    text = header("Portable wheel against target-cpu=native", notes) + f"- threads: {args.threads}\n\n" + table(
        ["scene", "n", "build", "ms/step"] + [f"{p} ms" for p in PHASES] + ["rounds ms", "ratio"], rows)
    write("wheel_cpu", text)


if __name__ == "__main__":
    main()
