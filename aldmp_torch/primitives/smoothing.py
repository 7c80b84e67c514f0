"""Optional smoothing of noisy recordings before the fits."""

from __future__ import annotations

import math

import torch
from torch import Tensor

__all__ = ["gaussian_smooth"]


def gaussian_smooth(positions: Tensor, sigma: float, lengths: Tensor | None = None) -> Tensor:
    """Smooth trajectories along time with a Gaussian kernel of ``sigma`` samples.

    The ends are extended by repeating the first/last valid sample, so start and goal are kept
    (up to the smoothing of their neighbourhood); padding beyond ``lengths`` stays padding.

    Parameters
    ----------
    positions : Tensor, shape (B, K, d)
    sigma : float
        Standard deviation in samples; 0 returns the input unchanged.
    lengths : Tensor, shape (B,), optional

    Returns
    -------
    Tensor, shape (B, K, d)
    """
    if sigma <= 0:
        return positions
    b, k, d = positions.shape
    radius = max(1, int(math.ceil(3 * sigma)))
    offs = torch.arange(-radius, radius + 1, dtype=positions.dtype, device=positions.device)
    kernel = torch.exp(-0.5 * (offs / sigma) ** 2)
    kernel = (kernel / kernel.sum()).view(1, 1, -1)
    x = positions
    if lengths is not None:
        idx = torch.arange(k, device=positions.device).unsqueeze(0)
        last = (lengths - 1).clamp_min(0).view(-1, 1, 1).expand(-1, 1, d)
        x = torch.where((idx < lengths.unsqueeze(1)).unsqueeze(-1), x, x.gather(1, last))
    xt = x.transpose(1, 2).reshape(b * d, 1, k)
    xt = torch.nn.functional.pad(xt, (radius, radius), mode="replicate")
    out = torch.nn.functional.conv1d(xt, kernel).reshape(b, d, k).transpose(1, 2)
    if lengths is not None:
        # Near the end of a ragged trajectory the padding equals the last sample: the same as
        # replicate padding of the trajectory on its own.
        out = torch.where((idx < lengths.unsqueeze(1)).unsqueeze(-1), out, positions)
    return out
