"""Periodic MAC grids and their FFT solvers.

Cell centre ``i`` sits at ``-length/2 + (i + 1/2) h`` along each axis; faces of direction ``d``
share the centre coordinates except ``-length/2 + i h`` along ``d``. Velocity component ``d``
and force component ``d`` live on the ``face_*`` nodes of direction ``d``; pressure, Q and
scalars at the centres.
"""

from __future__ import annotations

import numpy as np

from . import _engine

NODE_KINDS = ("center", "face_x", "face_y", "face_z")


class PeriodicGrid:
    """A cubic periodic box of side ``length`` centred at the origin with ``n³`` cells.

    Parameters
    ----------
    n : int
        Cells per side, even and at least 8.
    length : float
        Box side (the sphere radius is the length unit).
    """

    def __init__(self, n: int, length: float):
        self._core = _engine.PeriodicGrid(n, float(length))

    @property
    def n(self) -> int:
        """Cells per side."""
        return self._core.n

    @property
    def length(self) -> float:
        """Side of the box."""
        return self._core.length

    @property
    def h(self) -> float:
        """Grid spacing ``length / n``."""
        return self._core.h

    def nodes(self, kind: str = "center") -> np.ndarray:
        """Coordinates of the nodes of ``kind``, shape ``(n, n, n, 3)``."""
        return self._core.nodes(kind)

    def solve_stokes(self, f: np.ndarray):
        """Solve ``-Δu + ∇q = f``, ``∇·u = 0`` (discrete, periodic).

        Parameters
        ----------
        f : ndarray, shape (3, n, n, n), float64, C-contiguous
            Force density; component ``d`` on the faces of direction ``d``. Its mean is dropped.

        Returns
        -------
        u : ndarray, shape (3, n, n, n)
            Face velocities with zero mean and zero discrete divergence.
        q : ndarray, shape (n, n, n)
            Centre pressure with zero mean.
        """
        return self._core.solve_stokes(f)

    def solve_helmholtz(self, g: np.ndarray, kappa: float) -> np.ndarray:
        """Solve ``(I - κΔ) φ = g`` with the 7-point Laplacian.

        Parameters
        ----------
        g : ndarray, shape (n, n, n) or (m, n, n, n), float64, C-contiguous
            One field or ``m`` stacked fields.
        kappa : float
            Screening coefficient, ``>= 0`` (``D_T Δt`` in the Q step).
        """
        return self._core.solve_helmholtz(g, float(kappa))

    def spread(self, points, values, kind: str = "center", kernel: str = "bkp6", weights=None) -> np.ndarray:
        """Spread point values onto the grid: ``S[w Φ](x) = Σ_m w_m Φ_m δ_h(x - X_m)``.

        Parameters
        ----------
        points : ndarray, shape (M, 3)
            Point positions (wrapped periodically; NaN or inf raise ``ValueError``).
        values : ndarray, shape (M,) or (M, c)
            Point values Φ_m (scalars, vectors, or symmetric tensors as 6 components in the
            order of ``SYM_COMPONENTS``).
        kind : str
            ``"center"``, ``"face_x"``, ``"face_y"``, ``"face_z"`` (every component there) or
            ``"faces"`` (3 components, component d on the faces normal to d).
        kernel : str
            ``"bkp6"`` (default) or ``"peskin4"``.
        weights : ndarray, shape (M,), optional
            Per-point quadrature weights multiplying the values.

        Returns
        -------
        ndarray, shape (n, n, n) or (c, n, n, n)
            A density (per unit volume): its sum times ``h³`` is ``Σ_m w_m Φ_m``.

        See ``activefiber.ib.Spreader`` to reuse the weights of a point set across calls.
        """
        from .ib import Spreader

        return Spreader(self, kind, kernel, points).spread(values, weights)

    def interpolate(self, field, points, kind: str = "center", kernel: str = "bkp6") -> np.ndarray:
        """Interpolate a field at points: ``S*[u](X) = Σ_x u(x) δ_h(x - X) h³``, adjoint of
        :meth:`spread` (``<S Φ, u> h³ = <Φ, S* u>``).

        Parameters
        ----------
        field : ndarray, shape (n, n, n) or (c, n, n, n)
        points : ndarray, shape (M, 3)
        kind, kernel : str
            As for :meth:`spread`.

        Returns
        -------
        ndarray, shape (M,) or (M, c)
        """
        from .ib import Spreader

        return Spreader(self, kind, kernel, points).interpolate(field)

    def __repr__(self) -> str:
        return f"PeriodicGrid(n={self.n}, length={self.length})"
