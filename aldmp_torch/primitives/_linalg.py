r"""The linear algebra of the fits, in two interchangeable forms: eager and traceable.

Every fit solves two kinds of systems: the tridiagonal system of the C2 cubic spline's knot
tangents (:func:`~._spline.spline_tangents`) and the symmetric positive definite normal
equations of a ridge regression (eqs. 21 and 28, :func:`ridge_solve`). The fits assemble each
system once; which solver runs it is an argument (:class:`Solvers`):

- :data:`EAGER` (the library's fits): the Thomas sweep, a Python loop over the K samples
  vectorised over the batch (the same eliminations, in the same order, as the numba kernels),
  and :func:`torch.linalg.solve` (LU with pivoting);
- :data:`TRACEABLE` (the ONNX feature graph, :mod:`.traceable`): the same eliminations as
  parallel prefix scans (``log2`` steps instead of K, any length up to ``2**SCAN_STEPS``, no
  loop to unroll into the graph) and a batched Gauss-Jordan elimination unrolled over the basis
  size (no pivoting: the matrices are SPD).

The forward elimination's :math:`c'_k = u_k / (d_k - l_k c'_{k-1})` is a linear fractional
map of :math:`c'_{k-1}`, so the prefix products of the 2x2 matrices
:math:`[[0, u_k], [-l_k, d_k]]` give all :math:`c'_k` (normalised after every step); the
:math:`d'_k` and the back substitution are affine recurrences, scanned as pairs ``(a, b)``.
Both forms solve the same systems to rounding (tests/test_export_standalone.py).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import torch
from torch import Tensor

__all__ = [
    "SCAN_STEPS",
    "Solvers",
    "EAGER",
    "TRACEABLE",
    "thomas_solve",
    "thomas_sweep_",
    "tridiagonal_solve",
    "spd_solve",
    "ridge_solve",
]

#: Doubling steps of the prefix scans: trajectories up to ``2**SCAN_STEPS`` samples.
SCAN_STEPS = 20


# --------------------------------------------------------------------------------------------
# tridiagonal systems
# --------------------------------------------------------------------------------------------


def thomas_solve(lower: Tensor, diag: Tensor, upper: Tensor, rhs: Tensor) -> Tensor:
    """Solve tridiagonal systems (one per row, shared by the d right-hand sides).

    Parameters
    ----------
    lower, diag, upper : Tensor, shape (B, n)
        Sub-, main and super-diagonal (``lower[:, 0]`` and ``upper[:, -1]`` are ignored).
    rhs : Tensor, shape (B, d, n)

    Returns
    -------
    Tensor, shape (B, d, n)

    The sweep runs over the n unknowns in a time-major, batch-last layout, (n, B) and
    (n, d, B): every step is one contiguous row, and the per-row coefficients broadcast over
    the d right-hand sides along the outer dimension, so the inner loops run over the batch
    (with the batch innermost-but-one, (n, B, d), they ran over d = 3 elements at a time, about
    twice as slow). The scalar recursion (independent of d) is done first; the rows are taken
    as views once (``unbind``), not indexed anew at every step.
    """
    n = diag.shape[1]
    if n == 0:
        return rhs.clone()
    lo, di, up = lower.T.contiguous(), diag.T.contiguous(), upper.T.contiguous()  # (n, B)
    if torch.is_grad_enabled() and any(x.requires_grad for x in (lower, diag, upper, rhs)):
        b, d = rhs.shape[0], rhs.shape[1]
        r = rhs.reshape(b * d, n).T.contiguous().view(n, b, d)
        return _thomas_differentiable(lo, di, up, r).permute(1, 2, 0)
    r = rhs.permute(2, 1, 0).contiguous()  # (n, d, B)
    return thomas_sweep_(lo, di, up, r).permute(2, 1, 0)


def thomas_sweep_(lo: Tensor, di: Tensor, up: Tensor, r: Tensor) -> Tensor:
    """The sweep of :func:`thomas_solve` in place on time-major systems (no autograd).

    Parameters
    ----------
    lo, di, up : Tensor, shape (n, B), contiguous
        Sub-, main and super-diagonal, row ``i`` of every system in ``lo[i]`` etc.
    r : Tensor, shape (n, d, B)
        The right-hand sides, each ``r[i]`` contiguous; overwritten by the solution.

    Returns
    -------
    Tensor
        ``r``.
    """
    n = di.shape[0]
    if n == 0:
        return r
    inv = torch.empty_like(di)
    cp = torch.empty_like(di)
    tmp = torch.empty_like(di[0])
    lo_, di_, up_, inv_, cp_ = (x.unbind(0) for x in (lo, di, up, inv, cp))
    mul, sub, addcmul = torch.mul, torch.sub, torch.addcmul
    torch.reciprocal(di_[0], out=inv_[0])
    mul(up_[0], inv_[0], out=cp_[0])
    for i in range(1, n):
        mul(lo_[i], cp_[i - 1], out=tmp)
        sub(di_[i], tmp, out=inv_[i])
        inv_[i].reciprocal_()
        mul(up_[i], inv_[i], out=cp_[i])
    lo3, inv3, cp3 = (x.unsqueeze(1).unbind(0) for x in (lo, inv, cp))  # (1, B) rows
    r_ = r.unbind(0)
    r_[0].mul_(inv3[0])
    for i in range(1, n):
        addcmul(r_[i], lo3[i], r_[i - 1], value=-1.0, out=r_[i])
        r_[i].mul_(inv3[i])
    for i in range(n - 2, -1, -1):
        addcmul(r_[i], cp3[i], r_[i + 1], value=-1.0, out=r_[i])
    return r


def _thomas_differentiable(lo: Tensor, di: Tensor, up: Tensor, r: Tensor) -> Tensor:
    """The sweep of :func:`thomas_solve` without in-place updates, for autograd (time-major)."""
    n = di.shape[0]
    cp, rp = [up[0] / di[0]], [r[0] / di[0].unsqueeze(-1)]
    for i in range(1, n):
        pivot = di[i] - lo[i] * cp[i - 1]
        cp.append(up[i] / pivot)
        rp.append((r[i] - lo[i].unsqueeze(-1) * rp[i - 1]) / pivot.unsqueeze(-1))
    out = [rp[-1]]
    for i in range(n - 2, -1, -1):
        out.append(rp[i] - cp[i].unsqueeze(-1) * out[-1])
    return torch.stack(out[::-1])


def _earlier(x: Tensor, shift: int, dim: int) -> Tensor:
    """``x`` at index ``i - shift`` along ``dim`` (index clamped at 0)."""
    n = x.shape[dim]
    idx = (torch.arange(n, device=x.device) - shift).clamp_min(0)
    view = [1] * x.dim()
    view[dim] = -1
    return x.gather(dim, idx.view(view).expand(x.shape))


def _mobius_prefix(m: Tensor) -> Tensor:
    """Inclusive prefix products ``P_i = M_i M_{i-1} ... M_0`` of 2x2 matrices (B, n, 2, 2).

    Each product is rescaled by its largest entry (the maps are projective, so only ratios
    matter), which keeps long products finite.
    """
    n = m.shape[1]
    ar = torch.arange(n, device=m.device).view(1, -1, 1, 1)
    p = m
    for j in range(SCAN_STEPS):
        s = 1 << j
        comb = p @ _earlier(p, s, 1)
        comb = comb / comb.abs().amax(dim=(-2, -1), keepdim=True).clamp_min(1e-300)
        p = torch.where(ar >= s, comb, p)
    return p


def _affine_prefix(a: Tensor, b: Tensor) -> Tensor:
    """``x_i = a_i x_{i-1} + b_i`` with ``x_{-1} = 0`` for all i: a (B, n), b (B, d, n)."""
    n = a.shape[1]
    ar = torch.arange(n, device=a.device)
    for j in range(SCAN_STEPS):
        s = 1 << j
        on = ar >= s
        b = torch.where(on.view(1, 1, -1), a.unsqueeze(1) * _earlier(b, s, 2) + b, b)
        a = torch.where(on.view(1, -1), a * _earlier(a, s, 1), a)
    return b


def tridiagonal_solve(lower: Tensor, diag: Tensor, upper: Tensor, rhs: Tensor) -> Tensor:
    """Solve ``lower_i m_{i-1} + diag_i m_i + upper_i m_{i+1} = rhs_i`` by prefix scans.

    The same eliminations as the Thomas algorithm (``lower_0`` and ``upper_{n-1}`` unused),
    evaluated in ``O(log n)`` batched steps instead of a loop over the rows.

    Parameters
    ----------
    lower, diag, upper : Tensor, shape (B, n)
    rhs : Tensor, shape (B, d, n)

    Returns
    -------
    Tensor, shape (B, d, n)
    """
    zero = torch.zeros_like(diag)
    lower = torch.cat([zero[:, :1], lower[:, 1:]], dim=1)
    mats = torch.stack(
        [torch.stack([zero, upper], dim=-1), torch.stack([-lower, diag], dim=-1)], dim=-2
    )
    p = _mobius_prefix(mats)
    c = p[..., 0, 1] / p[..., 1, 1]  # c'_i applied to c'_{-1} = 0
    c_prev = torch.cat([zero[:, :1], c[:, :-1]], dim=1)
    denom = diag - lower * c_prev
    d_prime = _affine_prefix(-lower / denom, rhs / denom.unsqueeze(1))
    back = _affine_prefix((-c).flip(1), d_prime.flip(2))  # m_i = d'_i - c'_i m_{i+1}
    return back.flip(2)


# --------------------------------------------------------------------------------------------
# symmetric positive definite systems and the ridge regression
# --------------------------------------------------------------------------------------------


def spd_solve(gram: Tensor, rhs: Tensor) -> Tensor:
    """Batched Gauss-Jordan solve of symmetric positive definite systems (no pivoting).

    Parameters
    ----------
    gram : Tensor, shape (B, N, N)
    rhs : Tensor, shape (B, N, R)

    Returns
    -------
    Tensor, shape (B, N, R)
    """
    n = int(gram.shape[-1])
    aug = torch.cat([gram, rhs], dim=-1)
    rows = torch.arange(n, device=gram.device).view(1, -1, 1)
    for i in range(n):
        pivot = aug[:, i : i + 1, :] / aug[:, i : i + 1, i : i + 1]
        aug = torch.where(rows == i, pivot, aug - aug[:, :, i : i + 1] * pivot)
    return aug[:, :, n:]


class Solvers(NamedTuple):
    """The two solvers a fit uses: ``tridiagonal(lower, diag, upper, rhs)`` (shapes of
    :func:`thomas_solve`) and ``spd(gram (B, N, N), rhs (B, N, R))``."""

    tridiagonal: Callable[[Tensor, Tensor, Tensor, Tensor], Tensor]
    spd: Callable[[Tensor, Tensor], Tensor]


#: The library's fits: Thomas sweep and LU.
EAGER = Solvers(thomas_solve, torch.linalg.solve)
#: The feature graph: prefix scans and unrolled Gauss-Jordan (traceable, exportable).
TRACEABLE = Solvers(tridiagonal_solve, spd_solve)


def ridge_solve(
    design: Tensor,
    targets: Tensor,
    row_mask: Tensor,
    regularization: float,
    solve: Callable[[Tensor, Tensor], Tensor] = torch.linalg.solve,
) -> Tensor:
    """Batched ridge least squares with per-trajectory design matrices and masked rows.

    Solves ``min_b ||M (A b - f)||^2 + lambda ||b||^2`` per trajectory in float64.

    Parameters
    ----------
    design : Tensor, shape (B, K, N)
    targets : Tensor, shape (B, K, d)
    row_mask : Tensor, shape (B, K) bool
    regularization : float
        ``lambda`` relative to ``trace(A^T M A) / N``.
    solve : callable
        The SPD solver (:class:`Solvers`).

    Returns
    -------
    Tensor, shape (B, d, N), in the dtype of ``design``.
    """
    a = design.to(torch.float64) * row_mask.unsqueeze(-1)
    f = targets.to(torch.float64) * row_mask.unsqueeze(-1)
    gram = a.transpose(1, 2) @ a  # (B, N, N)
    n = gram.shape[-1]
    eye = torch.eye(n, dtype=gram.dtype, device=gram.device)
    trace = (gram * eye).sum(dim=(1, 2))  # torch.diagonal exports to an ill-typed If
    lam = (regularization * trace / n).clamp_min(1e-12)
    gram = gram + lam.view(-1, 1, 1) * eye
    sol = solve(gram, a.transpose(1, 2) @ f)  # (B, N, d)
    return sol.transpose(1, 2).to(design.dtype)
