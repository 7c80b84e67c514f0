"""Tangents of C1 (Bessel) and C2 (cubic spline) interpolants, batched, time last: (B, d, K)."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from ._linalg import thomas_solve, thomas_sweep_


def end_slopes(diffs: Tensor, h: Tensor, lengths: Tensor) -> tuple[Tensor, Tensor]:
    """One-sided three-point derivative estimates at the first and the last valid sample.

    Parameters
    ----------
    diffs : Tensor, shape (B, d, K-1)
        Chord vectors ``y_{k+1} - y_k``.
    h : Tensor, shape (B, K-1)
        Parameter steps (positive on the valid part).
    lengths : Tensor, shape (B,), all >= 3

    Returns
    -------
    first, last : Tensor, each (B, d)
    """
    d = diffs.shape[1]
    h0, h1 = h[:, 0:1], h[:, 1:2]
    first = ((2 * h0 + h1) / (h0 * (h0 + h1))) * diffs[:, :, 0] - (h0 / (h1 * (h0 + h1))) * diffs[
        :, :, 1
    ]
    ia = (lengths - 3).clamp_min(0).view(-1, 1)
    ha, hb = h.gather(1, ia), h.gather(1, ia + 1)
    da = diffs.gather(2, ia.view(-1, 1, 1).expand(-1, d, 1)).squeeze(2)
    db = diffs.gather(2, (ia + 1).view(-1, 1, 1).expand(-1, d, 1)).squeeze(2)
    last = ((2 * hb + ha) / (hb * (ha + hb))) * db - (hb / (ha * (ha + hb))) * da
    return first, last


def bessel_tangents(diffs: Tensor, h: Tensor, lengths: Tensor) -> Tensor:
    """Derivative of the parabola through each sample and its two neighbours, shape (B, d, K)."""
    b, d, km1 = diffs.shape
    slopes = diffs / h.unsqueeze(1)
    hl, hr = h[:, :-1].unsqueeze(1), h[:, 1:].unsqueeze(1)
    interior = (hr * slopes[:, :, :-1] + hl * slopes[:, :, 1:]) / (hl + hr)
    first, last = end_slopes(diffs, h, lengths)
    m = torch.cat([first.unsqueeze(2), interior, interior[:, :, -1:]], dim=2)
    idx = (lengths - 1).view(-1, 1, 1).expand(-1, d, 1)
    return m.scatter(2, idx, last.unsqueeze(2))


def spline_tangents(
    diffs: Tensor, h: Tensor, lengths: Tensor, solve: Callable = thomas_solve
) -> Tensor:
    """Knot derivatives of the C2 cubic spline with clamped three-point end slopes.

    Solves, for every interior knot ``k``,
    ``h_k m_{k-1} + 2 (h_{k-1} + h_k) m_k + h_{k-1} m_{k+1} = 3 (h_k s_{k-1} + h_{k-1} s_k)``
    (``s`` the chord slopes), with ``m_0`` and ``m_{n-1}`` from :func:`end_slopes`. The second
    derivative of the result is continuous and second-order accurate, which the forcing term
    (eq. 23, dominated by ``L^2 y''``) needs. Shapes-only control flow (it traces); a padded
    batch of K <= 3 samples gets the Bessel tangents.

    Parameters
    ----------
    diffs : Tensor, shape (B, d, K-1)
        Chord vectors; ``h`` (B, K-1) their parameter steps; ``lengths`` (B,), all >= 3.
    solve : callable
        The tridiagonal solver, ``solve(lower, diag, upper, rhs)``: the Thomas sweep (default,
        :data:`~._linalg.EAGER`) or the prefix scan of the feature graph
        (:data:`~._linalg.TRACEABLE`).

    Returns
    -------
    Tensor, shape (B, d, K)
        With the eager Thomas sweep, a view of a (K, d, B) buffer (not contiguous).
    """
    b, d, km1 = diffs.shape
    k = km1 + 1
    first, last = end_slopes(diffs, h, lengths)
    n_last = (lengths - 1).view(-1, 1)
    # Rows k = 1 .. K-2 (inner numbering 0 .. K-3). Rows at or beyond the last valid knot are
    # identity rows; their right-hand side is 0 because padding repeats the last sample (their
    # tangents are never used and are overwritten below).
    ks = torch.arange(1, k - 1, device=h.device).view(1, -1)
    inside = ks < n_last  # (B, K-2)
    hl, hr = h[:, :-1], h[:, 1:]
    lower = torch.where(inside, hr, 0.0)
    diag = torch.where(inside, 2 * (hl + hr), 1.0)
    couples_last = ks + 1 == n_last
    upper = torch.where(inside & ~couples_last, hl, 0.0)
    # 3 (h_k s_{k-1} + h_{k-1} s_k) with s the chord slopes, as scalar weights of the chords.
    # (Denominators are 1 outside the rows that use them, so that gradients stay finite; without
    # gradients the outer where alone gives the same values.)
    eager = not (torch.jit.is_tracing() or torch.compiler.is_compiling())
    if eager and not (torch.is_grad_enabled() and h.requires_grad):
        hl_in, hr_in = hl, hr
    else:
        hl_in, hr_in = torch.where(inside, hl, 1.0), torch.where(inside, hr, 1.0)
    c_prev = torch.where(inside, 3 * hr / hl_in, 0.0).unsqueeze(1)
    c_next = torch.where(inside, 3 * hl / hr_in, 0.0).unsqueeze(1)
    rhs = torch.addcmul(c_prev * diffs[:, :, :-1], c_next, diffs[:, :, 1:])
    # Known end tangents move to the right-hand side: m_0 into row 1, m_{n-1} into row n-2.
    rhs[:, :, 0] -= lower[:, 0:1] * first
    row = (n_last - 2).clamp_min(0).view(-1, 1, 1).expand(-1, d, 1)
    coupling = hl.gather(1, (n_last - 2).clamp_min(0))
    rhs.scatter_add_(2, row, -(coupling.unsqueeze(1) * last.unsqueeze(2)))
    idx = (lengths - 1).view(-1, 1, 1).expand(-1, d, 1)
    if eager and k <= 3:
        return bessel_tangents(diffs, h, lengths)
    if eager and solve is thomas_solve and not (torch.is_grad_enabled() and rhs.requires_grad):
        # The sweep in place on the rows 1 .. K-2 of the result, laid out (K, d, B) as the
        # sweep wants it: no copy of its solution into a concatenation (the same values).
        m_t = rhs.new_empty(k, d, b)
        m_t[1:-1].copy_(rhs.permute(2, 1, 0))
        thomas_sweep_(lower.T.contiguous(), diag.T.contiguous(), upper.T.contiguous(), m_t[1:-1])
        m_t[0].copy_(first.T)
        m_t[-1].copy_(last.T)
        m = m_t.permute(2, 1, 0)
        return m.scatter_(2, idx, last.unsqueeze(2))
    m_inner = solve(lower, diag, upper, rhs)
    m = torch.cat([first.unsqueeze(2), m_inner, last.unsqueeze(2)], dim=2)
    if eager:
        # m is the fresh result of the cat: written in place rather than copied.
        return m.scatter_(2, idx, last.unsqueeze(2))
    spline = m.scatter(2, idx, last.unsqueeze(2))
    # In a trace, K <= 3 (the padded length) is a tensor, so that the graph keeps it symbolic.
    k_t = torch.ones_like(h[0]).sum() + 1
    return torch.where(k_t <= 3, bessel_tangents(diffs, h, lengths), spline)
