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
    out = y
    for _ in range(3):
        upper = _path_integral(out, s, chords, L, s + r_safe)
        lower = _path_integral(out, s, chords, L, s - r_safe)
        out = (upper - lower) / (2 * r_safe.unsqueeze(-1))
    out = torch.where((valid & moves.unsqueeze(1)).unsqueeze(-1), out, positions.to(out.dtype))
    return out.to(positions.dtype)


def _path_integral(y: Tensor, s: Tensor, h: Tensor, L: Tensor, q: Tensor) -> Tensor:
    """``int_0^q y(s') ds'`` of the piecewise-linear ``y(s)``, point-reflected beyond the ends.

    ``y`` (B, K, d) at the non-decreasing ``s`` (B, K) with steps ``h`` (B, K-1); ``q`` (B, J)
    within ``[-L, 2 L]``. Beyond the ends ``y(-s) = 2 y_0 - y(s)`` and
    ``y(L + s) = 2 g - y(L - s)``: a straight end stays straight and the end samples are fixed
    points of the smoothing.
    """
    Lc = L.unsqueeze(1)
    below, above = q < 0, q > Lc
    inner = torch.where(below, -q, torch.where(above, 2 * Lc - q, q)).clamp(min=0)
    inner = torch.minimum(inner, Lc)
    k = s.shape[1]
    seg = 0.5 * (y[:, 1:] + y[:, :-1]) * h.unsqueeze(-1)
    cum = torch.cat([torch.zeros_like(y[:, :1]), torch.cumsum(seg, 1)], 1)  # (B, K, d)
    j = torch.searchsorted(s.contiguous(), inner.contiguous(), right=True) - 1
    j = j.clamp(0, k - 2)
    gj = j.unsqueeze(-1).expand(-1, -1, y.shape[-1])
    y0, y1, c0 = y.gather(1, gj), y.gather(1, gj + 1), cum.gather(1, gj)
    hj = h.gather(1, j)
    tau = torch.minimum((inner - s.gather(1, j)).clamp(min=0), hj)
    slope = torch.where(hj > 0, 1.0 / torch.where(hj > 0, hj, torch.ones_like(hj)), 0.0)
    c = c0 + y0 * tau.unsqueeze(-1) + 0.5 * (y1 - y0) * (slope * tau * tau).unsqueeze(-1)
    first, final = y[:, :1], y[:, -1:]
    c = torch.where(below.unsqueeze(-1), 2 * first * q.unsqueeze(-1) + c, c)
    return torch.where(above.unsqueeze(-1), 2 * final * (q - Lc).unsqueeze(-1) + c, c)
