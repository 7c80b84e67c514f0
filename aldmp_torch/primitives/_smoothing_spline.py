r"""Penalised least-squares cubic splines over a normalised parameter, batched.

Used by ``ALDMPConfig(interpolation="penalized")``: instead of an interpolant through a thinned
subset of the samples, one cubic spline with ``M`` uniform knot intervals on ``p in [0, 1]`` is
fitted to every moving sample by

.. math::

    \min_c \; \sum_k \omega_k \lVert y(p_k) - y_k \rVert^2 + \lambda \int_0^1
    \lVert y''(p) \rVert^2 \, dp, \qquad \sum_k \omega_k = 1,

with quadrature weights ``omega_k`` proportional to the arc length around each sample, so that
the objective approximates an integral over the path and does not depend on how densely the
samples fall (re-timing moves them). Every sample enters with a weight that is continuous in
the data, so no yes/no decision about which samples are used moves the result by more than the
weight of one sample; the penalty averages the measurement noise over a bandwidth of about
``lambda ** 0.25`` (in units of ``p = s / L``), the equivalent kernel of a smoothing spline.

Shapes: ``values (B, K, d)``, ``p (B, K)``, ``weights (B, K)``; coefficients ``(B, M + 3, d)``.
"""

from __future__ import annotations

import torch
from torch import Tensor


def _local_basis(t: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Values and first two derivatives (in ``t``) of the 4 uniform cubic B-splines on a span.

    ``t`` of any shape in [0, 1]; each result has shape ``t.shape + (4,)``.
    """
    t2 = t * t
    t3 = t2 * t
    s = 1 - t
    b = torch.stack([s * s * s, 3 * t3 - 6 * t2 + 4, -3 * t3 + 3 * t2 + 3 * t + 1, t3], -1) / 6
    db = torch.stack([-0.5 * s * s, 1.5 * t2 - 2 * t, -1.5 * t2 + t + 0.5, 0.5 * t2], -1)
    d2b = torch.stack([s, 3 * t - 2, 1 - 3 * t, t], -1)
    return b, db, d2b


def _span(p: Tensor, n_intervals: int) -> tuple[Tensor, Tensor]:
    """Knot span index (long) and local coordinate of each ``p`` in [0, 1]."""
    x = p.clamp(0.0, 1.0) * n_intervals
    j = torch.clamp(torch.floor(x), 0, n_intervals - 1)
    return j.to(torch.long), x - j


def basis_matrices(grid: Tensor, n_intervals: int) -> tuple[Tensor, Tensor, Tensor]:
    """Dense basis matrices (J, M + 3) of the spline and its first two ``p``-derivatives."""
    j, t = _span(grid, n_intervals)
    b, db, d2b = _local_basis(t)
    n_coef = n_intervals + 3
    cols = j.unsqueeze(-1) + torch.arange(4, device=grid.device)
    out = []
    for vals, scale in ((b, 1.0), (db, n_intervals), (d2b, n_intervals**2)):
        m = torch.zeros(grid.shape[0], n_coef, dtype=grid.dtype, device=grid.device)
        out.append(m.scatter_(1, cols, vals * scale))
    return out[0], out[1], out[2]


def roughness_matrix(n_intervals: int, dtype=torch.float64, device=None) -> Tensor:
    """``R_ij = int_0^1 B_i''(p) B_j''(p) dp`` (exact: 2-point Gauss rule per span)."""
    g = 0.5 / 3**0.5
    nodes = torch.tensor([0.5 - g, 0.5 + g], dtype=dtype, device=device)
    spans = torch.arange(n_intervals, dtype=dtype, device=device)
    grid = ((spans.unsqueeze(1) + nodes) / n_intervals).reshape(-1)
    _, _, d2 = basis_matrices(grid, n_intervals)
    return (d2.T @ d2) * (0.5 / n_intervals)


def fit_penalized_spline(
    values: Tensor, p: Tensor, weights: Tensor, n_intervals: int, penalty: float
) -> Tensor:
    """Coefficients (B, M + 3, d) of the penalised least-squares spline (module docstring).

    ``weights`` (B, K) are normalised here (padding must carry weight 0); the solve is in float64.
    """
    b, k, d = values.shape
    f64 = torch.float64
    n_coef = n_intervals + 3
    w = weights.to(f64)
    w = w / w.sum(1, keepdim=True).clamp_min(torch.finfo(f64).tiny)
    j, t = _span(p.to(f64), n_intervals)
    basis, _, _ = _local_basis(t)  # (B, K, 4)
    cols = j.unsqueeze(-1) + torch.arange(4, device=p.device)  # (B, K, 4)
    wb = basis * w.unsqueeze(-1)
    # Normal matrix: the 4 x 4 outer products of every sample, scattered into (B, n_coef^2).
    flat = (cols.unsqueeze(-1) * n_coef + cols.unsqueeze(-2)).reshape(b, -1)
    outer = (wb.unsqueeze(-1) * basis.unsqueeze(-2)).reshape(b, -1)
    gram = torch.zeros(b, n_coef * n_coef, dtype=f64, device=p.device)
    gram = gram.scatter_add(1, flat, outer).reshape(b, n_coef, n_coef)
    # Fitted relative to the first sample, so that the tiny ridge below does not break the
    # translation invariance (the B-splines sum to 1: adding y_0 to every coefficient adds it
    # to the curve).
    origin = values[:, :1].to(f64)
    rhs_vals = wb.unsqueeze(-1) * (values.to(f64) - origin).unsqueeze(-2)  # (B, K, 4, d)
    rhs = torch.zeros(b, n_coef, d, dtype=f64, device=p.device)
    idx = cols.reshape(b, -1, 1).expand(-1, -1, d)
    rhs = rhs.scatter_add(1, idx, rhs_vals.reshape(b, -1, d))
    rough = roughness_matrix(n_intervals, f64, p.device)
    # A tiny ridge keeps spans without samples (and a zero penalty) well posed.
    ridge = 1e-12 * torch.eye(n_coef, dtype=f64, device=p.device)
    chol = torch.linalg.cholesky(gram + penalty * rough + ridge)
    return torch.cholesky_solve(rhs, chol) + origin
