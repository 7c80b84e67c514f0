"""The basis functions of every fit, the phase variable and the learned terms built on them.

Notation follows the paper: phase ``x`` (eqs. 3, 11, 12), basis centres ``c_i`` (eq. 25) and widths
``h_i`` (eq. 26), the forcing term ``F(x)`` (eq. 4) and the speed profile ``s_dot(x)`` (eq. 27).

This module is the one home of the basis families. :data:`BASES` maps a name to a function
``(grid (...,), n_basis, **options) -> (..., n_basis)``; every fit (the eager torch code, the
projections of the numba kernels' targets and the traceable feature graph) builds its design
matrix through :func:`design_matrix` with the name and options its config gives
(``config.basis``, ``config.basis_options``). Adding a family is one function here and one entry
in :data:`BASES`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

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
    "bspline_basis",
    "BASES",
    "design_matrix",
    "basis_projection",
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


def bspline_basis(u: Tensor, n_basis: int, degree: int = 3) -> Tensor:
    """Clamped uniform B-spline basis functions at ``u`` in [0, 1] (Cox-de Boor recursion).

    Parameters
    ----------
    u : Tensor, shape (J,)

    Returns
    -------
    Tensor, shape (J, n_basis); rows sum to one.
    """
    p = degree
    n_inner = n_basis - p - 1
    inner = torch.linspace(0.0, 1.0, n_inner + 2, dtype=u.dtype, device=u.device)[1:-1]
    knots = torch.cat([u.new_zeros(p + 1), inner, u.new_ones(p + 1)])
    uu = u.clamp(0.0, 1.0).unsqueeze(-1)
    # Degree 0: indicator of the knot span (the last span is closed at u = 1).
    left, right = knots[:-1], knots[1:]
    basis = ((uu >= left) & (uu < right)).to(u.dtype)
    last_span = int(torch.nonzero(right > left).flatten()[-1])
    basis[:, last_span] = torch.where(u >= 1.0, torch.ones_like(u), basis[:, last_span])
    for q in range(1, p + 1):
        n_fun = basis.shape[1] - 1
        k0, kq = knots[:n_fun], knots[q : q + n_fun]
        k1, kq1 = knots[1 : 1 + n_fun], knots[q + 1 : q + 1 + n_fun]
        d1, d2 = kq - k0, kq1 - k1
        a = torch.where(d1 > 0, (uu - k0) / torch.where(d1 > 0, d1, 1.0), 0.0)
        c = torch.where(d2 > 0, (kq1 - uu) / torch.where(d2 > 0, d2, 1.0), 0.0)
        basis = a * basis[:, :-1] + c * basis[:, 1:]
    return basis


def _gaussian(x: Tensor, n_basis: int, alpha_x: float) -> Tensor:
    return normalized_basis(x, n_basis, alpha_x)


#: The basis families by name: ``(grid (...,), n_basis, **options) -> (..., n_basis)``.
#: ``"gaussian"``: the normalised Gaussians of eqs. (4), (22), (25)-(27) over the phase ``x``
#: (option ``alpha_x``), used by the AL-DMP (weights and speed profile) and the DMP;
#: ``"bspline"``: clamped uniform B-splines over normalised time ``u`` (option ``degree``;
#: ``grid`` of shape (J,)), used by the B-spline features.
BASES: dict[str, Callable[..., Tensor]] = {"gaussian": _gaussian, "bspline": bspline_basis}


def design_matrix(name: str, grid: Tensor, n_basis: int, **options) -> Tensor:
    """The basis ``name`` of :data:`BASES` at ``grid``: shape ``grid.shape + (n_basis,)``."""
    try:
        basis = BASES[name]
    except KeyError:
        raise ValueError(f"unknown basis {name!r}; known: {sorted(BASES)}") from None
    return basis(grid, n_basis, **options)


def basis_projection(
    name: str, grid: Tensor, n_basis: int, regularization: float, **options
) -> Tensor:
    """:func:`ridge_projection` of the design matrix of basis ``name`` at ``grid`` (J,): (J, N)."""
    return ridge_projection(design_matrix(name, grid, n_basis, **options), regularization)


def phase_of_fraction(fraction: Tensor, alpha_x: float) -> Tensor:
    """Phase at a normalised arc length or time ``fraction = s / L``, eq. (12)."""
    return torch.exp(-alpha_x * fraction)


def forcing_term(
    x: Tensor,
    weights: Tensor,
    amplitude: Tensor,
    alpha_x: float,
    basis: str = "gaussian",
    basis_options: dict | None = None,
) -> Tensor:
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
    basis, basis_options : str, dict, optional
        The basis family of the weights (:data:`BASES`, the fit's ``config.basis`` and
        ``config.basis_options``; default: the Gaussians of eq. 4 with ``alpha_x``).

    Returns
    -------
    Tensor, shape (B, d)
    """
    options = {"alpha_x": alpha_x} if basis_options is None else basis_options
    psi = design_matrix(basis, x, weights.shape[-1], **options)  # (B, N)
    return amplitude * torch.einsum("bdn,bn->bd", weights, psi) * x.unsqueeze(-1)


def speed_profile(
    x: Tensor,
    speed_weights: Tensor,
    alpha_x: float,
    basis: str = "gaussian",
    basis_options: dict | None = None,
) -> Tensor:
    """Speed ``s_dot(x) = 1 + (sum_i v_i Psi_i(x) / sum_i Psi_i(x)) x``, eq. (27).

    Parameters
    ----------
    x : Tensor, shape (B,) or (B, T)
    speed_weights : Tensor, shape (B, M)
    basis, basis_options : str, dict, optional
        As in :func:`forcing_term`.

    Returns
    -------
    Tensor, same shape as ``x``
    """
    options = {"alpha_x": alpha_x} if basis_options is None else basis_options
    psi = design_matrix(basis, x, speed_weights.shape[-1], **options)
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
