"""The ``activefiber`` command line: a thin layer over the Python API.

Each subcommand is a function ``_cmd_NAME(args)`` registered in ``_build_parser``.
"""

from __future__ import annotations

import argparse
import sys
import time


def _cmd_demo(args) -> int:
    """Solve a manufactured periodic Stokes problem at a few sizes: error, order and time."""
    import numpy as np

    from .grid import PeriodicGrid

    def fields(g):
        xs = [g.nodes(k) for k in ("face_x", "face_y", "face_z")]
        x, y, z = (xs[0][..., i] for i in range(3))
        u = [np.cos(x) * np.sin(y), None, None]
        f = [2 * np.cos(x) * np.sin(y)]
        x, y, z = (xs[1][..., i] for i in range(3))
        u[1] = -np.sin(x) * np.cos(y)
        f.append(-2 * np.sin(x) * np.cos(y))
        x, y, z = (xs[2][..., i] for i in range(3))
        u[2] = np.sin(x + y)
        f.append(2 * np.sin(x + y))
        return np.ascontiguousarray(np.stack(f)), np.stack(u)

    print("Periodic Stokes solve on the MAC grid, manufactured solution (box side 2π)")
    print(f"{'n':>5} {'max error':>12} {'order':>6} {'seconds':>9}")
    prev = None
    for n in args.sizes:
        g = PeriodicGrid(n, 2 * np.pi)
        f, exact = fields(g)
        g.solve_stokes(f)  # warm-up builds the plans
        t0 = time.perf_counter()
        u, _ = g.solve_stokes(f)
        dt = time.perf_counter() - t0
        err = float(np.max(np.abs(u - exact)))
        order = "" if prev is None else f"{np.log(prev[1] / err) / np.log(n / prev[0]):.2f}"
        print(f"{n:>5} {err:>12.3e} {order:>6} {dt:>9.4f}")
        prev = (n, err)
    return 0


def _build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="activefiber", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="a short demonstration of the grid solvers")
    demo.add_argument("--sizes", type=int, nargs="+", default=[16, 32, 64])
    demo.set_defaults(func=_cmd_demo)
    return p


def main(argv=None) -> int:
    args = _build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
