"""Periodic MAC grids and their FFT solvers.

Cell centre ``i`` sits at ``-length/2 + (i + 1/2) h`` along each axis; faces of direction ``d``
share the centre coordinates except ``-length/2 + i h`` along ``d``. Velocity component ``d``
and force component ``d`` live on the ``face_*`` nodes of direction ``d``; pressure, Q and
scalars at the centres.
"""

from __future__ import annotations

import numpy as np

from . import _engine
from ._arrays import real_input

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
        """Coordinates of the nodes of ``kind``, shape ``(n, n, n, 3)`` (MemoryError if they
        cannot fit)."""
        return self._core.nodes(kind)

    def solve_stokes(self, f: np.ndarray, check_finite: bool = True):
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
        return self._core.solve_stokes(real_input("f", f, check_finite))

    def solve_helmholtz(self, g: np.ndarray, kappa: float, check_finite: bool = True) -> np.ndarray:
        """Solve ``(I - κΔ) φ = g`` with the 7-point Laplacian.

        Parameters
        ----------
        g : ndarray, shape (n, n, n) or (m, n, n, n), float64, C-contiguous
            One field or ``m`` stacked fields.
        kappa : float
            Screening coefficient, ``>= 0`` (``D_T Δt`` in the Q step).
        """
        return self._core.solve_helmholtz(real_input("g", g, check_finite), float(kappa))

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


#: Default and largest marker spacing and default marker inset, in grid spacings h
#: (docs/sphere.md); the engine's values.
DEFAULT_MARKER_SPACING_H = _engine.DEFAULT_MARKER_SPACING_H
MAX_MARKER_SPACING_H = _engine.MAX_MARKER_SPACING_H
DEFAULT_MARKER_INSET_H = _engine.DEFAULT_MARKER_INSET_H
#: The marker sets (``"symmetric"``: invariant under the axis reflections, factors in 8 blocks;
#: ``"fibonacci"``: dense factors) and the default one (docs/sphere.md).
MARKER_SETS = tuple(_engine.MARKER_SETS)
DEFAULT_MARKERS = _engine.DEFAULT_MARKERS
#: Largest marker spacing (in h) whose boundary holds: the slip between markers stays below 1e-3
#: of the flow at every grid measured up to 2.0h (8.5e-4 at n = 32) and passes it beyond (2.5h:
#: 2.5e-3 at n = 32; docs/sphere.md). A larger spacing, up to MAX_MARKER_SPACING_H, is allowed
#: with a warning: the boundary leaks.
LEAK_MARKER_SPACING_H = 2.0


