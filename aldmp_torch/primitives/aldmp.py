r"""Estimation of arc-length dynamic movement primitives, eqs. (9)-(28).

An AL-DMP (eqs. 9-11) replaces time by arc length ``s``:

.. math::

    L z' = \alpha_z(\beta_z(g - y) - z) + F(x), \quad L y' = z, \quad L x' = -\alpha_x x,

so its forcing-term weights ``w`` depend only on the path, and the timing is carried separately by
the speed profile ``s_dot(x)`` with weights ``v`` (eq. 27).

Two ways to obtain the arc-length derivatives ``y'``, ``y''`` are offered:

``method="uniform"`` (default, fast)
    Each trajectory is interpolated by a C1 cubic Hermite spline over its chord-length parameter
    and resampled at ``n_resample`` points uniformly spaced in ``s / L``; derivatives are those of
    the spline. All trajectories then share one phase grid (eq. 24) and hence one design matrix
    (eq. 22), so the weights of the whole batch are one matrix product.
``method="adaptive"`` (the paper's eq. 20)
    Forward/backward differences at the original samples with the smallest index step ``i_k``
    whose arc-length step is at least ``delta``; every trajectory has its own design matrix and a
    (batched, ridge-regularised) least-squares solve.

Both agree on smooth, densely sampled data (tested); ``"uniform"`` is less sensitive to uneven
sample spacing because its derivatives are second-order accurate, while eq. (20) is a first-order
difference whose error depends on where the samples fall.

Regular curves (Sec. 2): segments slower than ``stationary_speed`` times the mean speed ``L / T``
are pauses (including the still ends of point-to-point movements). They are skipped in the spatial
fit, their total time is reported as ``pause_duration``, and the speed profile is fitted over the
moving part.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor

from ..errors import ConfigError, TrajectoryProblem
from ._batch import (
    _gather_last,
    chord_arc_length,
    compact,
    gather_time,
    hermite_resample,
    mark_bad,
    masked_ridge_solve,
    prepare_batch,
    raise_or_keep,
)
from ._params import TensorParams, nan_invalid
from .arclength import sample_speed
from .basis import normalized_basis, ridge_projection

__all__ = ["ALDMPConfig", "ALDMPParams", "fit_aldmp", "SCALINGS"]

SCALINGS = ("length", "goal", "none")


@dataclass(frozen=True)
class ALDMPConfig:
    """Constants and estimation options of an AL-DMP.

    Parameters
    ----------
    n_basis : int
        Number N of basis functions of the forcing term (eq. 4).
    n_speed_basis : int
        Number M of basis functions of the speed profile (eq. 27).
    alpha_z, beta_z : float
        Gains of eq. (9); ``beta_z=None`` means ``alpha_z / 4`` (critical damping).
    alpha_x : float
        Phase decay (eq. 11); the phase runs from 1 to ``exp(-alpha_x)``.
    scaling : {"length", "goal", "none"}
        Diagonal amplitude of the forcing term (eq. 4). ``"goal"`` is the paper's ``g - y0``; it
        divides by zero when a trajectory ends where it started in some coordinate, so the
        default ``"length"`` scales every dimension by the path length ``L`` instead (always
        positive, and it makes the weights invariant to a uniform scaling of the path).
        ``"none"`` uses 1.
    method : {"uniform", "adaptive"}
        How the arc-length derivatives are estimated (see the module docstring).
    delta : float
        Adaptive method only: minimal arc-length step of eq. (20), as a fraction of ``L``.
    n_resample : int or None
        Uniform method only: samples along ``s / L``; None means ``max(100, 5 N, 5 M)``. It does
        not depend on the input length, so weights of different batches are comparable.
    regularization : float
        Ridge term of the least-squares problems (21) and (28), relative to the mean diagonal of
        the normal matrix.
    stationary_speed : float
        Segments slower than this fraction of the mean speed are treated as pauses.
    min_samples : int
        Trajectories with fewer (moving) samples are reported as invalid.
    """

    n_basis: int = 20
    n_speed_basis: int = 20
    alpha_z: float = 48.0
    beta_z: float | None = None
    alpha_x: float = 2.0
    scaling: str = "length"
    method: str = "uniform"
    delta: float = 0.01
    n_resample: int | None = None
    regularization: float = 1e-8
    stationary_speed: float = 1e-3
    min_samples: int = 3

    @property
    def beta(self) -> float:
        return self.alpha_z / 4.0 if self.beta_z is None else float(self.beta_z)

    @property
    def resample_size(self) -> int:
        """Samples along ``s / L`` of the uniform method (independent of the input length)."""
        return self.n_resample or max(100, 5 * self.n_basis, 5 * self.n_speed_basis)

    def check(self) -> ALDMPConfig:
        """Raise :class:`ConfigError` naming the first invalid option."""
        if self.n_basis < 1 or self.n_speed_basis < 1:
            raise ConfigError("n_basis and n_speed_basis must be >= 1")
        if not self.alpha_x > 0 or not self.alpha_z > 0:
            raise ConfigError("alpha_x and alpha_z must be > 0")
        if self.scaling not in SCALINGS:
            raise ConfigError(f"scaling must be one of {SCALINGS}, got {self.scaling!r}")
        if self.method not in ("uniform", "adaptive"):
            raise ConfigError(f"method must be 'uniform' or 'adaptive', got {self.method!r}")
        if not 0 < self.delta < 1:
            raise ConfigError(f"delta is a fraction of the path length in (0, 1), got {self.delta}")
        if self.n_resample is not None and self.n_resample < 4:
            raise ConfigError("n_resample must be >= 4")
        if self.regularization < 0 or self.stationary_speed < 0:
            raise ConfigError("regularization and stationary_speed must be >= 0")
        if self.min_samples < 3:
            raise ConfigError("min_samples must be >= 3")
        return self


@dataclass
class ALDMPParams(TensorParams):
    """Fitted AL-DMPs of a batch (all tensors have the batch first).

    Attributes
    ----------
    weights : Tensor, shape (B, d, N)
        Forcing-term weights ``w`` (eqs. 21-23).
    speed_weights : Tensor, shape (B, M)
        Speed-profile weights ``v`` (eqs. 27-28).
    length : Tensor, shape (B,)
        Path length ``L`` (eq. 18), pauses excluded.
    goal, start : Tensor, shape (B, d)
        ``g`` (last sample) and ``y0`` (first sample).
    z0 : Tensor, shape (B, d)
        Initial state ``z = L y'(0)`` needed to integrate eqs. (9)-(10).
    amplitude : Tensor, shape (B, d)
        Diagonal of the forcing-term scaling actually used (see ``ALDMPConfig.scaling``).
    duration : Tensor, shape (B,)
        Duration ``T`` of the demonstration.
    pause_duration : Tensor, shape (B,)
        Time spent in skipped stationary segments.
    valid : Tensor, shape (B,) bool
        False for trajectories that could not be fitted (their values are NaN).
    problems : list of TrajectoryProblem
    config : ALDMPConfig
    """

    weights: Tensor
    speed_weights: Tensor
    length: Tensor
    goal: Tensor
    start: Tensor
    z0: Tensor
    amplitude: Tensor
    duration: Tensor
    pause_duration: Tensor
    valid: Tensor
    problems: list[TrajectoryProblem] = field(default_factory=list)
    config: ALDMPConfig = field(default_factory=ALDMPConfig)

    @property
    def dim(self) -> int:
        return int(self.weights.shape[1])


def amplitude_of(scaling: str, start: Tensor, goal: Tensor, length: Tensor) -> Tensor:
    """Diagonal of the forcing-term scaling (eq. 4) for a scaling mode, shape (B, d)."""
    if scaling == "goal":
        return goal - start
    if scaling == "length":
        return length.unsqueeze(-1).expand_as(goal).clone()
    return torch.ones_like(goal)


def _degenerate_problems(
    batch, L: Tensor, start: Tensor, goal: Tensor, n_moving: Tensor, scaling: str, min_samples: int
) -> tuple[Tensor, list[TrajectoryProblem]]:
    """Problems that show only after the arc length is known."""
    problems: list[TrajectoryProblem] = []
    valid = batch.valid
    scale = batch.positions.abs().amax(dim=(1, 2)).clamp_min(1e-30)
    eps = torch.finfo(batch.positions.dtype).eps
    zero = valid & (L <= 100 * eps * scale)
    for i in torch.nonzero(zero).flatten().tolist():
        problems.append(TrajectoryProblem(i, "zero-length path: the trajectory never moves"))
    few = valid & ~zero & (n_moving < min_samples)
    for i in torch.nonzero(few).flatten().tolist():
        problems.append(
            TrajectoryProblem(
                i,
                f"only {int(n_moving[i])} samples move (the rest are pauses); need at least "
                f"{min_samples}. Lower stationary_speed or give a longer recording.",
            )
        )
    bad = zero | few
    if scaling == "goal":
        amp = (goal - start).abs()
        degenerate = valid & ~bad & (amp <= 1e-6 * L.unsqueeze(-1)).any(-1)
        for i in torch.nonzero(degenerate).flatten().tolist():
            dims = torch.nonzero(amp[i] <= 1e-6 * L[i]).flatten().tolist()
            problems.append(
                TrajectoryProblem(
                    i,
                    f"start and goal coincide in dimension(s) {dims}: the paper's scaling "
                    "diag(g - y0) of eq. (4) divides by zero there; use scaling='length'",
                )
            )
        bad = bad | degenerate
    return bad, problems


def _moving_compaction(batch, stationary_speed: float):
    """Drop samples reached through a stationary segment; returns compacted arrays and stats."""
    pos, t, lengths = batch.positions, batch.timestamps, batch.lengths
    b, k, _ = pos.shape
    chords = torch.linalg.vector_norm(pos[:, 1:] - pos[:, :-1], dim=-1)
    dts = t[:, 1:] - t[:, :-1]
    pair = torch.arange(1, k, device=pos.device).unsqueeze(0) < lengths.unsqueeze(1)
    s_raw_len = torch.where(pair, chords, torch.zeros_like(chords)).sum(1)
    duration = _gather_last(t, lengths) - t[:, 0]
    mean_speed = s_raw_len / duration.clamp_min(1e-300)
    moving = (chords > stationary_speed * mean_speed.unsqueeze(1) * dts) & pair
    keep = torch.cat([torch.ones_like(moving[:, :1]), moving], dim=1)
    pause = torch.where(pair & ~moving, dts, torch.zeros_like(dts)).sum(1)
    n_moving = keep.sum(1)
    return keep, n_moving, duration, pause


def fit_aldmp(
    positions: Tensor,
    timestamps: Tensor | None = None,
    lengths: Tensor | None = None,
    config: ALDMPConfig | None = None,
    *,
    dt: float = 1.0,
    on_error: str = "raise",
    fit_speed: bool = True,
) -> ALDMPParams:
    """Estimate AL-DMPs (weights, speed profile, L, g, y0, z0) for a batch of trajectories.

    Parameters
    ----------
    positions : Tensor, shape (B, K, d)
        Sampled trajectories; dtype and device of the results follow it.
    timestamps : Tensor, shape (B, K), optional
        Sample times, strictly increasing; uniform with step ``dt`` if absent.
    lengths : Tensor, shape (B,), optional
        Number of valid samples of each trajectory (ragged batch); the rest is padding.
    config : ALDMPConfig, optional
    dt : float
        Time step when ``timestamps`` is None.
    on_error : {"raise", "skip"}
        ``"raise"``: raise :class:`~aldmp_torch.errors.InvalidTrajectoryError` listing every bad
        trajectory. ``"skip"``: return NaN parameters and ``valid=False`` for them, the problems
        in ``params.problems``; the good trajectories are fitted exactly as alone.
    fit_speed : bool
        Also fit the speed profile ``v`` (eqs. 27-28; a batched least-squares solve per
        trajectory, the costliest part of the fit). When False, ``speed_weights`` is NaN.

    Returns
    -------
    ALDMPParams
    """
    cfg = (config or ALDMPConfig()).check()
    batch = prepare_batch(positions, timestamps, lengths, dt=dt, min_samples=cfg.min_samples)
    for _ in range(2):
        keep, n_moving, duration, pause = _moving_compaction(batch, cfg.stationary_speed)
        clen, (cpos, ct) = compact(keep, batch.lengths, batch.positions, batch.timestamps)
        s, L = chord_arc_length(cpos, clen)
        start, goal = cpos[:, 0], _gather_last(cpos, clen)
        bad, problems = _degenerate_problems(
            batch, L, start, goal, n_moving, cfg.scaling, cfg.min_samples
        )
        if not bad.any():
            break
        batch = mark_bad(batch, bad, problems)
    raise_or_keep(batch.problems, on_error)

    amp = amplitude_of(cfg.scaling, start, goal, L)
    if cfg.method == "uniform":
        w, z0 = _fit_uniform(cpos, clen, s, L, goal, amp, cfg)
    else:
        w, z0 = _fit_adaptive(cpos, clen, s, L, goal, amp, cfg)
    if fit_speed:
        v = _fit_speed(cpos, ct, clen, s, L, cfg)
    else:
        v = torch.full(
            (cpos.shape[0], cfg.n_speed_basis), float("nan"), dtype=cpos.dtype, device=cpos.device
        )
    valid = batch.valid
    w, v, L, goal, start, z0, amp, duration, pause = nan_invalid(
        valid, w, v, L, goal, start, z0, amp, duration, pause
    )
    return ALDMPParams(
        weights=w,
        speed_weights=v,
        length=L,
        goal=goal,
        start=start,
        z0=z0,
        amplitude=amp,
        duration=duration,
        pause_duration=pause,
        valid=valid,
        problems=batch.problems,
        config=cfg,
    )


def _forcing_targets(y, dy, d2y, L, goal, amp, x, cfg: ALDMPConfig) -> Tensor:
    """Right-hand side of eq. (23): ``(L^2 y'' - a_z (b_z (g - y) - L y')) / (amp x)``."""
    Lb = L.view(-1, 1, 1)
    f = Lb * Lb * d2y - cfg.alpha_z * (cfg.beta * (goal.unsqueeze(1) - y) - Lb * dy)
    return f / (amp.unsqueeze(1) * x.unsqueeze(-1))


def _fit_uniform(cpos, clen, s, L, goal, amp, cfg: ALDMPConfig):
    b, k, d = cpos.shape
    dtype, device = cpos.dtype, cpos.device
    n_out = cfg.resample_size
    u = torch.linspace(0.0, 1.0, n_out, dtype=dtype, device=device)
    targets = u.unsqueeze(0) * L.unsqueeze(1)
    y, dy, d2y = hermite_resample(cpos, s, clen, targets)
    x = torch.exp(-cfg.alpha_x * u)  # eq. (24), shared by the whole batch
    f = _forcing_targets(y, dy, d2y, L, goal, amp, x.unsqueeze(0), cfg)
    proj_w = ridge_projection(normalized_basis(x, cfg.n_basis, cfg.alpha_x), cfg.regularization)
    w = torch.einsum("bjd,jn->bdn", f, proj_w)
    z0 = L.unsqueeze(-1) * dy[:, 0]
    return w, z0


def _fit_adaptive(cpos, clen, s, L, goal, amp, cfg: ALDMPConfig):
    b, k, d = cpos.shape
    device = cpos.device
    ks = torch.arange(k, device=device).unsqueeze(0).expand(b, k)
    mask = ks < clen.unsqueeze(1)
    delta = cfg.delta * L.unsqueeze(1)
    s_search = torch.where(mask, s, torch.full_like(s, float("inf"))).contiguous()
    fwd = torch.searchsorted(s_search, (s + delta).contiguous(), right=False)
    bwd = torch.searchsorted(s_search, (s - delta).contiguous(), right=True) - 1
    fwd_ok = fwd < clen.unsqueeze(1)
    bwd_ok = bwd >= 0
    use_fwd = fwd_ok & (~bwd_ok | ((fwd - ks) <= (ks - bwd)))
    j = torch.where(use_fwd, fwd, bwd.clamp_min(0))
    j = torch.where(fwd_ok | bwd_ok, j, torch.where(ks + 1 < clen.unsqueeze(1), ks + 1, ks - 1))
    j = j.clamp(0, k - 1)
    ds = gather_time(s, j) - s  # signed arc-length step of eq. (20)
    ds = torch.where(ds.abs() > 0, ds, torch.ones_like(ds))
    dy = (gather_time(cpos, j) - cpos) / ds.unsqueeze(-1)
    d2y = (gather_time(dy, j) - dy) / ds.unsqueeze(-1)
    frac = s / L.unsqueeze(1)
    x = torch.exp(-cfg.alpha_x * frac)  # eq. (24)
    f = _forcing_targets(cpos, dy, d2y, L, goal, amp, x, cfg)
    design = normalized_basis(x, cfg.n_basis, cfg.alpha_x)  # (B, K, N), eq. (22)
    w = masked_ridge_solve(design, f, mask, cfg.regularization)
    z0 = L.unsqueeze(-1) * dy[:, 0]
    return w, z0


def _fit_speed(cpos, ct, clen, s, L, cfg: ALDMPConfig) -> Tensor:
    """Speed weights ``v`` by eq. (28) at the (moving) measurement times, shape (B, M).

    As in the paper the regression runs over the samples in time, which puts more weight on the
    slow parts of the movement than a grid uniform in arc length would; the phase of each sample
    is that of its arc length (eq. 24).
    """
    b, k, _ = cpos.shape
    mask = torch.arange(k, device=cpos.device).unsqueeze(0) < clen.unsqueeze(1)
    x = torch.exp(-cfg.alpha_x * s / L.unsqueeze(1))
    speed = sample_speed(cpos, ct, clen)  # eq. (19)
    design_v = normalized_basis(x, cfg.n_speed_basis, cfg.alpha_x)
    return masked_ridge_solve(
        design_v, ((speed - 1.0) / x).unsqueeze(-1), mask, cfg.regularization
    ).squeeze(1)
