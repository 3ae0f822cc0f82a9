"""Linear stability of the coaligned fiber–suspension state (paper, "Linear stability analysis").

Base state: a space-filling fiber along ẑ (τ = ẑ), no flow, and the suspension in the
equilibrium ``Ψ_0 ∝ exp(ξ cos²θ)`` with **ξ = β / (2 D_R)**. Plane-wave perturbations
``e^{σt + ik·x}`` of the traceless ``Q'`` (5 unknowns) and of ``τ' ⊥ ẑ`` (2 unknowns), with the
velocity eliminated by the Fourier Stokes solve, give a 7x7 eigenvalue problem ``σ v = L v``;
``docs/stability.md`` derives ``L``. The fourth-moment perturbation is the Bingham one,
``S' = T_0:B' - S_0(Q_0:B')`` with ``B'`` from ``Q' = S_0:B' - Q_0(Q_0:B')``.

Public functions:

- ``spectrum(beta, D_R, khat, ...)``: the 7 eigenvalues, largest real part first;
- ``growth_rate(beta, D_R, khat, ...)``: largest real part over the suspension modes;
- ``growth_map(betas, D_Rs, khat, ...)``: the same on a (β, D_R) grid, vectorized;
- ``linear_operator(...)``: the matrix ``L`` itself; ``isotropic_growth_rate``,
  ``isotropic_threshold``: the closed forms at β = 0 (``1/5 - 6 D_R``, threshold 1/30);
- ``equilibrium_distribution``, ``equilibrium_moments`` and the Bingham helpers, from
  ``activefiber._equilibrium``.

Conventions: ``(∇u)_ij = ∂u_i/∂x_j`` so ``∇ -> ik`` gives ``∇u = i u kᵀ``; ``σ_a = sign(α)``
(-1 extensile, +1 contractile); ``sigma_b`` is the optional particle constraint stress
``σ_b S_B:E`` added to the Stokes stress (absent from the paper's equations; with it the
isotropic threshold moves from 1/30 to 1/32 at σ_b = 1). The fiber force density is the paper's
Eulerian ``F = -β ∂_s[(I - ττ)·Q·τ] - E ∂_s^4 X`` with ``∂_s = τ·∇``. Units: the paper's
dimensionless ones (time in units of the active time scale).

Pure NumPy/SciPy: importing this module does not load the Rust engine.
"""

from __future__ import annotations

import math

import numpy as np

from ._equilibrium import (
    TRACELESS_BASIS,
    _moments_for_linearization,
    bprime_from_qprime,
    covariance_from_moments,
    equilibrium_distribution,
    equilibrium_moments,
    mixed_moment,
    qprime_from_bprime,
    sprime_from_bprime,
    sprime_zz_from_moments,
)

__all__ = [
    "spectrum",
    "growth_rate",
    "growth_map",
    "linear_operator",
    "isotropic_growth_rate",
    "isotropic_threshold",
    "xi_of",
    "equilibrium_distribution",
    "equilibrium_moments",
    "mixed_moment",
    "qprime_from_bprime",
    "bprime_from_qprime",
    "sprime_from_bprime",
    "N_SUSPENSION",
    "N_FIBER",
]

N_SUSPENSION = 5  # coordinates of the traceless Q' in TRACELESS_BASIS
N_FIBER = 2  # x and y components of τ'
_Z = np.array([0.0, 0.0, 1.0])
_PERP = np.eye(3) - np.outer(_Z, _Z)
_KHAT_UNIT_TOL = 1e-9
_KZ_ZERO_TOL = 1e-12