class SphereDomain:
    """The sphere ``|x| < radius`` in a periodic grid: no-slip Stokes and Dirichlet screened
    Poisson solves with the boundary conditions imposed at immersed-boundary markers by Lagrange
    multipliers (Schur complement, docs/model.md §2.6). Plain IB: first order near the wall.

    The mobility matrices are formed and Cholesky-factored on first use (Stokes: ``3Nb × 3Nb``;
    Helmholtz: ``Nb × Nb``, one per κ shared by all fields), and cached on disk when
    ``cache_dir`` is given. See docs/sphere.md for the accuracy, cost and default choices.

    Parameters
    ----------
    grid : PeriodicGrid
        The box; the sphere plus the kernel support must fit inside it.
    radius : float
        Sphere radius.
    marker_spacing : float
        Marker spacing in grid spacings h (as in scenes), in ``(0, MAX_MARKER_SPACING_H]``;
        default ``DEFAULT_MARKER_SPACING_H``; beyond ``LEAK_MARKER_SPACING_H`` (2h) a
        ``UserWarning`` says the boundary leaks.
    kernel : str
        ``"bkp6"`` (default) or ``"peskin4"``.
    cache_dir : str or Path, optional
        Folder of cached factors (reused across runs, rebuilt if corrupt or mismatched).
    inset : float
        Markers sit on the radius ``radius - inset h`` (``inset`` in grid spacings, ``[-2, 2]``;
        negative puts the markers outside the radius).
    tikhonov : float
        Diagonal shift relative to the mean diagonal of each mobility matrix (default 0).
    markers : str
        ``"symmetric"`` (one octant's equal-area cells and their mirror images: the matrices
        split into 8 blocks, 1/8 of the memory) or ``"fibonacci"`` (the Fibonacci lattice,
        dense matrices); default ``DEFAULT_MARKERS``.

    Raises
    ------
    ValueError
        Bad spacing, a sphere that does not fit, or a scene whose matrices would exceed the
        available memory (the message gives the bytes), all before any matrix is formed.
    """

    def __init__(self, grid: PeriodicGrid, radius: float = 1.0, marker_spacing: float = DEFAULT_MARKER_SPACING_H, kernel: str = "bkp6", cache_dir=None, inset: float = DEFAULT_MARKER_INSET_H, tikhonov: float = 0.0, markers: str = DEFAULT_MARKERS):
        if not isinstance(grid, PeriodicGrid):
            raise ValueError(f"grid = {grid!r} is not allowed: expected an activefiber.grid.PeriodicGrid")
        self.grid = grid
        if isinstance(marker_spacing, (int, float)) and LEAK_MARKER_SPACING_H < marker_spacing <= MAX_MARKER_SPACING_H:
            import warnings

            warnings.warn(f"marker_spacing = {marker_spacing:g} h: beyond {LEAK_MARKER_SPACING_H:g} h the boundary leaks "
                          "(slip between markers above 1e-3 of the flow, docs/sphere.md); the no-slip and Dirichlet "
                          "conditions hold only at the markers", stacklevel=2)
        # the engine checks every argument, and the matrices' memory from the marker count
        # before it places a marker
        self._core = _engine.SphereDomain(grid._core, float(radius), float(marker_spacing), float(inset), str(kernel), float(tikhonov), None if cache_dir is None else str(cache_dir), str(markers))

    @property
    def markers(self) -> np.ndarray:
        """Marker positions, shape ``(Nb, 3)``."""
        return self._core.markers

    @property
    def normals(self) -> np.ndarray:
        """Outward unit normals at the markers, shape ``(Nb, 3)``."""
        return self._core.normals

    @property
    def info(self) -> dict:
        """``nb``, ``marker_spacing``, ``marker_radius``, ``stokes`` (``None`` until built) and
        ``helmholtz`` (by κ), each factor as ``dim``, ``condition`` (1-norm estimate),
        ``shift``, ``seconds`` (formation + factorization, or cache load), ``bytes``,
        ``from_cache`` and ``cache_note`` (why a cache file was rejected, or why the formed factor
        could not be stored)."""
        return self._core.info()

    def prepare(self, kappas=()) -> None:
        """Build (or load) the Stokes factor and the Helmholtz factor of every κ in ``kappas``."""
        self._core.prepare_stokes()
        for kappa in kappas:
            self._core.prepare_helmholtz(float(kappa))

    def solve_stokes(self, f: np.ndarray, check_finite: bool = True):
        """Solve ``-Δu + ∇q + BΛ = f``, ``∇·u = 0``, ``B*u = 0`` (no slip at the markers).

        Parameters
        ----------
        f : ndarray, shape (3, n, n, n), float64
            Face force density.

        Returns
        -------
        u : ndarray, shape (3, n, n, n)
            Face velocity, zero at the markers to round-off.
        q : ndarray, shape (n, n, n)
            Centre pressure of the final periodic solve (zero mean over the box).
        """
        return self._core.solve_stokes(real_input("f", f, check_finite))

    def solve_helmholtz(self, g: np.ndarray, kappa: float, boundary_values: np.ndarray, check_finite: bool = True) -> np.ndarray:
        """Solve ``(I - κΔ)φ + BΛ = g`` with ``B*φ = boundary_values`` at the markers.

        Parameters
        ----------
        g : ndarray, shape (n, n, n) or (c, n, n, n), float64
            Right sides at the cell centres (outside the sphere: whatever extension the caller
            keeps there, e.g. the boundary values extended radially).
        kappa : float
            Screening coefficient ``>= 0``; one factor is built and kept per κ.
        boundary_values : ndarray, shape (Nb,) or (Nb, c)
            Values at the markers, one column per field.

        Returns
        -------
        ndarray, the shape of ``g``
        """
        return self._core.solve_helmholtz(real_input("g", g, check_finite), float(kappa),
                                          real_input("boundary_values", boundary_values, check_finite))

    def __repr__(self) -> str:
        return f"SphereDomain(n={self.grid.n}, nb={len(self.markers)})"
