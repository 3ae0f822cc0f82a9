"""Instructions per point of the closure kernel, per stage; writes results/closure_instructions.md.

Timings on a shared virtual machine drift by tens of percent from minute to minute, so a change
to the kernel worth 5% cannot be seen in them. Instruction counts are exact and repeatable: this
script runs the `timing` example once (`REPS=1`) under `valgrind --tool=callgrind` on the shipped
table, attributes every instruction executed in the field kernel to its stage through the inline
frames of its address (`addr2line -i -f`, on a build with line tables in `target/instr`), and
divides by the points evaluated. Fewer instructions is not always faster (a division costs more
than an add), but a stage that grows is a regression to explain.

Usage: python benchmarks/closure_instructions.py [--runs RUN.h5 ...]   (needs valgrind, binutils)
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from _common import header, table, write
from closure import latest_q

from activefiber.closure import Table

ROOT = Path(__file__).resolve().parents[1]
TARGET = ROOT / "target" / "instr"
# Stages by the function called from the kernel's block loop (`chunk`) that an instruction was
# inlined from: the outermost inline frame inside `chunk`, looking through the containers
# `moments_block` (its stages are listed separately), `array` and closures.
STAGES = [
    ("field loads and stores", re.compile(r"^(load|store)\b")),
    ("eigen-decomposition", re.compile(r"^sym_eigen")),
    ("projection onto the simplex", re.compile(r"^project")),
    ("patch lookup", re.compile(r"^locate\b")),
    ("table sums", re.compile(r"^sums\b")),
    ("moments from the sums", re.compile(r"^assemble\b")),
    ("contraction and rotation back", re.compile(r"^contract_frame\b")),
]
CONTAINERS = re.compile(r"^(moments_block\b|array\b|\{+closure)")
OTHER = "block loop and masks"


def build() -> Path:
    env = {**os.environ, "CARGO_TARGET_DIR": str(TARGET), "CARGO_PROFILE_RELEASE_DEBUG": "line-tables-only"}
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "activefiber-closure", "--example", "timing"],
                   cwd=ROOT, env=env, check=True)
    return TARGET / "release" / "examples" / "timing"


def kernel_costs(callgrind_out: Path) -> collections.Counter:
    """Instructions per address inside the field kernel (`chunk_dispatch`), from a callgrind
    file written with `--dump-instr=yes` (positions `instr line`, compressed names)."""
    names, fn, last, skip = {}, None, 0, False
    costs = collections.Counter()

    def number(t):
        return int(t, 16) if t.startswith("0x") else int(t)

    for line in callgrind_out.read_text().splitlines():
        if line.startswith("cfn="):  # a name may first be defined where it is called
            m = re.match(r"cfn=\((\d+)\)(?: (.*))?", line)
            if m[2]:
                names[m[1]] = m[2]
        if line.startswith("fn="):
            m = re.match(r"fn=\((\d+)\)(?: (.*))?", line)
            if m[2]:
                names[m[1]] = m[2]
            fn = names.get(m[1])
            continue
        if line.startswith("calls="):
            skip = True  # the next cost line is the call's inclusive cost
            continue
        if not line or line[0] not in "0123456789+-*":
            continue
        parts = line.split()
        a = parts[0]
        last = last + number(a[1:]) if a[0] == "+" else last - number(a[1:]) if a[0] == "-" else last if a == "*" else number(a)
        if skip:
            skip = False
            continue
        if fn and "chunk_dispatch" in fn and len(parts) == 3:
            costs[last] += int(parts[2])
    return costs


def by_stage(binary: Path, costs: collections.Counter) -> collections.Counter:
    addrs = sorted(costs)
    out = subprocess.run(["addr2line", "-a", "-i", "-f", "-C", "-e", str(binary)] + [hex(a) for a in addrs],
                         capture_output=True, text=True, check=True).stdout.splitlines()
    frames, current = {}, None
    for line in out:
        if line.startswith("0x"):
            current = int(line, 16)
            frames[current] = []
        elif not re.match(r".*:\d+|.*:\?", line):
            frames[current].append(line)  # a function name (the other lines are file:line)
    stages = collections.Counter()
    for a, c in costs.items():
        chain = frames.get(a, [])[::-1]  # outermost first
        inside = next((chain[i + 1:] for i, f in enumerate(chain) if f.startswith("chunk<")), [])
        called = next((f for f in inside if not CONTAINERS.search(f)), None)
        stage = next((name for name, pat in STAGES if called and pat.search(called)), OTHER)
        stages[stage] += c
    return stages


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", nargs="*", default=[])
    args = ap.parse_args()
    binary = build()
    tmp = Path(tempfile.mkdtemp())
    shipped = Table.load()
    table_file = tmp / "table.bin"
    np.concatenate([[len(shipped.r_breaks), len(shipped.s_breaks), shipped.degree], shipped.r_breaks,
                    shipped.s_breaks, shipped.coeffs.ravel()]).astype("<f8").tofile(table_file)
    fields = [("synthetic (2^14 points)", None, 1 << 14)]
    for r in args.runs:
        q = latest_q(r)
        path = tmp / (Path(r).stem + ".bin")
        q.astype("<f8").tofile(path)
        fields.append((f"`{Path(r).name}` ({q.shape[1]}³)", path, q[0].size))
    columns = {}
    for name, path, points in fields:
        out = tmp / "callgrind.out"
        env = {**os.environ, "REPS": "1", "TABLEFILE": str(table_file), **({"QFILE": str(path)} if path else {})}
        subprocess.run(["valgrind", "--tool=callgrind", "--dump-instr=yes", f"--callgrind-out-file={out}", str(binary)],
                       env=env, capture_output=True, check=True)
        stages = by_stage(binary, kernel_costs(out))
        calls = 2  # the example runs the kernel once on 1 thread and once on 2
        columns[name] = {s: c / (calls * points) for s, c in stages.items()}
        print(name, {s: round(v, 1) for s, v in columns[name].items()}, flush=True)
    order = [name for name, _ in STAGES] + [OTHER]
    rows = [[stage] + [f"{columns[f].get(stage, 0.0):.1f}" for f, _, _ in fields] for stage in order]
    rows.append(["**total**"] + [f"**{sum(columns[f].values()):.1f}**" for f, _, _ in fields])
    notes = ("Instructions executed per point by the field kernel (`contract`, one A field, AVX2 and FMA: "
             "a vector instruction serves 4 points), by stage, on the shipped table; from callgrind, exact "
             "and repeatable, unlike this machine's timings. Stages by the function owning each "
             "instruction (see the script).")
    write("closure_instructions", header("Closure kernel: instructions per point by stage", notes) + "\n"
          + table(["stage"] + [f for f, _, _ in fields], rows))


if __name__ == "__main__":
    main()
