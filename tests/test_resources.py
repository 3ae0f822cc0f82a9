"""Requests whose size follows from user input are refused with a MemoryError before anything
is allocated, at every entry point (the Rust allocator aborts the process instead of raising).

Each case runs in its own process with its address space capped at 8 GB: a request that slipped
past the check would abort it (a failed allocation), which fails the test by its exit code
instead of swapping the machine. The expected size is computed here from the arrays the call
would have to hold, independently of the package's estimate, and the message must name it.
"""

import json
import subprocess
import sys
import textwrap

import pytest

N_HUGE = 2**14  # one float64 field of 2^14 cells per side is 35 TB

CASES = {
    # entry point: (code, bytes the call needs at least, what the message names)
    "grid.nodes": (f"PeriodicGrid({N_HUGE}, 1.0).nodes('center')", 24.0 * N_HUGE**3, f"nodes of a {N_HUGE}³ grid"),
    "grid.spread 4096": ("PeriodicGrid(4096, 1.0).spread(np.zeros((1, 3)), np.ones(1))", 8.0 * 4096**3, "4096³ grid"),
    "grid.spread 2**22": ("PeriodicGrid(2**22, 1.0).spread(np.zeros((1, 3)), np.ones(1))", 8.0 * 2.0**66, "4194304³ grid"),
    "grid.interpolate": (f"PeriodicGrid({N_HUGE}, 1.0).interpolate(np.zeros((2, 2, 2)), np.zeros((1, 3)))",
                         8.0 * N_HUGE**3, f"{N_HUGE}³ grid"),
    "ib.Spreader": (f"Spreader(PeriodicGrid({N_HUGE}, 1.0), 'faces')", 8.0 * N_HUGE**3, f"{N_HUGE}³ grid"),
    "fiber.random_conformation": ("fiber.random_conformation(10**12, 0.01)", 24.0 * 10**12, "M = 1000000000000 segments"),
    "fiber.random_conformations": ("fiber.random_conformations([10**12, 10], 0.01)", 24.0 * 10**12, "points"),
    "_engine.fiber_random_walk": ("_engine.fiber_random_walk(10**12, 0.01, 1.0, 0)", 24.0 * 10**12, "segments"),
    "_engine.fiber_random_walks": ("_engine.fiber_random_walks([10**12], 0.01, 1.0, 0)", 24.0 * 10**12, "points"),
    "_engine.require_memory": ("_engine.require_memory(1e15, 'a petabyte')", 1e15, "a petabyte"),
}

PROBE = textwrap.dedent(r'''
    import json, resource, sys
    resource.setrlimit(resource.RLIMIT_AS, (8 << 30, 8 << 30))
    import numpy as np
    from activefiber import _engine, fiber
    from activefiber.grid import PeriodicGrid
    from activefiber.ib import Spreader
    try:
        eval(sys.argv[1])
        print(json.dumps({"raised": None}))
    except Exception as e:
        print(json.dumps({"raised": type(e).__name__, "message": str(e)}))
''')


@pytest.mark.parametrize("name", CASES)
def test_a_request_of_terabytes_is_a_memory_error_naming_it(name):
    code, needed, what = CASES[name]
    out = subprocess.run([sys.executable, "-c", PROBE, code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, f"the process died ({out.returncode}): {out.stderr[-2000:]}"
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["raised"] == "MemoryError", result
    msg = result["message"]
    assert what in msg and "more than the" in msg and "this machine has available" in msg, msg
    gb = float(msg.split(" needs ")[1].split(" GB")[0])
    assert gb >= 0.995 * needed / 1e9, (gb, needed)  # shown to three digits


def test_the_python_layer_uses_the_engines_check():
    from activefiber import _engine
    from activefiber._resources import SHARE, available_memory, require_memory

    assert SHARE == _engine.MEMORY_SHARE
    avail = available_memory()
    require_memory(0.5 * SHARE * avail, "half of what is allowed")  # below the share: no error
    with pytest.raises(MemoryError, match="twice what is allowed needs"):
        require_memory(2.0 * SHARE * avail, "twice what is allowed")
