"""Regenerate the shipped closure table: ``python -m activefiber.closure.fit [--check]``.

Samples the ground truth (:mod:`activefiber.closure.truth`) at the Chebyshev points of every
patch, interpolates, keeps the triangle of terms ``i + j <= total_degree`` (the dropped terms sum
to less than 1e-11 on every patch, and the evaluator then does 45 terms instead of 100), then
measures the max error of all ``S_iijj`` against fresh ground truth on
random points, the edges and the near-uniaxial lines μ1 = 0.98 and 0.995, and records it in the
file. Takes well under a minute on one core.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from . import truth
from .table import DATA_FILE, FORMAT_VERSION, S_ISO, Table, from_square, graded_breaks

DEFAULTS = dict(degree=9, total_degree=8, uniform=8, levels_r=18, levels_s=18)


def _cheb_nodes(n: int) -> np.ndarray:
    return np.cos(np.pi * (np.arange(n) + 0.5) / n)


def _vandermonde_inverse(n: int) -> np.ndarray:
    """Map values at the n Chebyshev points to Chebyshev coefficients."""
    x = _cheb_nodes(n)
    v = np.cos(np.outer(np.arccos(x), np.arange(n)))
    return np.linalg.inv(v)


def fitted_values(mu1, mu2, mu3) -> np.ndarray:
    """Ground truth ``g_k = (S_k - S_k^iso) / r`` for ``S_1111, S_1122, S_2222``, shape (m, 3)."""
    s = truth.eigenframe_moments(mu1, mu2)
    r = 1.0 - 3.0 * np.asarray(mu3)
    f = np.stack([s[:, 0, 0], s[:, 0, 1], s[:, 1, 1]], 1)
    return (f - S_ISO) / r[:, None]


def build(degree: int, uniform: int, levels_r: int, levels_s: int) -> Table:
    """The graded piecewise table (the shipped design)."""
    table = build_on(degree, graded_breaks(uniform, levels_r), graded_breaks(uniform, levels_s))
    table.metadata.update(uniform_patches=uniform, graded_levels=[levels_r, levels_s])
    return table


def build_on(degree: int, rb: np.ndarray, sb: np.ndarray) -> Table:
    """Interpolate the ground truth at the Chebyshev points of every patch of breaks rb x sb."""
    n = degree + 1
    x = _cheb_nodes(n)
    rr = 0.5 * (rb[:-1, None] + rb[1:, None]) + 0.5 * (rb[1:, None] - rb[:-1, None]) * x  # (nr, n)
    ss = 0.5 * (sb[:-1, None] + sb[1:, None]) + 0.5 * (sb[1:, None] - sb[:-1, None]) * x
    R = rr[:, None, :, None] * np.ones((1, len(sb) - 1, 1, n))
    S = ss[None, :, None, :] * np.ones((len(rb) - 1, 1, n, 1))
    mu1, mu2, mu3 = from_square(R.ravel(), S.ravel())
    vals = fitted_values(mu1, mu2, mu3).reshape(R.shape + (3,))  # (nr, ns, n, n, 3)
    vinv = _vandermonde_inverse(n)
    coeffs = np.einsum("ia,jb,rsabk->rskij", vinv, vinv, vals)
    meta = dict(
        format_version=FORMAT_VERSION,
        description="Bingham closure: piecewise tensor Chebyshev fit of g_k = (S_k - S_k^iso)/r, "
        "S_k = S_1111, S_1122, S_2222 in the eigenframe, r = 1 - 3 mu3, "
        "s = (mu1 - mu2)/(mu1 + mu2 - 2 mu3); see activefiber/closure/table.py",
        degree=degree,
        patches=[len(rb) - 1, len(sb) - 1],
        generator="python -m activefiber.closure.fit",
    )
    return Table(rb, sb, coeffs, meta)


def check_points(rng: np.random.Generator, m: int = 4000):
    """Ordered eigenvalue triples covering the feasible set: random interior points, the oblate and
    prolate edges, the isotropic corner's neighbourhood, the line μ3 → 0, and μ1 = 0.98, 0.995."""
    r = np.concatenate([rng.random(m), 1 - 10.0 ** rng.uniform(-5, 0, m // 2)])
    s = np.concatenate([rng.random(m), rng.random(m // 2)])
    t = np.linspace(0.0, 1.0 - 1e-6, 201)
    edges_r = np.concatenate([t, t, 1e-6 * t, np.full(201, 1 - 3e-5)])
    edges_s = np.concatenate([np.zeros(201), np.ones(201), t, t])
    mu1, mu2, mu3 = from_square(np.concatenate([r, edges_r]), np.concatenate([s, edges_s]))
    for top in (0.98, 0.995):  # lines μ1 = top from the prolate point to μ3 = 1e-5
        m3 = np.linspace((1 - top) / 2, 1e-5, 101)
        mu1 = np.concatenate([mu1, np.full(101, top)])
        mu3 = np.concatenate([mu3, m3])
        mu2 = np.concatenate([mu2, 1 - top - m3])
    keep = (1 - 3 * mu3) > 1e-12  # the isotropic point itself is exact by construction
    return mu1[keep], mu2[keep], mu3[keep]


def truncated(table: Table, degree: int) -> Table:
    """The same patches with each Chebyshev series truncated to ``degree`` (a cheaper evaluator)."""
    c = np.ascontiguousarray(table.coeffs[..., : degree + 1, : degree + 1])
    return Table(table.r_breaks, table.s_breaks, c, dict(table.metadata, degree=degree))


def triangle(table: Table, total_degree: int) -> Table:
    """The same series with the terms ``T_i T_j``, ``i + j > total_degree``, set to zero (the
    Rust evaluator skips zero terms beyond the largest ``i + j`` present). Records the largest
    sum of the dropped |coefficients| over patches and moments: a bound on the added error."""
    n = table.degree + 1
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    drop = (i + j) > total_degree
    dropped = float(np.abs(table.coeffs * drop).sum(axis=(-1, -2)).max())
    c = np.where(drop, 0.0, table.coeffs)
    return Table(table.r_breaks, table.s_breaks, c, dict(table.metadata, total_degree=total_degree, dropped_bound=dropped))


def max_error(table: Table, mu1, mu2, mu3) -> float:
    exact = truth.eigenframe_moments(mu1, mu2)
    return float(np.abs(table.moments(mu1, mu2, mu3) - exact).max())


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--degree", type=int, default=DEFAULTS["degree"])
    ap.add_argument("--total-degree", type=int, default=DEFAULTS["total_degree"])
    ap.add_argument("--uniform", type=int, default=DEFAULTS["uniform"])
    ap.add_argument("--levels-r", type=int, default=DEFAULTS["levels_r"])
    ap.add_argument("--levels-s", type=int, default=DEFAULTS["levels_s"])
    ap.add_argument("--output", default=str(DATA_FILE))
    ap.add_argument("--check", action="store_true", help="measure only, do not write the file")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    table = triangle(build(args.degree, args.uniform, args.levels_r, args.levels_s), args.total_degree)
    t1 = time.perf_counter()
    pts = check_points(np.random.default_rng(20221))
    err = max_error(table, *pts)
    t2 = time.perf_counter()
    table.metadata.update(
        max_error_S=err,
        check_points=int(pts[0].size),
        check_description="random (r, s), r clustered to 1 - 1e-5, oblate/prolate edges, "
        "isotropic neighbourhood, mu3 = 1e-5 line, mu1 = 0.98 and 0.995 lines",
        fit_seconds=round(t1 - t0, 2),
    )
    print(f"degree {args.degree} (terms i + j <= {args.total_degree}), patches {table.metadata['patches']}: max |S - S_truth| = {err:.2e} "
          f"on {pts[0].size} points (fit {t1 - t0:.1f} s, check {t2 - t1:.1f} s)")
    if not args.check:
        table.save(args.output)
        print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
