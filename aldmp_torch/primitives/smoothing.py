"""Optional smoothing of noisy recordings before the fits, along arc length.

The smoothing is a Gaussian over the arc length of the polyline through the samples, not over
the sample index: a Gaussian in samples smooths a slow stretch over a short piece of path and a
fast one over a long piece, so re-timing a movement changed what was smoothed (MSR hand features
smoothed by 2 samples lost 8 points of accuracy under re-timing). Along arc length the result
depends on the path only (up to where the samples fall on it).

The Gaussian is three passes of a box filter of half-width ``sigma`` in arc length (variance
``3 * sigma^2 / 3 = sigma^2``, within about 1 % of a Gaussian), each an exact integral of the
piecewise-linear path, by a cumulative sum and a binary search: ``O(K log K)`` per trajectory
and no kernel of ``K`` terms. The path is extended beyond its ends by point reflection, so straight ends stay straight and the first and last
samples (start and goal) are kept exactly.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["gaussian_smooth"]


def gaussian_smooth(positions: Tensor, sigma: float, lengths: Tensor | None = None) -> Tensor:
    """Smooth trajectories along arc length with a Gaussian of ``sigma`` percent of the path.

    Parameters
    ----------
    positions : Tensor, shape (B, K, d)
    sigma : float
        Standard deviation of the Gaussian in percent of each trajectory's path length ``L``
        (the chord length through its samples), so the same value smooths a trajectory the same
        way whatever its speed, size or sampling rate; 0 returns the input unchanged. (Before
        it was a number of samples along time; 2 samples of a 60-sample recording are about
        3 %.)
    lengths : Tensor, shape (B,), optional
        Valid samples per trajectory; padding beyond stays padding.

    Returns
    -------
    Tensor, shape (B, K, d)
    """
    if sigma <= 0:
        return positions
    b, k, d = positions.shape
    if k < 2:
        return positions
    device = positions.device
    n = torch.full((b,), k, dtype=torch.long, device=device) if lengths is None else lengths
    n = torch.as_tensor(n, device=device).to(torch.long)
    idx = torch.arange(k, device=device).unsqueeze(0)
    valid = idx < n.unsqueeze(1)
    last = (n - 1).clamp_min(0)
    y = positions.to(torch.float64)
    y_last = y.gather(1, last.view(-1, 1, 1).expand(-1, 1, d))
    y = torch.where(valid.unsqueeze(-1), y, y_last)  # padding: the last sample, chord 0
    chords = torch.linalg.vector_norm(y[:, 1:] - y[:, :-1], dim=-1)
    s = torch.cat([torch.zeros_like(chords[:, :1]), torch.cumsum(chords, 1)], 1)
    L = s[:, -1]
    r = (sigma / 100.0) * L
    moves = r > 0
    r_safe = torch.where(moves, r, torch.ones_like(r)).unsqueeze(1)
    # The window edges s -+ r are the same in every pass: locate them once.
    edges = [_locate(s, chords, L, s + sign * r_safe) for sign in (1.0, -1.0)]
    out = y
    for _ in range(3):
        seg = 0.5 * (out[:, 1:] + out[:, :-1]) * chords.unsqueeze(-1)
        cum = torch.cat([torch.zeros_like(out[:, :1]), torch.cumsum(seg, 1)], 1)
        upper, lower = (_integral(out, cum, *e) for e in edges)
        out = (upper - lower) / (2 * r_safe.unsqueeze(-1))
    out = torch.where((valid & moves.unsqueeze(1)).unsqueeze(-1), out, positions.to(out.dtype))
    return out.to(positions.dtype)


def _locate(s: Tensor, h: Tensor, L: Tensor, q: Tensor):
    """Where the queries ``q`` (B, J) in ``[-L, 2 L]`` fall on the path, for :func:`_integral`.

    Beyond the ends the path is point-reflected, ``y(-s) = 2 y_0 - y(s)`` and
    ``y(L + s) = 2 g - y(L - s)``: a straight end stays straight and the end samples are fixed
    points of the smoothing. Returns the segment index and the weights of the samples in the integral.
    """
    Lc = L.unsqueeze(1)
    below, above = q < 0, q > Lc
    inner = torch.where(below, -q, torch.where(above, 2 * Lc - q, q)).clamp(min=0)
    inner = torch.minimum(inner, Lc)
    j = torch.searchsorted(s.contiguous(), inner.contiguous(), right=True) - 1
    j = j.clamp(0, s.shape[1] - 2)
    hj = h.gather(1, j)
    tau = torch.minimum((inner - s.gather(1, j)).clamp(min=0), hj)
    quad = torch.where(hj > 0, tau * tau / torch.where(hj > 0, hj, torch.ones_like(hj)), 0.0)
    q_off = 2 * (q - torch.where(above, Lc, torch.zeros_like(Lc)))
    zero = torch.zeros_like(q)
    # weights of y_j, y_{j+1}, y_0 and g in the integral (see _integral)
    return (
        j.unsqueeze(-1),
        (tau - 0.5 * quad).unsqueeze(-1),
        (0.5 * quad).unsqueeze(-1),
        torch.where(below, q_off, zero).unsqueeze(-1),
        torch.where(above, q_off, zero).unsqueeze(-1),
    )


def _integral(y: Tensor, cum: Tensor, j, a0, a1, a_first, a_last) -> Tensor:
    """``int_0^q y(s') ds'`` of the piecewise-linear ``y(s)`` (``cum`` its values at the samples)
    at queries located by :func:`_locate`: ``cum_j + a0 y_j + a1 y_{j+1}`` plus the reflected
    parts beyond the ends."""
    gj = j.expand(-1, -1, y.shape[-1])
    c = cum.gather(1, gj) + a0 * y.gather(1, gj) + a1 * y.gather(1, gj + 1)
    return c + a_first * y[:, :1] + a_last * y[:, -1:]
