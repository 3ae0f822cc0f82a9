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


def _cmd_stability(args) -> int:
    """Growth rates of the coaligned fiber–suspension state for each (β, D_R) given."""
    import numpy as np

    from . import stability

    opts = dict(sigma_a=args.sigma_a, sigma_b=args.sigma_b, D_T=args.D_T, E=args.E, k=args.k)
    khat = np.asarray(args.khat, dtype=float)
    if args.normalize:
        khat = khat / np.linalg.norm(khat)
    try:
        rates = stability.growth_map(args.beta, args.D_R, khat, **opts)
        grid = np.meshgrid(args.beta, args.D_R, indexing="ij")
        spectra = stability.spectrum(*grid, khat, **opts) if args.spectrum else None
    except ValueError as err:
        print(f"activefiber stability: {err}", file=sys.stderr)
        return 2
    print(f"Linear stability, khat = {khat.tolist()}, " + ", ".join(f"{k} = {v:g}" for k, v in opts.items()))
    print(f"isotropic threshold D_R = {stability.isotropic_threshold(args.sigma_b):.6g}")
    print("| beta | D_R | xi | growth rate |")
    print("|---:|---:|---:|---:|")
    for i, beta in enumerate(args.beta):
        for j, d_r in enumerate(args.D_R):
            xi = float(stability.xi_of(beta, d_r))
            print(f"| {beta:g} | {d_r:g} | {xi:.6g} | {rates[i, j]:.12g} |")
    if args.spectrum:
        for i, beta in enumerate(args.beta):
            for j, d_r in enumerate(args.D_R):
                eigs = " ".join(f"{z.real:+.6g}{z.imag:+.6g}j" for z in spectra[i, j])
                print(f"spectrum beta={beta:g} D_R={d_r:g}: {eigs}")
    return 0


def _build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="activefiber", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="a short demonstration of the grid solvers")
    demo.add_argument("--sizes", type=int, nargs="+", default=[16, 32, 64])
    demo.set_defaults(func=_cmd_demo)
    stab = sub.add_parser("stability", help="growth rates of the coaligned fiber-suspension state")
    stab.add_argument("--beta", type=float, nargs="+", required=True, help="alignment strength(s) β")
    stab.add_argument("--D-R", dest="D_R", type=float, nargs="+", required=True, help="rotational diffusivity")
    stab.add_argument("--khat", type=float, nargs=3, default=[0.0, 0.0, 1.0], help="unit wave direction")
    stab.add_argument("--normalize", action="store_true", help="scale --khat to unit length")
    stab.add_argument("--sigma-a", dest="sigma_a", type=float, default=-1.0, help="sign of α (-1: pushers)")
    stab.add_argument("--sigma-b", dest="sigma_b", type=float, default=0.0, help="constraint stress σ_b")
    stab.add_argument("--D-T", dest="D_T", type=float, default=0.0, help="translational diffusivity")
    stab.add_argument("--E", type=float, default=0.0, help="fiber bending modulus")
    stab.add_argument("--k", type=float, default=1.0, help="wavenumber |k|")
    stab.add_argument("--spectrum", action="store_true", help="also print all eigenvalues")
    stab.set_defaults(func=_cmd_stability)
    return p


def main(argv=None) -> int:
    args = _build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