def xi_of(beta, D_R):
    """Alignment strength ``ξ = β / (2 D_R)`` of the equilibrium (0 when β = 0, even at D_R = 0).

    Parameters
    ----------
    beta, D_R : array_like
        Alignment coefficient and rotational diffusivity (dimensionless, inverse time);
        broadcast together. ``D_R = 0`` is allowed only with ``β = 0``.

    Returns
    -------
    ndarray
        ξ, broadcast shape.
    """
    beta, D_R = np.broadcast_arrays(np.asarray(beta, dtype=float), np.asarray(D_R, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(beta == 0, 0.0, beta / (2.0 * np.where(D_R == 0, 1.0, D_R)))


def _check_scalar(name, value, *, minimum=None):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if minimum is not None and v < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value!r}")
    return v


def _check_khat(khat):
    k = np.asarray(khat, dtype=float)
    if k.shape != (3,) or not np.all(np.isfinite(k)):
        raise ValueError(f"khat must be a finite 3-vector, got {khat!r}")
    norm = float(np.linalg.norm(k))
    if abs(norm - 1.0) > _KHAT_UNIT_TOL:
        raise ValueError(
            f"khat must be a unit vector (|khat| = 1 within {_KHAT_UNIT_TOL:g}), got |khat| = {norm!r}"
        )
    return k / norm


def _check_parameters(beta, D_R, khat, sigma_a, sigma_b, D_T, E, k):
    beta = np.asarray(beta, dtype=float)
    D_R = np.asarray(D_R, dtype=float)
    if not np.all(np.isfinite(beta)):
        raise ValueError(f"beta must be finite, got {beta!r}")
    if not np.all(np.isfinite(D_R)) or np.any(D_R < 0):
        raise ValueError(f"D_R must be finite and >= 0, got {D_R!r}")
    if np.any((D_R == 0) & (beta != 0)):
        raise ValueError(
            "D_R = 0 with beta != 0 makes ξ = β/(2 D_R) infinite: D_R must be > 0 when beta != 0"
        )
    scalars = dict(
        sigma_a=_check_scalar("sigma_a", sigma_a),
        sigma_b=_check_scalar("sigma_b", sigma_b, minimum=0.0),
        D_T=_check_scalar("D_T", D_T, minimum=0.0),
        E=_check_scalar("E", E, minimum=0.0),
        k=_check_scalar("k", k),
    )
    if scalars["k"] <= 0:
        raise ValueError(f"k (the wavenumber |k|) must be > 0, got {k!r}")
    return beta, D_R, _check_khat(khat), scalars


def _velocity_operator(kvec, s0, sigma_b):
    """3x3 matrix ``M`` with ``u = M r`` solving ``A u + i k q = r``, ``k·u = 0``, where
    ``A u = |k|² u + σ_b (S_0:sym(u kᵀ))·k`` is the Fourier viscous operator. Shape ``s + (3, 3)``."""
    k2 = kvec @ kvec
    kh = kvec / np.sqrt(k2)
    # Orthonormal basis of the plane ⊥ k: the velocity lives there and the pressure drops out.
    seed = np.eye(3)[np.argmin(np.abs(kh))]
    e1 = np.cross(kh, seed)
    e1 /= np.linalg.norm(e1)
    plane = np.stack([e1, np.cross(kh, e1)], axis=1)  # (3, 2)
    a = k2 * np.eye(3) + sigma_b * np.einsum("...ijml,j,l->...im", s0, kvec, kvec)
    reduced = np.einsum("ia,...ij,jb->...ab", plane, a, plane)
    return np.einsum("ia,...ab,jb->...ij", plane, np.linalg.inv(reduced), plane)


def _columns():
    """The 7 unit states: Q' = E_a (a < 5), then τ' = x̂, ŷ. Shapes (7, 3, 3) and (7, 3)."""
    q = np.zeros((N_SUSPENSION + N_FIBER, 3, 3))
    q[:N_SUSPENSION] = TRACELESS_BASIS
    tau = np.zeros((N_SUSPENSION + N_FIBER, 3))
    tau[N_SUSPENSION, 0] = tau[N_SUSPENSION + 1, 1] = 1.0
    return q, tau


def _rates(beta, D_R, khat, sigma_a, sigma_b, D_T, E, k):
    """Time derivatives ``(dQ'/dt, dτ'/dt)`` of the 7 unit states, as full tensors.

    ``beta``, ``D_R`` of a common shape ``s``; returns complex arrays of shapes
    ``s + (7, 3, 3)`` and ``s + (7, 3)``. Arguments are assumed checked.
    """
    xi = xi_of(beta, D_R)
    q0, s0, t0zz = _moments_for_linearization(xi)
    kvec = k * khat
    kz = kvec[2]
    qc, tc = _columns()
    b = beta[..., None, None, None]

    # S':ẑẑ for each column through the Bingham map (zero for the τ' columns).
    bcoef = np.linalg.inv(covariance_from_moments(q0, s0))  # column a: B' coordinates for Q' = E_a
    bprime = np.einsum("...ba,bij->...aij", bcoef, TRACELESS_BASIS)
    spzz = np.zeros(xi.shape + (N_SUSPENSION + N_FIBER, 3, 3))
    spzz[..., :N_SUSPENSION, :, :] = sprime_zz_from_moments(q0, s0, t0zz, bprime)

    # Fiber force density f' = -β ∂_z g' - E ∂_z^3 τ',  g' = (I - ẑẑ)Q'ẑ + (Q0_⊥ - Q0_zz) τ'.
    anis = (q0[..., 0, 0] - q0[..., 2, 2])[..., None, None]
    g = np.einsum("ij,njk,k->ni", _PERP, qc, _Z) + anis * tc
    force = -b[..., 0] * (1j * kz) * g - E * (1j * kz) ** 3 * tc
    # Stokes: u = M (σ_a i Q'·k + f').
    rhs = sigma_a * 1j * np.einsum("nij,j->ni", qc, kvec) + force
    u = np.einsum("...ij,...nj->...ni", _velocity_operator(kvec, s0, sigma_b), rhs)
    gradu = 1j * u[..., :, None] * kvec
    strain = 0.5 * (gradu + np.swapaxes(gradu, -1, -2))

    q0n = q0[..., None, :, :]
    zt = _Z[:, None] * tc[:, None, :] + tc[:, :, None] * _Z[None, :]  # ẑτ' + τ'ẑ, (7, 3, 3)
    zz = np.outer(_Z, _Z)
    flow = (
        gradu @ q0n + q0n @ np.swapaxes(gradu, -1, -2) - 2 * np.einsum("...ijkl,...nkl->...nij", s0, strain)
    )
    align = zt @ q0n + q0n @ zt + zz @ qc + qc @ zz - 2 * spzz - 2 * np.einsum("...ijkl,nkl->...nij", s0, zt)
    relax = (6 * D_R + D_T * k * k)[..., None, None, None] * qc
    dq = flow + b * align - relax
    dtau = 1j * kz * np.einsum("ij,...nj->...ni", _PERP, u)
    return dq, dtau


def linear_operator(beta, D_R, khat, sigma_a=-1.0, sigma_b=0.0, D_T=0.0, E=0.0, k=1.0):
    """The matrix ``L`` of the linearized dynamics ``σ v = L v`` for one plane wave.

    ``v = (q_1..q_5, τ'_x, τ'_y)``: ``q_a`` are the coordinates of ``Q'`` in the orthonormal
    traceless basis ``activefiber._equilibrium.TRACELESS_BASIS`` ((xx-yy)/√2, (xy+yx)/√2,
    (xz+zx)/√2, (yz+zy)/√2, (2zz-xx-yy)/√6).

    Parameters
    ----------
    beta : float or array_like
        Alignment strength β (β_p = β_f), shape ``s``.
    D_R : float or array_like
        Rotational diffusivity, ``>= 0``, broadcast with ``beta``.
    khat : array_like, shape (3,)
        Unit wave direction.
    sigma_a : float
        Sign of the dipole strength: -1 extensile (default), +1 contractile, 0 passive.
    sigma_b : float
        Coefficient of the optional constraint stress ``σ_b S_B:E``, ``>= 0`` (default 0).
    D_T : float
        Translational diffusivity, ``>= 0``; adds ``-D_T k²`` to the Q' equation.
    E : float
        Fiber bending modulus, ``>= 0``.
    k : float
        Wavenumber ``|k| > 0``; the spectrum depends on it only through ``D_T`` and ``E``.

    Returns
    -------
    ndarray, complex
        Shape ``s + (7, 7)``.
    """
    beta, D_R, khat, p = _check_parameters(beta, D_R, khat, sigma_a, sigma_b, D_T, E, k)
    return _operator(*np.broadcast_arrays(beta, D_R), khat, p)


def _operator(beta, D_R, khat, p):
    """``L`` from checked arguments of a common shape ``s``: project the unit states' rates."""
    dq, dtau = _rates(beta, D_R, khat, **p)
    top = np.einsum("aij,...nij->...an", TRACELESS_BASIS, dq)
    return np.concatenate([top, np.swapaxes(dtau[..., :2], -1, -2)], axis=-2)


def _sort_desc(eigs):
    order = np.argsort(-eigs.real, axis=-1, kind="stable")
    return np.take_along_axis(eigs, order, axis=-1)


def spectrum(beta, D_R, khat, sigma_a=-1.0, sigma_b=0.0, D_T=0.0, E=0.0, k=1.0):
    """All 7 eigenvalues σ of the linearized problem, largest real part first.

    Parameters are those of ``linear_operator``. When the fiber modes decouple (``k̂ ⊥ ẑ``, or
    ``β = 0`` with ``E = 0``) two of the eigenvalues are exactly 0 (neutral τ' modes).

    Returns
    -------
    ndarray, complex
        Shape ``s + (7,)``, in units of the inverse active time.
    """
    return _sort_desc(np.linalg.eigvals(linear_operator(beta, D_R, khat, sigma_a, sigma_b, D_T, E, k)))


def _fiber_modes_decouple(beta, khat, E):
    """True where the τ' modes are exactly neutral and uncoupled: ``k_z = 0`` (no fiber force,
    no tangent rotation) or ``β = 0`` and ``E = 0`` (no fiber force, no alignment torque)."""
    if abs(khat[2]) <= _KZ_ZERO_TOL:
        return np.ones(np.shape(beta), dtype=bool)
    return (np.asarray(beta) == 0) & (E == 0)


_CHUNK = 2048  # grid points per batched solve: bounds the memory of the moment tensors


def _growth(beta, D_R, khat, p):
    beta, D_R = np.broadcast_arrays(beta, D_R)
    if beta.size > _CHUNK:
        flat_b, flat_d = beta.ravel(), D_R.ravel()
        parts = [
            _growth_batch(flat_b[i : i + _CHUNK], flat_d[i : i + _CHUNK], khat, p)
            for i in range(0, beta.size, _CHUNK)
        ]
        return np.concatenate(parts).reshape(beta.shape)
    return _growth_batch(beta, D_R, khat, p)


def _growth_batch(beta, D_R, khat, p):
    full = _operator(beta, D_R, khat, p)
    rate = np.linalg.eigvals(full).real.max(axis=-1)
    decoupled = _fiber_modes_decouple(beta, khat, p["E"])
    if np.any(decoupled):
        # Block-triangular: the suspension modes are the eigenvalues of the Q'Q' block.
        block = full[..., :N_SUSPENSION, :N_SUSPENSION][decoupled]
        rate = np.array(rate, copy=True)
        rate[decoupled] = np.linalg.eigvals(block).real.max(axis=-1)
    return rate


def growth_rate(beta, D_R, khat, sigma_a=-1.0, sigma_b=0.0, D_T=0.0, E=0.0, k=1.0):
    """Growth rate ``max Re σ`` of the suspension modes.

    The τ' modes that decouple from the suspension (``k̂ ⊥ ẑ``, or ``β = 0`` and ``E = 0``) are
    exactly neutral and excluded, as in the paper; otherwise all 7 modes count. At β = 0 this is
    ``(1/5)/(1 + σ_b/15) - 6 D_R - D_T k²`` for extensile suspensions.

    Parameters are those of ``linear_operator``; scalar β and D_R give a float.

    Returns
    -------
    float or ndarray
        Inverse active time; shape of the broadcast ``beta``, ``D_R``.
    """
    beta, D_R, khat, p = _check_parameters(beta, D_R, khat, sigma_a, sigma_b, D_T, E, k)
    rate = _growth(beta, D_R, khat, p)
    return float(rate) if np.ndim(rate) == 0 else rate


def growth_map(betas, D_Rs, khat, sigma_a=-1.0, sigma_b=0.0, D_T=0.0, E=0.0, k=1.0):
    """Growth rate on the grid ``betas x D_Rs`` (one batched eigen-solve).

    Parameters
    ----------
    betas : array_like, shape (nb,)
        Alignment strengths (rows of the result).
    D_Rs : array_like, shape (nd,)
        Rotational diffusivities, ``>= 0`` (columns of the result).
    khat, sigma_a, sigma_b, D_T, E, k
        As in ``linear_operator``.

    Returns
    -------
    ndarray, shape (nb, nd)
        ``growth_rate(betas[i], D_Rs[j], ...)`` at ``[i, j]``.
    """
    betas = np.asarray(betas, dtype=float)
    D_Rs = np.asarray(D_Rs, dtype=float)
    if betas.ndim != 1 or D_Rs.ndim != 1:
        raise ValueError(f"betas and D_Rs must be 1-D, got shapes {betas.shape} and {D_Rs.shape}")
    bb, dd = np.meshgrid(betas, D_Rs, indexing="ij")
    bb, dd, khat, p = _check_parameters(bb, dd, khat, sigma_a, sigma_b, D_T, E, k)
    return _growth(bb, dd, khat, p)


def isotropic_growth_rate(D_R, sigma_b=0.0, D_T=0.0, k=1.0):
    """Closed form at β = 0 for an extensile suspension: ``(1/5)/(1 + σ_b/15) - 6 D_R - D_T k²``.

    The shear mode ``Q' = (k̂e + ek̂)/2`` (``e ⊥ k̂``) drives ``E' = Q'/(2(1 + σ_b/15))``, and the
    isotropic ``∇u·Q_0 + Q_0·∇uᵀ - 2 S_0:E' = (2/3 - 4/15) E' = (2/5) E'``.
    """
    return 0.2 / (1.0 + sigma_b / 15.0) - 6.0 * np.asarray(D_R, dtype=float) - D_T * k * k


def isotropic_threshold(sigma_b=0.0):
    """``D_R`` below which the isotropic extensile suspension is unstable (D_T = 0):
    ``(1/30)/(1 + σ_b/15)``, i.e. 1/30 without the constraint stress and 1/32 at σ_b = 1."""
    return (1.0 / 30.0) / (1.0 + sigma_b / 15.0)
