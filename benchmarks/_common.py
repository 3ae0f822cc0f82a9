"""Shared helpers of the benchmark scripts: timing, machine header, markdown tables."""

from __future__ import annotations

import datetime as _dt
import os
import platform
import subprocess
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def wall_times(f, repeats: int = 5, warmup: int = 1) -> list[float]:
    """Wall times of ``repeats`` calls of ``f()`` after ``warmup`` calls, sorted."""
    for _ in range(warmup):
        f()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return sorted(times)


def median_time(f, repeats: int = 5, warmup: int = 1) -> float:
    """Median wall time of ``f()`` over ``repeats`` calls after ``warmup`` calls."""
    times = wall_times(f, repeats, warmup)
    return times[len(times) // 2]


def best_time(f, repeats: int = 5, warmup: int = 1) -> float:
    """Shortest wall time of ``f()`` over ``repeats`` calls after ``warmup`` calls (on a shared
    machine the least disturbed call)."""
    return wall_times(f, repeats, warmup)[0]


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def header(title: str, notes: str = "") -> str:
    """Markdown header with machine, cores and date."""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).parent).stdout.strip()
    except OSError:
        rev = "?"
    lines = [
        f"# {title}",
        "",
        f"- date: {_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- machine: {cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        f"- code: git {rev or '?'}",
        f"- load average when written: {os.getloadavg()[0]:.1f} (other work on the 2 cores slows every column)",
    ]
    if notes:
        lines += ["", notes]
    return "\n".join(lines) + "\n"


def table(columns: list[str], rows: list[list]) -> str:
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.3g}" if (abs(v) < 1e-2 or abs(v) >= 1e4) and v != 0 else f"{v:.3f}"
        return str(v)

    out = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    out += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]
    return "\n".join(out) + "\n"


def write(name: str, text: str) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.md"
    path.write_text(text)
    print(text)
    print(f"wrote {path}")
    return path
