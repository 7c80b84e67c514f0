"""Arc length and speed of sampled trajectories, eqs. (5)-(7) and (16)-(19)."""

from __future__ import annotations

import torch
from torch import Tensor

from ..errors import ConfigError
from ._batch import _gather_last, chord_arc_length, prepare_batch, raise_or_keep
from ._params import nan_invalid

__all__ = ["arc_length", "sample_speed"]


def arc_length(
    positions: Tensor,
    timestamps: Tensor | None = None,
    lengths: Tensor | None = None,
    *,
    method: str = "chord",
    dt: float = 1.0,
    on_error: str = "raise",
) -> tuple[Tensor, Tensor]:
    """Arc length ``s_k`` at every sample and total length ``L`` of each trajectory.

    Parameters
    ----------
    positions : Tensor, shape (B, K, d)
    timestamps : Tensor, shape (B, K), optional
        Sample times (uniform with step ``dt`` if absent). Only used by ``method="trapezoid"``.
    lengths : Tensor, shape (B,), optional
        Valid samples per trajectory; ``s`` stays at ``L`` over the padding.
    method : {"chord", "trapezoid"}
        ``"chord"``: cumulative length of the polyline through the samples, the exact arc length
        of the piecewise-linear interpolant and independent of the timing (used by the fits).
        ``"trapezoid"``: the paper's eqs. (16)-(18), trapezoidal quadrature of the speed of
        eq. (19), with the true (possibly non-uniform) time steps.
    dt : float
        Time step when ``timestamps`` is None.
    on_error : {"raise", "skip"}
        Trajectories with NaN/Inf (or, for ``"trapezoid"``, non-increasing timestamps) raise an
        :class:`~aldmp_torch.errors.InvalidTrajectoryError` naming them, or get NaN values.

    Returns
    -------
    s : Tensor, shape (B, K)
    L : Tensor, shape (B,)
    """
    if method not in ("chord", "trapezoid"):
        raise ConfigError(f"method must be 'chord' or 'trapezoid', got {method!r}")
    # The chord length does not depend on the timing: its timestamps are not even checked.
    batch = prepare_batch(
        positions, timestamps if method == "trapezoid" else None, lengths, dt=dt, min_samples=1
    )
    raise_or_keep(batch.problems, on_error)
    if method == "chord":
        s, L = chord_arc_length(batch.positions, batch.lengths)
        return tuple(nan_invalid(batch.valid, s, L))
    speed = sample_speed(batch.positions, batch.timestamps, batch.lengths)
    dts = batch.timestamps[:, 1:] - batch.timestamps[:, :-1]
    k = positions.shape[1]
    pair = torch.arange(1, k, device=positions.device).unsqueeze(0) < batch.lengths.unsqueeze(1)
    incr = torch.where(pair, 0.5 * dts * (speed[:, 1:] + speed[:, :-1]), torch.zeros_like(dts))
    s = torch.cat([torch.zeros_like(incr[:, :1]), torch.cumsum(incr, 1)], 1)
    s, L = nan_invalid(batch.valid, s, _gather_last(s, batch.lengths))
    return s, L


def sample_speed(positions: Tensor, timestamps: Tensor, lengths: Tensor) -> Tensor:
    """Speed at every sample by the forward difference of eq. (19).

    ``s_dot_k = ||y_{k+1} - y_k|| / (t_{k+1} - t_k)``; the last valid sample takes the backward
    difference. Padding repeats the last value.

    Returns
    -------
    Tensor, shape (B, K)
    """
    chords = torch.linalg.vector_norm(positions[:, 1:] - positions[:, :-1], dim=-1)
    dts = (timestamps[:, 1:] - timestamps[:, :-1]).clamp_min(1e-300)
    seg = chords / dts  # (B, K-1)
    k = positions.shape[1]
    idx = torch.arange(k, device=positions.device).unsqueeze(0)
    last_seg = (lengths - 2).clamp_min(0).unsqueeze(1)
    seg_idx = torch.minimum(idx, last_seg)
    return seg.gather(1, seg_idx)
