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


def _band(dense: Tensor) -> Tensor:
    """Upper band ``(n, 4)`` of a symmetric matrix with bandwidth 3: ``band[i, o] = A[i, i + o]``."""
    n = dense.shape[-1]
    out = dense.new_zeros(n, 4)
    for o in range(4):
        out[: n - o, o] = torch.diagonal(dense, offset=o)
    return out


def banded_cholesky_solve(band: Tensor, rhs: Tensor) -> Tensor:
    """Solve ``A x = rhs`` for symmetric positive definite ``A`` of bandwidth 3, batched.

    ``band`` (B, n, 4) holds ``A[i, i + o]``; ``rhs`` (B, n, d). A loop over the n rows with
    vector operations over the batch: O(B n) work instead of the O(B n^3) of a dense solve.
    """
    b, n, _ = band.shape
    # lower[i][o] = L[i, i - o] for o = 0..3 (L the Cholesky factor, A = L L^T)
    lower: list[list[Tensor]] = []
    for i in range(n):
        row = []
        for o in range(3, 0, -1):  # L[i, j] for j = i - 3 .. i - 1
            j = i - o
            if j < 0:
                row.append(None)
                continue
            acc = band[:, j, o]  # A[i, j] = A[j, i]
            for k in range(max(0, i - 3), j):  # minus sum_k L[i, k] L[j, k]
                acc = acc - _entry(lower, row, i, k) * _entry(lower, None, j, k)
            row.append(acc / lower[j][0])
        diag = band[:, i, 0]
        for k in range(max(0, i - 3), i):
            diag = diag - _entry(lower, row, i, k) ** 2
        full = [None] * 4
        full[0] = diag.clamp_min(torch.finfo(diag.dtype).tiny).sqrt()
        for idx, o in enumerate(range(3, 0, -1)):
            full[o] = row[idx]
        lower.append(full)
    # forward: L z = rhs, then back: L^T x = z
    z: list[Tensor] = []
    for i in range(n):
        acc = rhs[:, i]
        for o in range(1, 4):
            if i - o >= 0:
                acc = acc - lower[i][o].unsqueeze(-1) * z[i - o]
        z.append(acc / lower[i][0].unsqueeze(-1))
    x: list[Tensor] = [None] * n  # type: ignore[list-item]
    for i in range(n - 1, -1, -1):
        acc = z[i]
        for o in range(1, 4):
            if i + o < n:
                acc = acc - lower[i + o][o].unsqueeze(-1) * x[i + o]
        x[i] = acc / lower[i][0].unsqueeze(-1)
    return torch.stack(x, 1)


def _entry(lower, row, i: int, k: int) -> Tensor:
    """``L[i, k]`` while row ``i`` is being built (``row``) or from the finished rows."""
    o = i - k
    if row is not None:
        return row[3 - o]
    return lower[i][o]


def penalty_band(n_intervals: int, penalty: float, device=None) -> Tensor:
    """``penalty`` times the upper band (M + 3, 4) of :func:`roughness_matrix`, float64."""
    return penalty * _band(roughness_matrix(n_intervals, torch.float64, device))


def fit_penalized_spline(
    values: Tensor,
    p: Tensor,
    weights: Tensor,
    n_intervals: int,
    penalty: float,
    band_penalty: Tensor | None = None,
) -> Tensor:
    """Coefficients (B, M + 3, d) of the penalised least-squares spline (module docstring).

    ``weights`` (B, K) are normalised here (padding must carry weight 0); the solve is in float64
    (banded Cholesky: the normal matrix of cubic B-splines has bandwidth 3). ``band_penalty``:
    :func:`penalty_band` when already computed (a constant of the feature graph).
    """
    b, k, d = values.shape
    f64 = torch.float64
    n_coef = n_intervals + 3
    w = weights.to(f64)
    w = w / w.sum(1, keepdim=True).clamp_min(torch.finfo(f64).tiny)
    j, t = _span(p.to(f64), n_intervals)
    basis, _, _ = _local_basis(t)  # (B, K, 4)
    wb = basis * w.unsqueeze(-1)
    # Upper band of the normal matrix: sample k adds wb_a b_c at (j + a, offset c - a), c >= a.
    pairs = [(a, c) for a in range(4) for c in range(a, 4)]
    flat = torch.stack([(j + a) * 4 + (c - a) for a, c in pairs], -1).reshape(b, -1)
    vals = torch.stack([wb[..., a] * basis[..., c] for a, c in pairs], -1).reshape(b, -1)
    band = torch.zeros(b, n_coef * 4, dtype=f64, device=p.device)
    band = band.scatter_add(1, flat, vals).reshape(b, n_coef, 4)
    # Fitted relative to the first sample, so that the tiny ridge below does not break the
    # translation invariance (the B-splines sum to 1: adding y_0 to every coefficient adds it
    # to the curve).
    origin = values[:, :1].to(f64)
    cols = j.unsqueeze(-1) + torch.arange(4, device=p.device)  # (B, K, 4)
    rhs_vals = wb.unsqueeze(-1) * (values.to(f64) - origin).unsqueeze(-2)  # (B, K, 4, d)
    rhs = torch.zeros(b, n_coef, d, dtype=f64, device=p.device)
    idx = cols.reshape(b, -1, 1).expand(-1, -1, d)
    rhs = rhs.scatter_add(1, idx, rhs_vals.reshape(b, -1, d))
    if band_penalty is None:
        band_penalty = penalty_band(n_intervals, penalty, p.device)
    band = band + band_penalty
    band[:, :, 0] += 1e-12  # keeps spans without samples (and a zero penalty) well posed
    return banded_cholesky_solve(band, rhs) + origin
