r"""Estimation of standard (time-parametrised) DMPs, eqs. (1)-(4).

.. math::

    \tau \dot z = \alpha_z(\beta_z(g - y) - z) + F(x), \quad \tau \dot y = z,
    \quad \tau \dot x = -\alpha_x x,

with ``tau`` the duration of the demonstration. The forcing-term targets
``F = tau^2 y_ddot - alpha_z (beta_z (g - y) - tau y_dot)`` are computed on a C1 cubic Hermite
interpolant of each trajectory over time, resampled at ``n_resample`` points uniform in ``t / tau``
so that the whole batch shares one phase grid and one design matrix.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor

from ..errors import ConfigError, TrajectoryProblem
from ._batch import (
    _gather_last,
    chord_arc_length,
    hermite_resample,
    mark_bad,
    prepare_batch,
    raise_or_keep,
)
from ._params import TensorParams, nan_invalid, run_chunked
from .basis import normalized_basis, ridge_projection

__all__ = ["DMPConfig", "DMPParams", "fit_dmp"]


@dataclass(frozen=True)
class DMPConfig:
    """Constants and estimation options of a standard DMP (see :class:`ALDMPConfig`)."""

    n_basis: int = 20
    alpha_z: float = 48.0
    beta_z: float | None = None
    alpha_x: float = 2.0
    scaling: str = "length"
    n_resample: int | None = None
    regularization: float = 1e-8
    min_samples: int = 3

    @property
    def beta(self) -> float:
        return self.alpha_z / 4.0 if self.beta_z is None else float(self.beta_z)

    @property
    def resample_size(self) -> int:
        """Resampled points of the fit, ``n_resample or max(100, 5 n_basis)``."""
        return self.n_resample or max(100, 5 * self.n_basis)

    def check(self) -> DMPConfig:
        from .aldmp import SCALINGS

        if self.n_basis < 1:
            raise ConfigError("n_basis must be >= 1")
        if not self.alpha_x > 0 or not self.alpha_z > 0:
            raise ConfigError("alpha_x and alpha_z must be > 0")
        if self.scaling not in SCALINGS:
            raise ConfigError(f"scaling must be one of {SCALINGS}, got {self.scaling!r}")
        if self.n_resample is not None and self.n_resample < 4:
            raise ConfigError("n_resample must be >= 4")
        if self.min_samples < 3:
            raise ConfigError("min_samples must be >= 3")
        return self


@dataclass
class DMPParams(TensorParams):
    """Fitted DMPs of a batch.

    Attributes
    ----------
    weights : Tensor, shape (B, d, N)
    goal, start : Tensor, shape (B, d)
    z0 : Tensor, shape (B, d)
        Initial ``z = tau y_dot(0)``.
    tau : Tensor, shape (B,)
        Duration of the demonstration.
    amplitude : Tensor, shape (B, d)
        Diagonal scaling of eq. (4) actually used.
    length : Tensor, shape (B,)
        Path length (used by ``scaling="length"``).
    valid : Tensor, shape (B,) bool
    problems : list of TrajectoryProblem
    config : DMPConfig
    """

    weights: Tensor
    goal: Tensor
    start: Tensor
    z0: Tensor
    tau: Tensor
    amplitude: Tensor
    length: Tensor
    valid: Tensor
    problems: list[TrajectoryProblem] = field(default_factory=list)
    config: DMPConfig = field(default_factory=DMPConfig)

    @property
    def dim(self) -> int:
        return int(self.weights.shape[1])


def fit_dmp(
    positions: Tensor,
    timestamps: Tensor | None = None,
    lengths: Tensor | None = None,
    config: DMPConfig | None = None,
    *,
    dt: float = 1.0,
    on_error: str = "raise",
    chunk_size: int | None = None,
) -> DMPParams:
    """Estimate standard DMPs for a batch of trajectories (eqs. 1-4, ``tau`` = duration).

    Parameters
    ----------
    positions : Tensor, shape (B, K, d)
    timestamps : Tensor, shape (B, K), optional
    lengths : Tensor, shape (B,), optional
    config : DMPConfig, optional
    dt : float
        Time step when ``timestamps`` is None.
    on_error : {"raise", "skip"}
        As in :func:`fit_aldmp`.
    chunk_size : int, optional
        Trajectories processed at once (default 8192 on CPU, where large temporaries are slow
        to allocate, and 131072 on GPUs); results do not depend on it.

    Returns
    -------
    DMPParams
    """
    return run_chunked(
        _fit_dmp_chunk,
        positions,
        timestamps,
        lengths,
        chunk_size,
        on_error=on_error,
        dt=dt,
        config=config,
    )


def _fit_dmp_chunk(
    positions: Tensor,
    timestamps: Tensor | None = None,
    lengths: Tensor | None = None,
    config: DMPConfig | None = None,
    *,
    dt: float = 1.0,
    on_error: str = "raise",
) -> DMPParams:
    """One chunk of :func:`fit_dmp`."""
    from .aldmp import amplitude_of, scaling_problems

    cfg = (config or DMPConfig()).check()
    batch = prepare_batch(positions, timestamps, lengths, dt=dt, min_samples=cfg.min_samples)
    pos, t, n = batch.positions, batch.timestamps, batch.lengths
    _, L = chord_arc_length(pos, n)
    start, goal = pos[:, 0], _gather_last(pos, n)
    bad, problems = scaling_problems(
        batch.valid, L, start, goal, cfg.scaling, require_motion=cfg.scaling == "length"
    )
    if bad.any():
        batch = mark_bad(batch, bad, problems)
        pos, t, n = batch.positions, batch.timestamps, batch.lengths
        _, L = chord_arc_length(pos, n)
        start, goal = pos[:, 0], _gather_last(pos, n)
    raise_or_keep(batch.problems, on_error)

    b, k, d = pos.shape
    t0 = t[:, 0]
    tau = _gather_last(t, n) - t0
    n_out = cfg.resample_size
    u = torch.linspace(0.0, 1.0, n_out, dtype=pos.dtype, device=pos.device)
    targets = t0.unsqueeze(1) + u.unsqueeze(0) * tau.unsqueeze(1)
    y, yd, ydd = hermite_resample(pos, t, n, targets)
    x = torch.exp(-cfg.alpha_x * u)
    amp = amplitude_of(cfg.scaling, start, goal, L)
    tc = tau.view(-1, 1, 1)
    f = tc * tc * ydd - cfg.alpha_z * (cfg.beta * (goal.unsqueeze(1) - y) - tc * yd)
    f = f / (amp.unsqueeze(1) * x.view(1, -1, 1))
    proj = ridge_projection(normalized_basis(x, cfg.n_basis, cfg.alpha_x), cfg.regularization)
    w = torch.einsum("bjd,jn->bdn", f, proj)
    z0 = tau.unsqueeze(-1) * yd[:, 0]
    w, goal, start, z0, tau, amp, L = nan_invalid(batch.valid, w, goal, start, z0, tau, amp, L)
    return DMPParams(w, goal, start, z0, tau, amp, L, batch.valid, batch.problems, cfg)
