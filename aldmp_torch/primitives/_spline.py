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
    n_last = (lengths - 1).view(-1, 1)
    # Rows k = 1 .. K-2 (inner numbering 0 .. K-3). Rows at or beyond the last valid knot are
    # identity rows; their right-hand side is 0 because padding repeats the last sample (their
    # tangents are never used and are overwritten below).
    ks = torch.arange(1, k - 1, device=h.device).view(1, -1)
    inside = ks < n_last  # (B, K-2)
    hl, hr = h[:, :-1], h[:, 1:]
    zero = torch.zeros_like(hr)
    lower = torch.where(inside, hr, zero)
    diag = torch.where(inside, 2 * (hl + hr), torch.ones_like(hr))
    upper = torch.where(inside & (ks + 1 < n_last), hl, zero)
    # 3 (h_k s_{k-1} + h_{k-1} s_k) with s the chord slopes, as scalar weights of the chords.
    # (Denominators are 1 outside the rows that use them, so that gradients stay finite.)
    one = torch.ones_like(hr)
    c_prev = torch.where(inside, 3 * hr / torch.where(inside, hl, one), zero).unsqueeze(1)
    c_next = torch.where(inside, 3 * hl / torch.where(inside, hr, one), zero).unsqueeze(1)
    rhs = torch.addcmul(c_prev * diffs[:, :, :-1], c_next, diffs[:, :, 1:])
    # Known end tangents move to the right-hand side: m_0 into row 1, m_{n-1} into row n-2.
    rhs[:, :, 0] -= lower[:, 0:1] * first
    row = (n_last - 2).clamp_min(0).view(-1, 1, 1).expand(-1, d, 1)
    coupling = torch.where(n_last > 1, hl.gather(1, (n_last - 2).clamp_min(0)), zero[:, :1])
    rhs.scatter_add_(2, row, -(coupling.unsqueeze(1) * last.unsqueeze(2)))
    m_inner = _thomas(lower, diag, upper, rhs)
    m = torch.cat([first.unsqueeze(2), m_inner, last.unsqueeze(2)], dim=2)
    idx = (lengths - 1).view(-1, 1, 1).expand(-1, d, 1)
    return m.scatter(2, idx, last.unsqueeze(2))


def _thomas(lower: Tensor, diag: Tensor, upper: Tensor, rhs: Tensor) -> Tensor:
    """Solve tridiagonal systems (one per row, shared by the d right-hand sides).

    Parameters
    ----------
    lower, diag, upper : Tensor, shape (B, n)
        Sub-, main and super-diagonal (``lower[:, 0]`` and ``upper[:, -1]`` are ignored).
    rhs : Tensor, shape (B, d, n)

    Returns
    -------
    Tensor, shape (B, d, n)

    The sweep runs over the n unknowns in a time-major layout so that every step touches
    contiguous memory; the scalar recursion (independent of d) is done first.
    """
    n = diag.shape[1]
    lo, di, up = lower.T.contiguous(), diag.T.contiguous(), upper.T.contiguous()  # (n, B)
    r = rhs.permute(2, 0, 1).contiguous()  # (n, B, d)
    if torch.is_grad_enabled() and any(x.requires_grad for x in (lower, diag, upper, rhs)):
        return _thomas_differentiable(lo, di, up, r).permute(1, 2, 0)
    inv = torch.empty_like(di)
    cp = torch.empty_like(di)
    inv[0] = 1.0 / di[0]
    cp[0] = up[0] * inv[0]
    tmp = torch.empty_like(di[0])
    for i in range(1, n):
        torch.mul(lo[i], cp[i - 1], out=tmp)
        torch.sub(di[i], tmp, out=inv[i])
        inv[i].reciprocal_()
        torch.mul(up[i], inv[i], out=cp[i])
    lo3, inv3, cp3 = lo.unsqueeze(-1), inv.unsqueeze(-1), cp.unsqueeze(-1)
    r[0].mul_(inv3[0])
    for i in range(1, n):
        torch.addcmul(r[i], lo3[i], r[i - 1], value=-1.0, out=r[i])
        r[i].mul_(inv3[i])
    for i in range(n - 2, -1, -1):
        torch.addcmul(r[i], cp3[i], r[i + 1], value=-1.0, out=r[i])
    return r.permute(1, 2, 0)


def _thomas_differentiable(lo: Tensor, di: Tensor, up: Tensor, r: Tensor) -> Tensor:
    """The sweep of :func:`_thomas` without in-place updates, for autograd (time-major inputs)."""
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
