"""Smoke test of an installed activefiber wheel, run from outside the source tree.

Checks that ``activefiber`` and its compiled engine load from the installed package (not from
a source checkout), that the engine is the stable-ABI (abi3) build, and that a tiny version of
the built-in ``quickstart`` scene (n = 16, four steps) runs to a run file whose frames, times
and fiber length are the ones the scene asks for. Exits non-zero on the first failure.

    python .ci/smoke_wheel.py
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

import activefiber
from activefiber import Scene, Simulation, _engine, open_run

SOURCE = Path(__file__).resolve().parents[1] / "python"
LENGTH, STEPS, EVERY, DT = 3.0, 4, 2, 0.01


def check(ok: bool, what: str) -> None:
    if not ok:
        sys.exit(f"smoke test failed: {what}")


def main() -> None:
    engine = Path(_engine.__file__).resolve()
    check(not engine.is_relative_to(SOURCE), f"the engine was imported from the source tree ({engine})")
    check(sys.platform == "win32" or ".abi3." in engine.name, f"{engine.name} is not an abi3 build")
    with tempfile.TemporaryDirectory() as tmp:
        d = Scene.builtin("quickstart").to_dict()
        d["domain"].update(n=16, length=4.0)
        d["time"].update(steps=STEPS, t_end=0.0, dt=DT)
        d["fiber"].update(relax_steps=10, length=LENGTH)
        d["output"].update(path=str(Path(tmp) / "smoke.h5"), every=EVERY, checkpoint_every=STEPS)
        path = Simulation(Scene.from_dict(d, name="smoke"), cache_dir=Path(tmp) / "cache", progress=False).run()
        with open_run(path) as run:
            times, fiber = np.asarray(run.times), np.asarray(run.fiber)
    check(np.allclose(times, DT * np.arange(0, STEPS + 1, EVERY), rtol=0, atol=1e-12), f"frame times {times}")
    check(bool(np.isfinite(fiber).all()), "the fiber's points are not finite")
    arc = np.linalg.norm(np.diff(fiber[-1], axis=0), axis=1).sum()
    check(abs(arc - LENGTH) < 0.05 * LENGTH, f"fiber length {arc:.4f}, scene asks for {LENGTH}")
    print(f"activefiber {activefiber.__version__} wheel OK: {engine.name}, {len(times)} frames, "
          f"fiber length {arc:.4f} (scene: {LENGTH})")


if __name__ == "__main__":
    main()
