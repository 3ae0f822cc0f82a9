"""The paper's stability figure, its numbers, and a table of key values and timings.

Writes
- ``docs/figures/stability.png``: (a) the equilibrium distribution Ψ_0(θ) for several ξ,
  (b), (c) growth-rate maps Re σ in the (D_R, β) plane for k̂·ẑ = 0 and k̂·ẑ = 1 (extensile),
  with the neutral curve and the isotropic threshold D_R = 1/30 marked (1/32 dotted: the
  value with the constraint stress σ_b = 1, the paper's caption);
- ``docs/figures/stability.npz``: every array plotted;
- ``benchmarks/results/stability_figure.md``: thresholds, growth rates at test points, and
  the time of the vectorized ``growth_map`` against a pointwise ``growth_rate`` loop (baseline).

Usage: ``python benchmarks/stability_figure.py [--n-beta 81 --n-dr 80]``.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import TwoSlopeNorm  # noqa: E402
from scipy.optimize import brentq  # noqa: E402

from activefiber import stability as st  # noqa: E402
from _common import cpu_model

ROOT = Path(__file__).resolve().parents[1]
Z = np.array([0.0, 0.0, 1.0])
X = np.array([1.0, 0.0, 0.0])
XIS_PANEL_A = [0.0, 1.0, 2.0, 5.0, 10.0]


def compute(n_beta: int, n_dr: int):
    betas = np.linspace(0.0, 0.2, n_beta)
    D_Rs = np.linspace(0.0005, 0.06, n_dr)
    t0 = time.perf_counter()
    g_perp = st.growth_map(betas, D_Rs, X)
    g_par = st.growth_map(betas, D_Rs, Z)
    t_map = time.perf_counter() - t0
    theta = np.linspace(0.0, np.pi, 361)
    psi = np.stack([st.equilibrium_distribution(xi, theta) for xi in XIS_PANEL_A])
    return dict(
        betas=betas,
        D_Rs=D_Rs,
        growth_perp=g_perp,
        growth_par=g_par,
        theta=theta,
        xis=np.array(XIS_PANEL_A),
        psi=psi,
        isotropic_threshold=st.isotropic_threshold(),
        threshold_sigma_b_1=st.isotropic_threshold(1.0),
    ), t_map


def baseline_time(data, n_points: int = 400) -> float:
    """Seconds per grid point of a plain loop over ``growth_rate`` (same work, unbatched)."""
    rng = np.random.default_rng(0)
    b = rng.choice(data["betas"], n_points)
    d = rng.choice(data["D_Rs"], n_points)
    t0 = time.perf_counter()
    for bi, di in zip(b, d):
        st.growth_rate(bi, di, Z)
    return (time.perf_counter() - t0) / n_points


def plot(data, path: Path):
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), constrained_layout=True)
    ax = axes[0]
    for xi, psi in zip(data["xis"], data["psi"]):
        ax.plot(data["theta"], psi, label=f"ξ = {xi:g}")
    ax.set_xlabel("θ (polar angle from the fiber)")
    ax.set_ylabel("Ψ₀(θ)  [1/sr]")
    ax.set_xticks([0, np.pi / 2, np.pi], ["0", "π/2", "π"])
    ax.set_title("(a) equilibrium Ψ₀ ∝ exp(ξ cos²θ), ξ = β/(2D_R)")
    ax.legend(frameon=False)
    for ax, key, title in [
        (axes[1], "growth_perp", "(b) Re σ, k̂·ẑ = 0"),
        (axes[2], "growth_par", "(c) Re σ, k̂·ẑ = 1"),
    ]:
        g = data[key]
        lim = float(np.max(np.abs(g)))
        mesh = ax.pcolormesh(
            data["D_Rs"],
            data["betas"],
            g,
            shading="auto",
            cmap="RdBu_r",
            norm=TwoSlopeNorm(vcenter=0.0, vmin=-lim, vmax=lim),
        )
        ax.contour(data["D_Rs"], data["betas"], g, levels=[0.0], colors="k", linewidths=1.2)
        ax.axvline(data["isotropic_threshold"], color="k", ls="--", lw=1, label="D_R = 1/30 (isotropic)")
        ax.axvline(data["threshold_sigma_b_1"], color="0.4", ls=":", lw=1, label="1/32 (with σ_b = 1)")
        ax.set_xlabel("D_R")
        ax.set_ylabel("β")
        ax.set_title(title + " (black: Re σ = 0)")
        ax.legend(loc="upper right", frameon=True, fontsize=8)
        fig.colorbar(mesh, ax=ax, label="Re σ")
    fig.savefig(path, dpi=150)
    plt.close(fig)


def key_numbers(map_seconds, n_points, baseline_per_point):
    rows = []
    thr = brentq(lambda d: st.growth_rate(0.0, d, Z), 0.0, 0.1, xtol=1e-15)
    thr_b = brentq(lambda d: st.growth_rate(0.0, d, Z, sigma_b=1.0), 0.0, 0.1, xtol=1e-15)
    rows.append(
        ("isotropic threshold D_R (root of Re σ at β = 0)", f"{thr:.15f}", "1/30 = 0.033333333333333")
    )
    rows.append(("same with σ_b = 1", f"{thr_b:.15f}", "1/32 = 0.031250000000000"))
    for d in [0.01, 0.04]:
        rows.append(
            (
                f"Re σ at β = 0, D_R = {d}",
                f"{st.growth_rate(0.0, d, Z):.15f}",
                f"1/5 - 6 D_R = {0.2 - 6 * d:.15f}",
            )
        )
    for beta, d in [(0.05, 0.04), (0.1, 0.04), (0.1, 0.02), (0.2, 0.001)]:
        rows.append(
            (
                f"Re σ, k̂·ẑ = 1, β = {beta}, D_R = {d} (ξ = {st.xi_of(beta, d):g})",
                f"{st.growth_rate(beta, d, Z):.10f}",
                "> 0 (unstable)",
            )
        )
        rows.append((f"Re σ, k̂·ẑ = 0, β = {beta}, D_R = {d}", f"{st.growth_rate(beta, d, X):.10f}", ""))
    for d in [0.01, 0.02, 0.03]:
        b0 = brentq(lambda b, d=d: st.growth_rate(b, d, X), 1e-6, 0.5, xtol=1e-12)
        rows.append((f"k̂·ẑ = 0 stabilized above β at D_R = {d}", f"{b0:.8f}", "Re σ = 0"))
    # Contractile: splay instability at k ⊥ ẑ for very small D_R (largest unstable D_R).
    betas = np.linspace(1e-4, 0.06, 600)

    def worst(d):
        return st.growth_map(betas, [d], X, sigma_a=1.0).max()

    d_c = brentq(worst, 1e-4, 0.01, xtol=1e-9)
    rows.append(
        ("contractile, k̂·ẑ = 0: unstable only for D_R below", f"{d_c:.6f}", "splay (Simha–Ramaswamy)")
    )
    rows.append(("contractile, max Re σ over β at D_R = 1e-3, k̂·ẑ = 0", f"{worst(1e-3):.6f}", ""))
    rows.append(
        (
            "contractile, max Re σ, k̂·ẑ = 1, β ≤ 1, D_R ≥ 1e-4",
            f"{st.growth_map(np.linspace(0, 1, 101), np.geomspace(1e-4, 0.1, 31), Z, sigma_a=1.0).max():.3e}",
            "< 0",
        )
    )
    rows.append(
        (
            f"growth_map time per point ({n_points} points, 2 maps)",
            f"{map_seconds / n_points * 1e6:.1f} µs",
            "",
        )
    )
    rows.append(
        (
            "baseline: growth_rate loop, per point",
            f"{baseline_per_point * 1e6:.1f} µs",
            f"speed-up {baseline_per_point * n_points / map_seconds:.1f}x",
        )
    )
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-beta", type=int, default=81)
    ap.add_argument("--n-dr", type=int, default=80)
    args = ap.parse_args(argv)
    data, t_map = compute(args.n_beta, args.n_dr)
    figdir = ROOT / "docs" / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    plot(data, figdir / "stability.png")
    np.savez_compressed(figdir / "stability.npz", **data)
    rows = key_numbers(t_map, 2 * data["betas"].size * data["D_Rs"].size, baseline_time(data))
    header = [
        "# Linear stability of the coaligned state: key numbers",
        "",
        f"Machine: {os.cpu_count()} cores (nproc), {cpu_model()}; Python {platform.python_version()}, "
        f"NumPy {np.__version__}; threads: NumPy/LAPACK default "
        f"(OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}); "
        f"date {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M UTC}.",
        "Extensile (σ_a = -1), D_T = E = 0 unless stated. Figure: docs/figures/stability.png "
        f"({args.n_beta} β x {args.n_dr} D_R per map), numbers in docs/figures/stability.npz.",
        "",
        "| quantity | value | expected / note |",
        "|---|---:|---|",
    ]
    table = "\n".join(header + [f"| {a} | {b} | {c} |" for a, b, c in rows]) + "\n"
    print(table)
    out = ROOT / "benchmarks" / "results" / "stability_figure.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(table)


if __name__ == "__main__":
    main()
