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


def _cmd_run(args) -> int:
    """Run a scene (a built-in name or a TOML file) into an HDF5 run file."""
    from . import set_num_threads
    from .errors import NumericalError, SceneError
    from .output import OutputExistsError
    from .scene import Scene
    from .simulation import Simulation
    from .xdmf import path_to_open

    if args.threads:
        try:
            set_num_threads(args.threads)
        except ValueError as e:  # out of range: a usage error, named as the option
            print(f"activefiber: --threads {args.threads}: {str(e).split('; ', 1)[-1]}", file=sys.stderr)
            return 2
    try:
        scene = Scene.load(args.scene)
        sim = Simulation(scene, output=args.output, resume=args.resume, overwrite=args.overwrite,
                         progress=not args.quiet)
        print(f"activefiber: scene {scene.name!r}, {scene.time.total_steps()} steps -> {sim.path}",
              file=sys.stderr)
        t0 = time.perf_counter()
        path = sim.run()
    except (SceneError, OutputExistsError, FileNotFoundError) as e:
        print(f"activefiber: {e}", file=sys.stderr)
        return 2
    except (ValueError, OSError, MemoryError) as e:
        # expected failures: a run file of another scene, without checkpoint, not a run file, an
        # output path that cannot be written, matrices larger than the machine's memory
        if args.debug:
            raise
        print(f"activefiber: {e or type(e).__name__}\n(--debug shows the traceback)", file=sys.stderr)
        return 2
    except NumericalError as e:
        print(f"activefiber: the run stopped: {e}\nEvery frame before it is kept in {sim.path}.", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        target = args.output or scene.output.path
        if sim.stepper is None:  # during the build: the sphere's matrices were being formed
            print(f"\nactivefiber: interrupted before the first step (nothing was cached); "
                  f"run again with --resume to start over ({target}).", file=sys.stderr)
        else:
            print(f"\nactivefiber: interrupted; checkpoint written. Continue with --resume ({target}).",
                  file=sys.stderr)
        return 130
    print(f"activefiber: done in {time.perf_counter() - t0:.1f} s. Output: {path} (open it with "
          f"activefiber.open_run({str(path)!r}) or in ParaView via {path_to_open(path)})", file=sys.stderr)
    return 0


def _cmd_sweep(args) -> int:
    """Run a parameter sweep on dask.distributed (finished points are skipped)."""
    from .errors import SceneError
    from .sweep import Sweep, run

    try:
        sweep = Sweep.load(args.sweep)
    except SceneError as e:
        print(f"activefiber sweep: {e}", file=sys.stderr)
        return 2
    print(f"activefiber sweep: {len(sweep.points)} points -> {args.output}", file=sys.stderr)
    try:
        states = run(sweep, args.output, scheduler=args.scheduler, workers=args.workers,
                     threads_per_run=args.threads_per_run)
    except ModuleNotFoundError as e:
        print(f"activefiber sweep: {e}", file=sys.stderr)
        return 2
    failed = [k for k, v in states.items() if v != "finished"]
    print(f"activefiber sweep: {len(states) - len(failed)} of {len(states)} finished; {args.output}/summary.csv",
          file=sys.stderr)
    return 1 if failed else 0


def _expand_runs(paths) -> list:
    """Run files, with a sweep directory standing for its finished runs."""
    from pathlib import Path

    from .sweep import run_files

    out = []
    for p in paths:
        p = Path(p)
        out += run_files(p) if p.is_dir() and (p / "sweep.json").exists() else [p]
    return out


def _cmd_figures(args) -> int:
    """Draw the paper's figure set from run files into a directory."""
    from .figures import make_figures

    try:
        report = make_figures(_expand_runs(args.runs), args.output)
    except (ValueError, OSError) as e:
        print(f"activefiber figures: {e}", file=sys.stderr)
        return 2
    for path in report.written:
        print(path)
    for fig, run, reason in report.skipped:
        print(f"skipped {fig} for {run}: {reason}", file=sys.stderr)
    return 0


def _cmd_movie(args) -> int:
    """Encode the fiber conformation of a run file as an MP4."""
    from .figures import write_movie

    try:
        out = write_movie(args.run, args.output, fps=args.fps, size=args.size, progress=not args.quiet)
    except (ModuleNotFoundError, ValueError, OSError) as e:
        print(f"activefiber movie: {e}", file=sys.stderr)
        return 2
    print(out)
    return 0


def _cmd_recover(args) -> int:
    """Copy the intact frames and checkpoint of a damaged (cut) run file into a new run file."""
    from pathlib import Path

    from .output import recover

    out = Path(args.output or Path(args.run).with_suffix(".recovered.h5"))
    try:
        survived = recover(args.run, out, overwrite=args.overwrite)
    except (ValueError, OSError) as e:  # DamagedRunError and OutputExistsError among them
        print(f"activefiber recover: {e}", file=sys.stderr)
        return 2
    then = (f"continue the run with `activefiber run SCENE -o {out} --resume`" if survived.checkpoints else
            "a --resume of it starts the run again and replaces them (keep a copy)")
    print(f"activefiber recover: {args.run}: {survived.describe()}; copied into {out}; {then}", file=sys.stderr)
    return 0


def _cmd_reproduce(args) -> int:
    """Run or resume the reproduction's run set into a directory (finished runs are skipped)."""
    from .reproduce import RUNS, figures_and_tables, run_all, status

    known = {r.name for r in RUNS}
    unknown = sorted((set(args.only or ()) | set(args.overwrite or ())) - known)
    if unknown:
        print(f"activefiber reproduce: unknown run(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}",
              file=sys.stderr)
        return 2
    if args.status:
        for spec, state in status(args.directory, args.only, args.tiny):
            print(f"{spec.name:28s} {state}")
        return 0
    failed = {}
    if not args.figures_only:
        codes = run_all(args.directory, jobs=args.jobs, names=args.only, overwrite=tuple(args.overwrite or ()),
                        tiny=args.tiny)
        failed = {k: v for k, v in codes.items() if v != 0}
    for path in figures_and_tables(args.directory, args.only, args.tiny):
        print(path)
    for name, code in failed.items():
        print(f"activefiber reproduce: {name} exited with {code} (log: {args.directory}/logs/{name}.log)",
              file=sys.stderr)
    return 1 if failed else 0


def _build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="activefiber", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scene: a built-in name (e.g. quickstart) or a TOML file")
    run.add_argument("scene", help="built-in scene name or path to a scene TOML file")
    run.add_argument("-o", "--output", help="run file (default: the scene's output.path)")
    mode = run.add_mutually_exclusive_group()
    mode.add_argument("--resume", action="store_true", help="continue the run file from its last checkpoint")
    mode.add_argument("--overwrite", action="store_true", help="replace an existing run file")
    run.add_argument("--threads", type=int, default=0, help="worker threads (default: all cores)")
    run.add_argument("-q", "--quiet", action="store_true", help="no progress display")
    run.add_argument("--debug", action="store_true", help="show the traceback of an expected failure")
    run.set_defaults(func=_cmd_run)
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
    figs = sub.add_parser("figures", help="the paper's figure set (PNG + numbers) from run files")
    figs.add_argument("runs", nargs="+", help="run files (.h5) or sweep directories; one curve per run in the comparisons")
    figs.add_argument("-o", "--output", default="figures", help="output directory (default: figures)")
    figs.set_defaults(func=_cmd_figures)
    movie = sub.add_parser("movie", help="an MP4 of the fiber conformation (needs imageio-ffmpeg)")
    movie.add_argument("run", help="run file (.h5) with a fiber")
    movie.add_argument("-o", "--output", help="MP4 file (default: the run file with suffix .mp4)")
    movie.add_argument("--fps", type=int, default=15, help="frames per second (default 15)")
    movie.add_argument("--size", type=int, default=480, help="frame side in pixels, a multiple of 16")
    movie.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    movie.set_defaults(func=_cmd_movie)
    sw = sub.add_parser("sweep", help="run a parameter sweep (SWEEP.toml) on dask.distributed")
    sw.add_argument("sweep", help="sweep file: a base scene and lists of values for dotted scene fields")
    sw.add_argument("-o", "--output", required=True, help="directory of the sweep's run files")
    sw.add_argument("--scheduler", help="address of a running dask scheduler (default: a local cluster)")
    sw.add_argument("--workers", type=int, help="local cluster: worker processes, one run each (default: cores)")
    sw.add_argument("--threads-per-run", type=int, default=1, help="engine threads of each run (default 1)")
    sw.set_defaults(func=_cmd_sweep)
    rec = sub.add_parser("recover", help="copy the intact frames of a damaged (cut) run file into a new one")
    rec.add_argument("run", help="the damaged run file (.h5); it is only read")
    rec.add_argument("-o", "--output", help="the new run file (default: RUN.recovered.h5)")
    rec.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    rec.set_defaults(func=_cmd_recover)
    rep = sub.add_parser("reproduce", help="run or resume the paper's reproduction run set into a directory")
    rep.add_argument("directory", help="where the run files, scenes and logs go")
    rep.add_argument("--jobs", type=int, default=2, help="runs at a time, sharing the cores (default 2)")
    rep.add_argument("--only", nargs="+", metavar="NAME", help="only these runs")
    rep.add_argument("--overwrite", nargs="+", metavar="NAME", help="rerun these even if finished")
    rep.add_argument("--status", action="store_true", help="print each run's status and exit")
    rep.add_argument("--figures-only", action="store_true", help="only draw figures and tables of finished runs")
    rep.add_argument("--tiny", action="store_true",
                     help="every run shrunk to n = 16 and 12 steps: checks the whole pipeline in minutes")
    rep.set_defaults(func=_cmd_reproduce)
    return p


def main(argv=None) -> int:
    args = _build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
