"""Memory the machine can give, checked before a large allocation.

Allocations the machine cannot hold abort the process (the Rust allocator does not return an
error) or push it into swap for minutes; so requests whose size follows from user input (grid
sides, point counts, a scene's fields) are compared with the memory available first and refused
with a `MemoryError` that names the request. The sphere's boundary matrices have their own check
in the engine (`activefiber_sphere::available_memory`).
"""

from __future__ import annotations

import math

#: Fraction of the available memory one request may take (the engine's ``MEMORY_SHARE``).
SHARE = 0.9


def available_memory() -> int | None:
    """``MemAvailable`` of ``/proc/meminfo`` in bytes, or None where it is unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def boundary_matrix_bytes_at_least(radius: float, spacing_h: float, inset_h: float, h: float,
                                   helmholtz_levels: int = 1, markers: str = "fibonacci") -> float:
    """A lower bound on the bytes of a sphere's dense boundary matrices (at least ten float64
    matrices of markers² entries, plus half of one for each Q factor of an adaptive step's
    extra levels), counting markers as if each covered an area of 2 (spacing h)², more than the
    engine's; the symmetric marker set's 8 blocks hold 1/8 of that. Scene validation refuses with
    it, naming the field, before the engine is called, and never refuses a scene the engine would
    accept."""
    spacing, r = spacing_h * h, radius - inset_h * h
    count = 4.0 * math.pi * r * r / (2.0 * spacing * spacing) if spacing * spacing > 0 else math.inf
    blocks = 8.0 if markers == "symmetric" else 1.0
    return (80.0 + 4.0 * (helmholtz_levels - 1)) * count * count / blocks


def require_memory(nbytes: float, what: str) -> None:
    """Raise MemoryError if ``nbytes`` exceed :data:`SHARE` of the available memory: the
    engine's check (``_engine.require_memory``), which every binding allocation sized by user
    input makes, so that the threshold and the message are one."""
    from . import _engine

    _engine.require_memory(float(nbytes), what)
