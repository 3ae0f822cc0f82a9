"""The fitted closure table: piecewise Chebyshev fits of the eigenframe fourth moments.

Variables. Eigenvalues ``μ1 ≥ μ2 ≥ μ3`` (sum 1) of Q map to the unit square by

    r = 1 - 3 μ3                                 (0 at the isotropic corner, 1 on μ3 = 0)
    s = (μ1 - μ2) / (μ1 + μ2 - 2 μ3)             (0 on the oblate edge, 1 on the prolate edge)

(a collapsed, Duffy-type map of the feasible triangle with the collapsed side at the isotropic
corner, where the moments are analytic, so no kink enters the fitted functions). Fitted functions
``g_k = (S_k - S_k^iso) / r`` for ``S_k = S_1111, S_1122, S_2222`` (``S^iso = 1/5, 1/15, 1/5``),
which makes the isotropic value exact; the other eigenframe components follow from
``Σ_j S_iijj = μ_i``, which therefore hold to round-off.

Mesh. Tensor-product patches, breakpoints uniform on ``[0, 1/2]`` and graded geometrically
(``1 - 2^(-k/2) / 4``, ratio √2) towards 1 in both r and s; on each patch a tensor Chebyshev interpolant of degree
``p`` in each variable. The grading resolves the non-analytic (Gevrey) behaviour at ``μ3 → 0`` and
at the uniaxial corner. The file stores breakpoints, degree and coefficients
``c[ir, is, k, i, j]`` (``T_i`` in r, ``T_j`` in s, on each patch's local variable in [-1, 1]).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FORMAT_VERSION = 1
S_ISO = np.array([1.0 / 5.0, 1.0 / 15.0, 1.0 / 5.0])
DATA_FILE = Path(__file__).resolve().parent.parent / "data" / "bingham_closure.npz"


def to_square(mu1, mu2, mu3):
    """Map ordered eigenvalues to ``(r, s)`` in the unit square (s = 1/2 at the isotropic point)."""
    r = 1.0 - 3.0 * mu3
    den = mu1 + mu2 - 2.0 * mu3
    s = np.where(den > 0, (mu1 - mu2) / np.where(den > 0, den, 1.0), 0.5)
    return r, np.clip(s, 0.0, 1.0)


def from_square(r, s):
    """Inverse of :func:`to_square`: returns ``(μ1, μ2, μ3)``."""
    mu3 = (1.0 - r) / 3.0
    mu2 = mu3 + 0.5 * r * (1.0 - s)
    mu1 = mu2 + r * s
    return mu1, mu2, mu3


def graded_breaks(uniform: int, levels: int) -> np.ndarray:
    """Breakpoints on [0, 1]: ``uniform`` equal patches on [0, 3/4], then ``1 - 2^(-k/2) / 4``
    for ``k = 1..levels`` (ratio √2 towards 1), then 1."""
    head = np.linspace(0.0, 0.75, uniform + 1)
    tail = 1.0 - 0.25 * 2.0 ** (-0.5 * np.arange(1, levels + 1))
    return np.concatenate([head, tail, [1.0]])


@dataclass
class Table:
    """Piecewise Chebyshev table of ``g_k(r, s)``; see the module docstring."""

    r_breaks: np.ndarray
    s_breaks: np.ndarray
    coeffs: np.ndarray  # (nr, ns, 3, p+1, p+1)
    metadata: dict

    @property
    def degree(self) -> int:
        """Polynomial degree of each Chebyshev piece in r and in s."""
        return self.coeffs.shape[-1] - 1

    def save(self, path: Path) -> None:
        """Write the table to ``path`` (a compressed ``.npz`` with its format version and the
        fit's metadata), the format :meth:`load` reads."""
        np.savez_compressed(
            path,
            format_version=np.array(FORMAT_VERSION),
            metadata=np.array(json.dumps(self.metadata, indent=1)),
            r_breaks=self.r_breaks,
            s_breaks=self.s_breaks,
            coeffs=self.coeffs,
        )

    @classmethod
    def load(cls, path: Path = DATA_FILE) -> "Table":
        """Read a table written by :meth:`save`; by default the one shipped with the package.
        Raises ValueError for another format version."""
        with np.load(path) as f:
            version = int(f["format_version"])
            if version != FORMAT_VERSION:
                raise ValueError(
                    f"{path}: closure table format_version = {version} is not supported; "
                    f"expected {FORMAT_VERSION} (regenerate with python -m activefiber.closure.fit)"
                )
            return cls(
                r_breaks=f["r_breaks"].copy(),
                s_breaks=f["s_breaks"].copy(),
                coeffs=f["coeffs"].copy(),
                metadata=json.loads(str(f["metadata"])),
            )

    def moments(self, mu1, mu2, mu3) -> np.ndarray:
        """Eigenframe moments ``S[..., i, j] = S_iijj`` from the table (NumPy reference evaluator)."""
        mu1, mu2, mu3 = (np.asarray(m, float) for m in (mu1, mu2, mu3))
        r, s = to_square(mu1, mu2, mu3)
        ir = np.clip(np.searchsorted(self.r_breaks, r, side="right") - 1, 0, len(self.r_breaks) - 2)
        js = np.clip(np.searchsorted(self.s_breaks, s, side="right") - 1, 0, len(self.s_breaks) - 2)
        r0, r1 = self.r_breaks[ir], self.r_breaks[ir + 1]
        s0, s1 = self.s_breaks[js], self.s_breaks[js + 1]
        x = (2.0 * r - r0 - r1) / (r1 - r0)
        y = (2.0 * s - s0 - s1) / (s1 - s0)
        n = self.degree + 1
        tx = np.cos(np.arange(n) * np.arccos(np.clip(x, -1, 1))[..., None])
        ty = np.cos(np.arange(n) * np.arccos(np.clip(y, -1, 1))[..., None])
        g = np.einsum("...kij,...i,...j->...k", self.coeffs[ir, js], tx, ty)
        f = S_ISO + r[..., None] * g
        return assemble(mu1, mu2, mu3, f[..., 0], f[..., 1], f[..., 2])


def assemble(mu1, mu2, mu3, s11, s12, s22) -> np.ndarray:
    """Eigenframe matrix ``S_iijj`` from the three fitted components and ``Σ_j S_iijj = μ_i``."""
    s13 = mu1 - s11 - s12
    s23 = mu2 - s12 - s22
    s33 = mu3 - s13 - s23
    return np.stack(
        [np.stack([s11, s12, s13], -1), np.stack([s12, s22, s23], -1), np.stack([s13, s23, s33], -1)],
        -2,
    )
