"""Tangents of C1 (Bessel) and C2 (cubic spline) interpolants, batched, time last: (B, d, K)."""

from __future__ import annotations

import torch
from torch import Tensor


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


def spline_tangents(diffs: Tensor, h: Tensor, lengths: Tensor) -> Tensor:
    """Knot derivatives of the C2 cubic spline with clamped three-point end slopes.

    Solves, for every interior knot ``k``,
    ``h_k m_{k-1} + 2 (h_{k-1} + h_k) m_k + h_{k-1} m_{k+1} = 3 (h_k s_{k-1} + h_{k-1} s_k)``
    (``s`` the chord slopes), with ``m_0`` and ``m_{n-1}`` from :func:`end_slopes`, by a batched
    Thomas sweep (a loop over the K samples, vectorised over trajectories and dimensions). The
    second derivative of the result is continuous and second-order accurate, which the forcing
    term (eq. 23, dominated by ``L^2 y''``) needs.

    Returns
    -------
    Tensor, shape (B, d, K)
    """
    b, d, km1 = diffs.shape
    k = km1 + 1
    first, last = end_slopes(diffs, h, lengths)
    if k <= 3:
        return bessel_tangents(diffs, h, lengths)
    slopes = diffs / h.unsqueeze(1)
    n_last = (lengths - 1).view(-1, 1)
    # Rows k = 1 .. K-2; rows at or beyond the last valid knot become "m_k = last".
    ks = torch.arange(1, k - 1, device=h.device).view(1, -1)
    inside = ks < n_last  # (B, K-2)
    hl, hr = h[:, :-1], h[:, 1:]
    lower = torch.where(inside, hr, torch.zeros_like(hr))
    diag = torch.where(inside, 2 * (hl + hr), torch.ones_like(hr))
    upper = torch.where(inside, hl, torch.zeros_like(hl))
    rhs = 3 * (hr.unsqueeze(1) * slopes[:, :, :-1] + hl.unsqueeze(1) * slopes[:, :, 1:])
    rhs = torch.where(inside.unsqueeze(1), rhs, last.unsqueeze(2))
    # The knot just before the last valid one couples to the clamped last slope.
    rhs = rhs - torch.where(
        (ks + 1 == n_last).unsqueeze(1), upper.unsqueeze(1) * last.unsqueeze(2), 0.0
    )
    upper = torch.where(ks + 1 == n_last, torch.zeros_like(upper), upper)
    rhs[:, :, 0] = rhs[:, :, 0] - lower[:, 0:1] * first
    n = k - 2
    c_prime = torch.empty_like(diag)
    d_prime = torch.empty_like(rhs)
    c_prime[:, 0] = upper[:, 0] / diag[:, 0]
    d_prime[:, :, 0] = rhs[:, :, 0] / diag[:, 0:1]
    for i in range(1, n):
        denom = diag[:, i] - lower[:, i] * c_prime[:, i - 1]
        c_prime[:, i] = upper[:, i] / denom
        d_prime[:, :, i] = (
            rhs[:, :, i] - lower[:, i : i + 1] * d_prime[:, :, i - 1]
        ) / denom.unsqueeze(1)
    m_inner = torch.empty_like(d_prime)
    m_inner[:, :, n - 1] = d_prime[:, :, n - 1]
    for i in range(n - 2, -1, -1):
        m_inner[:, :, i] = d_prime[:, :, i] - c_prime[:, i : i + 1] * m_inner[:, :, i + 1]
    m = torch.cat([first.unsqueeze(2), m_inner, last.unsqueeze(2)], dim=2)
    idx = (lengths - 1).view(-1, 1, 1).expand(-1, d, 1)
    return m.scatter(2, idx, last.unsqueeze(2))
