"""Immersed-boundary layer: regularized delta kernels, spreading and interpolation.

Conventions (lengths in the box's units, ``h`` the grid spacing)::

    δ_h(x)        = h⁻³ φ(x/h) φ(y/h) φ(z/h)
    S[Φ](x)       = Σ_m Φ_m δ_h(x - X_m)          (Φ_m already carries its quadrature weight)
    S*[u](X)      = Σ_x u(x) δ_h(x - X) h³
    <S Φ, u>_grid h³ = <Φ, S* u>                  (exact: the same weights both ways)

Kernels: ``"bkp6"`` (default), the 6-point C³ kernel of Bao, Kaye & Peskin (J. Comput. Phys.
2016), and ``"peskin4"``, the classic 4-point Peskin kernel. Node kinds: ``"center"``,
``"face_x"``, ``"face_y"``, ``"face_z"`` (every component on those nodes) and ``"faces"`` (a
vector with component ``d`` on the faces normal to ``d``, as forces and velocities are stored).
Points outside the box are wrapped periodically.
"""

from __future__ import annotations

import numpy as np

from . import _engine
from ._arrays import real_input

DEFAULT_KERNEL = "bkp6"
KINDS = ("center", "face_x", "face_y", "face_z", "faces")

def kernel_names() -> list[str]:
    """Names of the registered kernels, the default first."""
    return list(_engine.kernel_names())


class Kernel:
    """A 1-D kernel φ(r), r in grid spacings; call it on an array of any shape.

    Attributes
    ----------
    name : str
    width : int
        Nodes touched per axis (support ``|r| < width/2``).
    """

    def __init__(self, name: str):
        self.width = _engine.kernel_width(name)
        self.name = name

    @property
    def support(self) -> float:
        """Half-width of the support in grid spacings."""
        return self.width / 2

    def __call__(self, r):
        """φ(r) elementwise; ValueError for complex, NaN or infinite r (naming the element)."""
        r = real_input("r", r)
        out = _engine.kernel_phi(self.name, r.reshape(-1)).reshape(r.shape)
        return float(out) if r.ndim == 0 else out

    def __repr__(self) -> str:
        return f"Kernel({self.name!r}, width={self.width})"


def kernel(name: str = DEFAULT_KERNEL) -> Kernel:
    """The kernel registered as ``name`` (``"bkp6"`` or ``"peskin4"``), a vectorized φ(r)."""
    return Kernel(name)


class Spreader:
    """Spreading and interpolation for one point set, reused across calls.

    The weights of every point are computed once by :meth:`set_points` (call it again when the
    points move; buffers are reused) and shared by all components and by both directions.
    Spreading is parallel and its result does not depend on the number of threads.

    Parameters
    ----------
    grid : activefiber.grid.PeriodicGrid
    kind : str
        One of ``KINDS``; ``"faces"`` needs 3 components.
    kernel : str
        Kernel name.
    points : ndarray, shape (M, 3), optional
        Initial points.
    """

    def __init__(self, grid, kind: str = "center", kernel: str = DEFAULT_KERNEL, points=None):
        self.grid = grid
        self._core = _engine.Spreader(grid._core, kind, kernel)
        if points is not None:
            self.set_points(points)

    @property
    def kind(self) -> str:
        """Where the grid values live: one of ``KINDS``."""
        return self._core.kind

    @property
    def kernel(self) -> str:
        """Name of the regularized delta kernel."""
        return self._core.kernel

    def __len__(self) -> int:
        return len(self._core)

    def set_points(self, points) -> None:
        """Set the points, shape ``(M, 3)`` (wrapped periodically).

        Raises ``ValueError`` naming the first point with a NaN or infinite coordinate.
        """
        self._core.set_points(real_input("points", points, check_finite=False))  # the engine names a bad point

    def spread(self, values, weights=None, check_finite: bool = True) -> np.ndarray:
        """``S[w Φ]``: values of shape ``(M,)`` give ``(n, n, n)``; ``(M, c)`` give ``(c, n, n, n)``.

        ``weights`` (shape ``(M,)``, optional) multiply the values point by point (quadrature
        weights). The field is a density: its sum times ``h³`` is ``Σ_m w_m Φ_m``.
        """
        values = real_input("values", values, check_finite)
        if weights is not None:
            weights = real_input("weights", weights, check_finite)
        return self._core.spread(values, weights)

    def interpolate(self, field, check_finite: bool = True) -> np.ndarray:
        """``S*[u]``: a field ``(n, n, n)`` gives ``(M,)``; ``(c, n, n, n)`` gives ``(M, c)``."""
        return self._core.interpolate(real_input("field", field, check_finite))

    def __repr__(self) -> str:
        return repr(self._core)


def point_force_velocity(grid, source, direction, targets, kernel: str = DEFAULT_KERNEL) -> np.ndarray:
    """Velocities ``S* L⁻¹ S F`` at ``targets`` (shape ``(K, 3)``) from a unit point force.

    ``source`` (shape ``(3,)``) carries the force ``F = direction / |direction|``; ``L⁻¹`` is the
    grid's periodic Stokes solve (viscosity 1, mean force dropped). Returns shape ``(K, 3)``.
    """
    f = np.asarray(direction, dtype=np.float64)
    f = (f / np.linalg.norm(f)).reshape(1, 3)
    force = Spreader(grid, "faces", kernel, np.reshape(source, (1, 3))).spread(f)
    u, _ = grid.solve_stokes(force)
    return Spreader(grid, "faces", kernel, targets).interpolate(u)


def hydrodynamic_radius(kernel: str = DEFAULT_KERNEL, grid=None) -> float:
    """Hydrodynamic radius of one regularized point force, measured with the code's own solver.

    The engine spreads a unit force onto the faces, applies the periodic Stokes solve and
    interpolates the velocity back, at 8 sub-cell positions and along 3 directions each; the mean
    self-mobility ``F·U`` is inverted for ``a`` through Hasimoto's periodic correction
    (``docs/ib.md``). The result in grid spacings does not depend on the box to 2e-4; every
    scene uses the value measured on 32 cells, for its fiber length and its tangent field.

    Parameters
    ----------
    kernel : str
        Kernel name.
    grid : activefiber.grid.PeriodicGrid, optional
        Measure on this grid's number of cells and return the radius in its length units;
        default 32 cells with h = 1.

    Returns
    -------
    float
        The radius in the grid's length units (divide by ``grid.h`` for cells).
    """
    if grid is None:
        return _engine.hydrodynamic_radius(kernel)
    return _engine.hydrodynamic_radius(kernel, grid.n) * grid.h
