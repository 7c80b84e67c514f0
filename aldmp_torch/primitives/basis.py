"""Phase variable, radial basis functions and the learned terms built on them.

Notation follows the paper: phase ``x`` (eqs. 3, 11, 12), basis centres ``c_i`` (eq. 25) and widths
``h_i`` (eq. 26), the forcing term ``F(x)`` (eq. 4) and the speed profile ``s_dot(x)`` (eq. 27).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

__all__ = [
    "basis_centers",
    "basis_widths",
    "normalized_basis",
    "phase_of_fraction",
    "forcing_term",
    "speed_profile",
    "ridge_projection",
]


def basis_centers(
    n_basis: int, alpha_x: float, *, dtype: torch.dtype = torch.float64, device=None
) -> Tensor:
    """Centres of the Gaussian basis functions along the phase, eq. (25).

    ``c_i = exp(-alpha_x (i - 1) / (N - 1))``, ``i = 1..N``; a single basis function sits at 1.

    Returns
    -------
    Tensor, shape (N,)
    """
    if n_basis < 1:
        raise ValueError(f"n_basis must be >= 1, got {n_basis}")
    if n_basis == 1:
        return torch.ones(1, dtype=dtype, device=device)
    i = torch.arange(n_basis, dtype=dtype, device=device)
    return torch.exp(-alpha_x * i / (n_basis - 1))


def basis_widths(centers: Tensor) -> Tensor:
    """Widths of the basis functions, eq. (26): ``h_i = 2 / (c_{i+1} - c_i)^2``, ``h_N = h_{N-1}``.

    Parameters
    ----------
    centers : Tensor, shape (N,)

    Returns
    -------
    Tensor, shape (N,)
    """
    if centers.numel() == 1:
        return torch.ones_like(centers)
    h = 2.0 / (centers[1:] - centers[:-1]) ** 2
    return torch.cat([h, h[-1:]])


def normalized_basis(x: Tensor, n_basis: int, alpha_x: float) -> Tensor:
    """Normalised basis ``Psi_i(x) / sum_j Psi_j(x)`` of eqs. (4), (22) and (27).

    Parameters
    ----------
    x : Tensor, shape (...)
        Phase values.
    n_basis : int
        Number of basis functions N (or M for the speed profile).
    alpha_x : float
        Phase decay constant.

    Returns
    -------
    Tensor, shape (..., N)
        Rows sum to one. Computed stably in log space, so no row is ever 0/0.
    """
    c = basis_centers(n_basis, alpha_x, dtype=x.dtype, device=x.device)
    h = basis_widths(c)
    logits = -h * (x.unsqueeze(-1) - c) ** 2
    return torch.softmax(logits, dim=-1)


def phase_of_fraction(fraction: Tensor, alpha_x: float) -> Tensor:
    """Phase at a normalised arc length or time ``fraction = s / L``, eq. (12)."""
    return torch.exp(-alpha_x * fraction)


def forcing_term(x: Tensor, weights: Tensor, amplitude: Tensor, alpha_x: float) -> Tensor:
    """Forcing term ``F(x)`` of eq. (4), batched.

    Parameters
    ----------
    x : Tensor, shape (B,)
        Current phase of each trajectory.
    weights : Tensor, shape (B, d, N)
    amplitude : Tensor, shape (B, d)
        The diagonal scaling: ``g - y0`` in the paper's eq. (4) (``scaling="goal"``), ``L`` for
        ``scaling="length"``, 1 for ``scaling="none"``.
    alpha_x : float

    Returns
    -------
    Tensor, shape (B, d)
    """
    psi = normalized_basis(x, weights.shape[-1], alpha_x)  # (B, N)
    return amplitude * torch.einsum("bdn,bn->bd", weights, psi) * x.unsqueeze(-1)


def speed_profile(x: Tensor, speed_weights: Tensor, alpha_x: float) -> Tensor:
    """Speed ``s_dot(x) = 1 + (sum_i v_i Psi_i(x) / sum_i Psi_i(x)) x``, eq. (27).

    Parameters
    ----------
    x : Tensor, shape (B,) or (B, T)
    speed_weights : Tensor, shape (B, M)

    Returns
    -------
    Tensor, same shape as ``x``
    """
    psi = normalized_basis(x, speed_weights.shape[-1], alpha_x)
    if x.dim() == 1:
        return 1.0 + (psi * speed_weights).sum(-1) * x
    return 1.0 + torch.einsum("btm,bm->bt", psi, speed_weights) * x


def ridge_projection(design: Tensor, regularization: float) -> Tensor:
    """Matrix ``P`` with ``b = P^T f`` the ridge least-squares solution of ``A b = f``.

    ``P = A (A^T A + lambda I)^{-1}`` with ``lambda = regularization * trace(A^T A) / N``; computed
    in float64 and returned in the dtype of ``design``.

    Parameters
    ----------
    design : Tensor, shape (K, N)

    Returns
    -------
    Tensor, shape (K, N)
    """
    a = design.to(torch.float64)
    gram = a.T @ a
    n = gram.shape[0]
    lam = regularization * torch.trace(gram) / n
    gram = gram + lam * torch.eye(n, dtype=gram.dtype, device=gram.device)
    proj = torch.linalg.solve(gram, a.T).T
    return proj.to(design.dtype)


def _check_alpha(alpha_x: float) -> None:
    if not (alpha_x > 0 and math.isfinite(alpha_x)):
        raise ValueError(f"alpha_x must be a positive finite number, got {alpha_x}")
