r"""Estimation of arc-length dynamic movement primitives, eqs. (9)-(28).

An AL-DMP (eqs. 9-11) replaces time by arc length ``s``:

.. math::

    L z' = \alpha_z(\beta_z(g - y) - z) + F(x), \quad L y' = z, \quad L x' = -\alpha_x x,

so its forcing-term weights ``w`` depend only on the path, and the timing is carried separately by
the speed profile ``s_dot(x)`` with weights ``v`` (eq. 27).

Two ways to obtain the arc-length derivatives ``y'`` and ``y''`` are offered:

``method="uniform"`` (default, fast)
    The samples are thinned to a minimal arc-length step (half the resampling step), a C2 cubic
    spline is laid through them over their chord-length parameter, and it is resampled at
    ``n_resample`` points uniformly spaced in ``s / L``; the derivatives are the spline's. All
    trajectories then share one phase grid (eq. 24) and hence one design matrix (eq. 22), so the
    weights of the whole batch are one matrix product.
``method="adaptive"`` (the paper's eq. 20)
    Forward/backward differences at the original samples with the smallest index step ``i_k``
    whose arc-length step is at least ``delta``; every trajectory has its own design matrix and a
    (batched, ridge-regularised) least-squares solve.

Both agree on smooth, densely sampled data (tested, within a few percent). Eq. (20) is a
first-order difference: its error is O(delta), and where the speed is nearly constant the rule
"smallest ``|i_k|``, positive or negative" alternates between forward and backward steps from
sample to sample, which leaves an error of the order of delta times the third derivative in the
second one. The spline derivatives of the uniform method are second-order accurate and depend far
less on where the samples fall, which is what makes the weights invariant to re-timing (relative
change about 0.1-0.3 % under the paper's warp, against about 2 % for eq. 20; tests/test_aldmp.py).

On CPUs the uniform method runs by default on a fused numba kernel (``_uniform_kernel.py``, the
``backend`` argument of :func:`fit_aldmp`), which computes the same quantities per trajectory in
one pass; the batched torch code below is the reference (GPUs, gradients, and every trajectory the
kernel leaves to it).

Regular curves (Sec. 2): segments shorter than ``stationary_threshold`` times the mean chord
are pauses (including the still ends of point-to-point movements). They are skipped in the spatial
fit and their total time is reported as ``pause_duration``; the speed profile (eq. 28) is fitted
over all samples, pauses included, since they are part of the timing.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import torch
from torch import Tensor

from ..errors import ConfigError, TrajectoryProblem
from ..problems import Problem
from ._batch import (
    _gather_last,
    cast_results,
    coerce_inputs,
    gather_time,
    mark_bad,
    masked_ridge_solve,
    prepare_batch,
    raise_or_keep,
)
from ._params import TensorParams, default_chunk_size, nan_invalid, run_chunked
from ._scaling import (
    SCALINGS,
    IllConditionedWarning,
    amplitude_of,
    scaling_problems,
    warn_ill_conditioned,
)
from ._spline import bessel_tangents, spline_tangents
from ._threads import KERNEL_CHUNK_SIZE
from .basis import basis_centers, basis_widths, normalized_basis, ridge_projection

__all__ = ["ALDMPConfig", "ALDMPParams", "IllConditionedWarning", "fit_aldmp", "SCALINGS"]

INTERPOLATIONS = ("spline", "hermite", "penalized")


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
    interpolation : {"spline", "hermite", "penalized"}
        Uniform method only: the curve over arc length whose derivatives are used, the C2
        cubic spline through the (thinned) samples (second derivatives second-order accurate;
        default), the C1 Hermite spline with Bessel tangents (local, slightly faster,
        first-order ``y''``), or ``"penalized"``: a least-squares cubic spline through every
        moving sample, weighted by the arc length around it, with a roughness penalty
        (:mod:`._smoothing_spline`). The interpolants pass through the samples, so their
        ``y''`` (which dominates eq. 23) carries the measurement noise amplified by the inverse
        square of the sample spacing, and which samples the thinning keeps moves the weights;
        the penalised spline averages the noise and has no such yes/no decision (no thinning).
        Torch only (``backend="auto"`` uses torch for it).
    spline_intervals : int or None
        ``"penalized"`` only: uniform knot intervals over ``s / L``; None means half the
        resampling size, ``resample_size // 2``.
    spline_bandwidth : float
        ``"penalized"`` only: smoothing bandwidth as a fraction of ``L``; the roughness penalty
        is ``lambda = spline_bandwidth ** 4`` (the equivalent kernel of a smoothing spline is
        about ``lambda ** 0.25`` wide). Features shorter than it are flattened.
    min_step : float or None
        Uniform method only: samples are thinned to about one per ``min_step * L`` of arc length
        before the interpolation, so that densely sampled slow stretches (the ends of
        point-to-point movements) do not amplify measurement noise; None means half the
        resampling step, ``0.5 / (n_resample - 1)``; 0 disables thinning.
    regularization : float
        Ridge term of the least-squares problems (21) and (28), relative to the mean diagonal of
        the normal matrix.
    stationary_threshold : float
        Segments shorter than this fraction of the mean chord ``L / (K - 1)`` are stationary
        (pauses, or the still ends of point-to-point movements) and their end samples are
        dropped from the spatial fit (no position is lost: the chord between the kept samples
        spans them). The test is spatial, so re-timing never changes which samples are dropped. Besides real pauses this removes near-duplicate samples at the still ends
        of point-to-point movements, whose tiny chords carry no reliable derivative information
        (in float32 they would dominate the error of the weights).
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
    interpolation: str = "spline"
    spline_intervals: int | None = None
    spline_bandwidth: float = 0.02
    min_step: float | None = None
    regularization: float = 1e-8
    stationary_threshold: float = 0.03
    min_samples: int = 3

    @property
    def beta(self) -> float:
        return self.alpha_z / 4.0 if self.beta_z is None else float(self.beta_z)

    @property
    def thinning_step(self) -> float:
        """Minimal arc-length step between kept samples (uniform method), a fraction of L."""
        if self.min_step is not None:
            return float(self.min_step)
        return 0.5 / (self.resample_size - 1)

    @property
    def intervals(self) -> int:
        """Knot intervals of ``interpolation="penalized"``."""
        return self.spline_intervals or max(1, self.resample_size // 2)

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
        if self.interpolation not in INTERPOLATIONS:
            raise ConfigError(
                f"interpolation must be one of {INTERPOLATIONS}, got {self.interpolation!r}"
            )
        if self.spline_intervals is not None and self.spline_intervals < 1:
            raise ConfigError(f"spline_intervals must be >= 1, got {self.spline_intervals}")
        if not 0 <= self.spline_bandwidth < 1:
            raise ConfigError(
                f"spline_bandwidth is a fraction of L in [0, 1), got {self.spline_bandwidth}"
            )
        if self.min_step is not None and not 0 <= self.min_step < 0.5:
            raise ConfigError(f"min_step is a fraction of L in [0, 0.5), got {self.min_step}")
        if self.regularization < 0 or self.stationary_threshold < 0:
            raise ConfigError("regularization and stationary_threshold must be >= 0")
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


def _degenerate_problems(
    batch,
    L: Tensor,
    start: Tensor,
    goal: Tensor,
    n_moving: Tensor,
    scaling: str,
    min_samples: int,
    data_dtype: torch.dtype | None = None,
) -> tuple[Tensor, list[TrajectoryProblem]]:
    """Problems that show only after the arc length is known."""
    bad, problems = scaling_problems(
        batch.valid, L, start, goal, scaling, require_motion=True, dtype=data_dtype
    )
    few = batch.valid & ~bad & (n_moving < min_samples)
    for i in torch.nonzero(few).flatten().tolist():
        problems.append(
            Problem.FEW_MOVING.at(i, n_moving=int(n_moving[i]), min_samples=min_samples)
        )
    return bad | few, sorted(problems, key=lambda p: p.index)


def _chord_lengths(diffs: Tensor) -> Tensor:
    """Euclidean norms over dim 1 of (B, d, K-1) chord vectors (faster than a strided norm)."""
    acc = diffs[:, 0] * diffs[:, 0]
    for j in range(1, diffs.shape[1]):
        acc = acc + diffs[:, j] * diffs[:, j]
    if acc.requires_grad:  # d sqrt(0) is infinite: zero chords (padding, pauses) get gradient 0
        tiny = torch.finfo(acc.dtype).tiny
        return torch.where(acc > 0, acc.clamp_min(tiny).sqrt(), torch.zeros_like(acc))
    return acc.sqrt()


def _moving_segments(
    chords: Tensor, t: Tensor, lengths: Tensor, threshold: float, min_step: float = 0.0
):
    """Which samples the spatial fit keeps, and the time spent paused.

    A segment is stationary when its chord is shorter than ``threshold`` times the mean chord of
    its trajectory (pauses, the still ends of point-to-point movements); the sample it leads to
    is dropped. With ``min_step > 0`` the moving samples are also thinned to about one per
    ``min_step * L`` of arc length (the first sample in each such bin), so that densely sampled,
    slow stretches cannot amplify measurement noise in the second derivatives. The first and the
    last sample (``y0`` and ``g``) are always kept; the kept sample before the last is dropped
    when it is closer to it than the step. All tests are spatial, so re-timing a trajectory
    without moving its samples never changes which samples are kept.
    """
    k = t.shape[1]
    dts = t[:, 1:] - t[:, :-1]
    idx = torch.arange(k, device=t.device).unsqueeze(0)
    pair = idx[:, 1:] < lengths.unsqueeze(1)
    chords = torch.where(pair, chords, torch.zeros_like(chords))
    duration = _gather_last(t, lengths) - t[:, 0]
    total = chords.sum(1)
    mean_chord = total / (lengths - 1).clamp_min(1).to(chords.dtype)
    moving = (chords > threshold * mean_chord.unsqueeze(1)) & pair
    keep = torch.cat([torch.ones_like(moving[:, :1]), moving], dim=1)
    pause = torch.where(pair & ~moving, dts, torch.zeros_like(dts)).sum(1)
    n_moving = keep.sum(1)
    s_mov = torch.cat(
        [torch.zeros_like(chords[:, :1]), torch.cumsum(torch.where(moving, chords, 0.0), 1)], 1
    )
    gap = threshold * mean_chord
    if min_step > 0:
        step = min_step * _gather_last(s_mov, lengths)
        # Bins are centred on multiples of the step: the ends (s = 0 and s = L, a multiple of
        # the step by construction) then never sit on a bin edge, where rounding would decide.
        bins = torch.floor(s_mov / step.clamp_min(torch.finfo(s_mov.dtype).tiny).unsqueeze(1) + 0.5)
        thin = torch.cat([torch.ones_like(keep[:, :1]), bins[:, 1:] != bins[:, :-1]], 1) & keep
        enough = thin.sum(1) >= 3
        keep = torch.where(enough.unsqueeze(1), thin, keep)
        gap = torch.where(enough, torch.maximum(gap, step), gap)
    last = (lengths - 1).clamp_min(0).unsqueeze(1)
    keep = keep | (idx == last)
    before = torch.where(keep & (idx < last), idx, torch.full_like(idx, -1)).amax(1, keepdim=True)
    close = (s_mov.gather(1, last) - s_mov.gather(1, before.clamp_min(0))) < gap.unsqueeze(1)
    drop = close & (before > 0) & (keep.sum(1, keepdim=True) > 3)
    keep = keep & ~((idx == before) & drop)
    return keep, n_moving, duration, pause, total, s_mov


def _compact_time(keep: Tensor, lengths: Tensor, x: Tensor) -> Tensor:
    """Move kept samples (last dim of ``x``: time) to the front, pad with the last kept one."""
    k = keep.shape[1]
    dest = torch.cumsum(keep, dim=1) - 1
    dest = torch.where(keep, dest, torch.full_like(dest, k))
    new_len = keep.sum(1)
    shape = x.shape[:-1] + (k + 1,)
    idx = dest.view(dest.shape[0], *([1] * (x.dim() - 2)), k).expand(x.shape)
    out = x.new_zeros(shape).scatter_(-1, idx, x)[..., :k]
    last_idx = (new_len - 1).clamp_min(0).view(-1, *([1] * (x.dim() - 1)))
    last = out.gather(-1, last_idx.expand(x.shape[:-1] + (1,)))
    valid = torch.arange(k, device=x.device) < new_len.view(-1, *([1] * (x.dim() - 1)))
    return torch.where(valid, out, last)


def fit_aldmp(
    positions: Tensor,
    timestamps: Tensor | None = None,
    lengths: Tensor | None = None,
    config: ALDMPConfig | None = None,
    *,
    dt: float = 1.0,
    on_error: str = "raise",
    chunk_size: int | None = None,
    fit_speed: bool = True,
    backend: str = "auto",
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
    chunk_size : int, optional
        Trajectories processed at once (default 8192 on CPU, where large temporaries are slow
        to allocate, also on the fused kernels, and 131072 on GPUs); results do not
        depend on it.
    backend : {"auto", "torch", "numba"}
        How the uniform method runs. ``"torch"``: batched tensor operations (any device,
        differentiable). ``"numba"``: a fused CPU kernel that does the per-trajectory part of the
        fit in one pass (several times faster on CPUs; same results to rounding, float64 inside).
        ``"auto"`` takes the kernel for CPU tensors that need no gradient when numba is
        installed and ``method="uniform"``, else torch. The adaptive method is torch only.

    Returns
    -------
    ALDMPParams
    """
    if not torch.is_tensor(positions):
        positions = torch.as_tensor(positions)  # once, for the chunk size and the fit
    if chunk_size is None:
        chunk_size = aldmp_chunk_size(positions, config, backend)
    params = run_chunked(
        _fit_aldmp_chunk,
        positions,
        timestamps,
        lengths,
        chunk_size,
        on_error=on_error,
        dt=dt,
        config=config,
        fit_speed=fit_speed,
        backend=backend,
    )
    warn_ill_conditioned(
        params.config.scaling, params.valid, params.start, params.goal, params.length
    )
    return params


BACKENDS = ("auto", "torch", "numba")


def aldmp_chunk_size(positions, config: ALDMPConfig | None = None, backend: str = "auto") -> int:
    """Default trajectories per chunk of :func:`fit_aldmp` for this input and backend."""
    if not torch.is_tensor(positions):
        positions = torch.as_tensor(positions)
    if positions.dim() == 3 and _use_kernel(backend, positions, (config or ALDMPConfig()).check()):
        return KERNEL_CHUNK_SIZE
    return default_chunk_size(positions.device)


def _use_kernel(backend: str, positions: Tensor, cfg: ALDMPConfig) -> bool:
    """Whether the fused CPU kernel runs a chunk (ConfigError when ``"numba"`` cannot)."""
    from ._uniform_kernel import HAVE_NUMBA

    if backend not in BACKENDS:
        raise ConfigError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "torch":
        return False
    reasons = []
    if not HAVE_NUMBA:
        reasons.append("numba is not installed (pip install numba)")
    if cfg.method != "uniform":
        reasons.append(f"method={cfg.method!r} (the kernel implements method='uniform')")
    elif cfg.interpolation == "penalized":
        reasons.append("interpolation='penalized' (the kernel implements the interpolants)")
    if positions.device.type != "cpu":
        reasons.append(f"the input is on {positions.device} (the kernel runs on CPUs)")
    if positions.requires_grad:
        reasons.append("the input requires grad (the kernel is not differentiable)")
    if positions.dtype not in (torch.float32, torch.float64):
        reasons.append(f"dtype {positions.dtype} (the kernel takes float32 or float64)")
    if backend == "numba" and reasons:
        raise ConfigError("backend='numba' cannot run: " + "; ".join(reasons))
    return not reasons


def _fit_aldmp_chunk(
    positions: Tensor,
    timestamps: Tensor | None = None,
    lengths: Tensor | None = None,
    config: ALDMPConfig | None = None,
    *,
    dt: float = 1.0,
    on_error: str = "raise",
    fit_speed: bool = True,
    backend: str = "torch",
) -> ALDMPParams:
    """One chunk of :func:`fit_aldmp`: the fit in a dtype that can hold it, cast back.

    float16 and bfloat16 input is fitted in float32 and returned in its own dtype. In float32 the
    squared chord lengths overflow for coordinates beyond about 1e19 and underflow below about
    1e-19 (the path then seemed not to move, or to move in one sample only); those trajectories
    are fitted again in float64 (as the fused kernel does anyway), with the rounding tests still
    those of float32. Results the input dtype cannot represent are reported
    (:func:`~._batch.cast_results`), never returned as valid.
    """
    cfg = (config or ALDMPConfig()).check()
    raise_or_keep([], on_error)  # validates on_error before any work
    positions = coerce_inputs(positions, None, lengths, dt=dt)[0]  # dtype and shape checks
    out_dtype = positions.dtype
    kw = dict(dt=dt, on_error="skip", fit_speed=fit_speed, backend=backend)
    if out_dtype not in (torch.float32, torch.float64):
        p = _fit_chunk(positions.float(), timestamps, lengths, cfg, **kw, data_dtype=out_dtype)
        p = _cast_params(p, out_dtype)
        raise_or_keep(p.problems, on_error)
        return p
    p = _fit_chunk(positions, timestamps, lengths, cfg, **kw)
    if out_dtype == torch.float32 and p.problems:
        p = _refit_overflowing(p, positions, timestamps, lengths, cfg, kw)
    raise_or_keep(p.problems, on_error)
    return p


def _cast_params(p: ALDMPParams, dtype: torch.dtype) -> ALDMPParams:
    """``p`` cast to ``dtype``; rows ``dtype`` cannot represent become reported problems."""
    tensors = {name: getattr(p, name) for name in p._tensor_fields() if name != "valid"}
    out, valid, problems = cast_results(p.valid, p.problems, dtype, tensors)
    return replace(p, **out, valid=valid, problems=problems)


def _refit_overflowing(p: ALDMPParams, positions, timestamps, lengths, cfg, kw) -> ALDMPParams:
    """Fit again in float64 the float32 trajectories whose squared chords over- or underflow."""
    codes = (Problem.NEVER_MOVES, Problem.FEW_MOVING)
    cand = sorted({q.index for q in p.problems if q.code in codes})
    if not cand:
        return p
    idx = torch.tensor(cand, dtype=torch.long, device=positions.device)
    sub = positions[idx].double()
    n = sub.shape[1] if lengths is None else torch.as_tensor(lengths)[idx.cpu()].to(idx.device)
    pair = torch.arange(1, sub.shape[1], device=sub.device).unsqueeze(0) < torch.as_tensor(
        n, device=sub.device
    ).reshape(-1, 1)
    sq = ((sub[:, 1:] - sub[:, :-1]) ** 2).sum(-1)
    fin = torch.finfo(torch.float32)
    flow = ((sq > fin.max) | ((sq > 0) & (sq < fin.tiny))) & pair
    rescue = idx[flow.any(1)]
    if rescue.numel() == 0:
        return p
    t = None if timestamps is None else torch.as_tensor(timestamps)[rescue.cpu()]
    n_r = None if lengths is None else torch.as_tensor(lengths)[rescue.cpu()]
    q = _fit_chunk(positions[rescue].double(), t, n_r, cfg, **kw, data_dtype=torch.float32)
    q = _cast_params(q, torch.float32)
    changes = {}
    for name in p._tensor_fields():
        value = getattr(p, name).clone()
        value[rescue] = getattr(q, name).to(value.device)
        changes[name] = value
    rows = set(rescue.tolist())
    problems = [x for x in p.problems if x.index not in rows]
    problems += [replace(x, index=int(rescue[x.index])) for x in q.problems]
    return replace(p, **changes, problems=sorted(problems, key=lambda x: x.index))


def _fit_chunk(
    positions: Tensor,
    timestamps: Tensor | None = None,
    lengths: Tensor | None = None,
    config: ALDMPConfig | None = None,
    *,
    dt: float = 1.0,
    on_error: str = "raise",
    fit_speed: bool = True,
    backend: str = "torch",
    data_dtype: torch.dtype | None = None,
) -> ALDMPParams:
    """One chunk in the dtype of ``positions``; ``data_dtype`` (default: that dtype) is the one
    the data were given in, whose rounding the degeneracy tests allow for."""
    cfg = (config or ALDMPConfig()).check()
    if backend != "torch":
        raw_t = timestamps  # the deferred trajectories' problems quote the times as given
        positions, timestamps, lengths = coerce_inputs(
            positions, timestamps, lengths, dt=dt, relative_time=True
        )
        if _use_kernel(backend, positions, cfg):
            return _fit_chunk_kernel(
                positions, timestamps, lengths, cfg, dt, on_error, fit_speed, data_dtype, raw_t
            )
        timestamps = raw_t  # the torch code below makes them relative itself
    batch = prepare_batch(
        positions, timestamps, lengths, dt=dt, min_samples=cfg.min_samples, relative_time=True
    )
    for _ in range(2):
        # Work in a (B, d, K) layout: time last, so that gathers and the final projection are
        # contiguous along time.
        pt = batch.positions.transpose(1, 2)
        chords = _chord_lengths(pt[:, :, 1:] - pt[:, :, :-1])
        keep, n_moving, duration, pause, L_raw, s_mov = _moving_segments(
            chords,
            batch.timestamps,
            batch.lengths,
            cfg.stationary_threshold,
            cfg.thinning_step if _thins(cfg) else 0.0,
        )
        start, goal = batch.positions[:, 0], _gather_last(batch.positions, batch.lengths)
        bad, problems = _degenerate_problems(
            batch, L_raw, start, goal, n_moving, cfg.scaling, cfg.min_samples, data_dtype
        )
        if not bad.any():
            break
        batch = mark_bad(batch, bad, problems)
    raise_or_keep(batch.problems, on_error)
    if cfg.method == "uniform" and cfg.interpolation == "penalized":
        L = _gather_last(s_mov, batch.lengths)
        start, goal = batch.positions[:, 0], _gather_last(batch.positions, batch.lengths)
        amp = amplitude_of(cfg.scaling, start, goal, L)
        w, z0 = _fit_penalized(batch.positions, chords, s_mov, batch.lengths, L, goal, amp, cfg)
        pt = batch.positions.transpose(1, 2)
    else:
        w, z0, L, start, goal, amp, pt = _fit_interpolated(batch, keep, pt, s_mov, cfg)
    if fit_speed:
        # Eq. (28) runs over all measurement times, pauses included: only the spatial fit needs
        # a regular curve, and the slow samples are what the timing of the movement consists of.
        # The phase of each sample is that of its arc length along the moving path (eq. 24).
        v = _fit_speed(s_mov, batch.timestamps, batch.lengths, L, cfg)
    else:
        v = torch.full(
            (pt.shape[0], cfg.n_speed_basis), float("nan"), dtype=pt.dtype, device=pt.device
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


def _fit_interpolated(batch, keep, pt, s_mov, cfg: ALDMPConfig):
    """The uniform method with an interpolant (compacted, thinned samples), or eq. (20)."""
    mask = torch.arange(keep.shape[1], device=keep.device) < batch.lengths.unsqueeze(1)
    if bool((keep | ~mask).all()):
        clen, pt = batch.lengths, pt.contiguous()
    else:
        clen = (keep & mask).sum(1)
        pt = _compact_time(keep & mask, batch.lengths, pt)
    diffs = pt[:, :, 1:] - pt[:, :, :-1]  # (B, d, K-1)
    seg = _chord_lengths(diffs)
    pair = torch.arange(1, pt.shape[2], device=pt.device) < clen.unsqueeze(1)
    seg = torch.where(pair, seg, torch.zeros_like(seg))
    s = torch.cat([torch.zeros_like(seg[:, :1]), torch.cumsum(seg, dim=1)], dim=1)
    # L (eq. 18) is the length of the moving polyline through all samples; the kept samples'
    # chord parameter is rescaled to it (thinning shortens the polyline by a tiny fraction).
    L = _gather_last(s_mov, batch.lengths)
    scale = L / _gather_last(s, clen).clamp_min(torch.finfo(s.dtype).tiny)
    s = s * scale.unsqueeze(1)
    seg = seg * scale.unsqueeze(1)
    start = pt[:, :, 0]
    goal = pt.gather(2, (clen - 1).view(-1, 1, 1).expand(-1, pt.shape[1], 1)).squeeze(2)

    amp = amplitude_of(cfg.scaling, start, goal, L)
    if cfg.method == "uniform":
        w, z0 = _fit_uniform(pt, diffs, seg, s, clen, L, goal, amp, cfg)
    else:
        w, z0 = _fit_adaptive(pt.transpose(1, 2), clen, s, L, goal, amp, cfg)
    return w, z0, L, start, goal, amp, pt


def _thins(cfg: ALDMPConfig) -> bool:
    """Whether the kept samples are thinned (the interpolants of the uniform method)."""
    return cfg.method == "uniform" and cfg.interpolation != "penalized"


def _fit_penalized(pos, chords, s_mov, lengths, L, goal, amp, cfg: ALDMPConfig):
    """Weights from the penalised least-squares spline over ``p = s / L`` (all samples).

    Every valid sample is used at the arc length of the moving path, with the quadrature weight
    ``(c_{k-1} + c_k) / 2`` of its two chords (pauses weigh almost nothing); see
    :mod:`._smoothing_spline`. ``f = y_pp + a_z y_p + a_z b_z y`` on the uniform grid in ``p``,
    where ``y_p = L y'`` and ``y_pp = L^2 y''``, then the projection of eqs. (21)-(24).
    """
    from ._smoothing_spline import basis_matrices, fit_penalized_spline

    b, k, d = pos.shape
    f64 = torch.float64
    pair = torch.arange(1, k, device=pos.device).unsqueeze(0) < lengths.unsqueeze(1)
    c = torch.where(pair, chords, torch.zeros_like(chords)).to(f64)
    zero = torch.zeros_like(c[:, :1])
    omega = 0.5 * (torch.cat([zero, c], 1) + torch.cat([c, zero], 1))
    p = s_mov.to(f64) / L.to(f64).clamp_min(torch.finfo(f64).tiny).unsqueeze(1)
    m = cfg.intervals
    coef = fit_penalized_spline(pos, p, omega, m, cfg.spline_bandwidth**4)  # (B, M + 3, d)
    u = torch.linspace(0.0, 1.0, cfg.resample_size, dtype=f64, device=pos.device)
    e0, e1, e2 = basis_matrices(u, m)
    q = e2 + cfg.alpha_z * e1 + (cfg.alpha_z * cfg.beta) * e0
    f = torch.einsum("jc,bcd->bdj", q, coef).to(pos.dtype)
    z0 = (e1[0] @ coef).to(pos.dtype)  # y_p(0) = L y'(0)
    return _project_targets(f, goal, amp, cfg), z0


def _fit_chunk_kernel(
    positions: Tensor,
    timestamps: Tensor | None,
    lengths: Tensor,
    cfg: ALDMPConfig,
    dt: float,
    on_error: str,
    fit_speed: bool,
    data_dtype: torch.dtype | None = None,
    raw_t=None,
) -> ALDMPParams:
    """One chunk by the fused CPU kernel; trajectories it defers are fitted by the torch code.

    ``timestamps`` are relative to each trajectory's start (:func:`~._batch.coerce_inputs`);
    ``raw_t`` are those given, for the deferred trajectories' problem reports.
    """
    from ._threads import run_in_threads
    from ._uniform_kernel import STATUS_OK, uniform_targets

    raise_or_keep([], on_error)  # validates on_error before any work
    b, k, d = positions.shape
    if b == 0 or k < cfg.min_samples:  # nothing the kernel could fit
        return _fit_chunk(
            positions,
            timestamps if raw_t is None else raw_t,
            lengths,
            cfg,
            dt=dt,
            on_error=on_error,
            fit_speed=fit_speed,
            data_dtype=data_dtype,
        )
    dtype = positions.dtype
    pos = positions.detach().contiguous()
    t = None if timestamps is None else timestamps.detach().contiguous()
    lens = lengths.contiguous()
    f = torch.empty(b, d, cfg.resample_size, dtype=dtype)
    f64 = torch.float64
    L, dur, pause = (torch.empty(b, dtype=f64) for _ in range(3))
    z0 = torch.empty(b, d, dtype=f64)
    v = torch.full((b, cfg.n_speed_basis) if fit_speed else (1, 1), float("nan"), dtype=f64)
    centers = basis_centers(cfg.n_speed_basis, cfg.alpha_x)
    status = torch.empty(b, dtype=torch.int8)
    args = (
        pos.numpy(),
        (t if t is not None else pos.new_zeros(1, 1)).numpy(),
        t is not None,
        float(dt),
        lens.numpy(),
    )
    options = (
        float(cfg.stationary_threshold),
        float(cfg.thinning_step),
        int(cfg.min_samples),
        float(torch.finfo(data_dtype or dtype).eps),
        cfg.scaling == "goal",
        cfg.interpolation == "spline",
        float(cfg.alpha_z),
        float(cfg.beta),
    )
    outputs = (f.numpy(), L.numpy(), z0.numpy(), dur.numpy(), pause.numpy())
    speed = (centers.numpy(), basis_widths(centers).numpy(), float(cfg.alpha_x))
    speed = speed + (float(cfg.regularization), v.numpy(), fit_speed, status.numpy())
    run_in_threads(lambda lo, hi: uniform_targets(*args, lo, hi, *options, *outputs, *speed), b)

    ok = status == STATUS_OK
    start = pos[:, 0].clone()
    goal = _gather_last(pos, lens)
    L, dur, pause, z0 = (x.to(dtype) for x in (L, dur, pause, z0))
    amp = amplitude_of(cfg.scaling, start, goal, L)
    w = _project_targets(f, goal, amp, cfg)
    if fit_speed:
        v = v.to(dtype)
    else:
        v = torch.full((b, cfg.n_speed_basis), float("nan"), dtype=dtype)
    results = {
        "weights": w,
        "speed_weights": v,
        "length": L,
        "goal": goal,
        "start": start,
        "z0": z0,
        "amplitude": amp,
        "duration": dur,
        "pause_duration": pause,
        "valid": torch.ones(b, dtype=torch.bool),
    }
    problems: list[TrajectoryProblem] = []
    if not bool(ok.all()):
        idx = torch.nonzero(~ok).flatten()
        if t is not None and raw_t is not None:
            t_sub = torch.as_tensor(raw_t)[idx.to(torch.as_tensor(raw_t).device)]
        else:
            t_sub = None if t is None else t[idx]
        sub = _fit_chunk(
            pos[idx],
            t_sub,
            lens[idx],
            cfg,
            dt=dt,
            on_error="skip",
            fit_speed=fit_speed,
            backend="torch",
            data_dtype=data_dtype,
        )
        for name, out in results.items():
            out[idx] = getattr(sub, name)
        problems = [replace(p, index=int(idx[p.index])) for p in sub.problems]
    raise_or_keep(problems, on_error)
    return ALDMPParams(**results, problems=problems, config=cfg)


def _forcing_targets(y, dy, d2y, L, goal, amp, x, cfg: ALDMPConfig) -> Tensor:
    """Right-hand side of eq. (23): ``(L^2 y'' - a_z (b_z (g - y) - L y')) / (amp x)``."""
    Lb = L.view(-1, 1, 1)
    f = Lb * Lb * d2y - cfg.alpha_z * (cfg.beta * (goal.unsqueeze(1) - y) - Lb * dy)
    return f / (amp.unsqueeze(1) * x.unsqueeze(-1))


def _fit_uniform(pt, diffs, seg, s, clen, L, goal, amp, cfg: ALDMPConfig):
    """Weights from a cubic interpolant over arc length, resampled uniformly in ``s / L``.

    The interpolant is the C2 cubic spline through the samples over their chord-length parameter
    (``interpolation="spline"``) or the C1 Hermite spline with Bessel tangents (``"hermite"``).
    Its value and first two arc-length derivatives at the resampled points are linear in the
    sample, the chord and the two knot tangents around each point, so the forcing targets of
    eq. (23) are assembled from per-point scalar coefficients, and all trajectories share the phase
    grid (eq. 24) and the projection of eqs. (21)-(22).

    Parameters
    ----------
    pt : Tensor, shape (B, d, K)
        Positions, time last (compacted: stationary samples removed).
    diffs : Tensor, shape (B, d, K-1)
        Chord vectors ``y_{k+1} - y_k``.
    seg : Tensor, shape (B, K-1)
        Chord lengths (0 over the padding); ``s`` their cumulative sum, shape (B, K).
    """
    b, d, k = pt.shape
    dtype, device = pt.dtype, pt.device
    n_out = cfg.resample_size
    hseg = seg.clamp_min(torch.finfo(dtype).tiny)
    if cfg.interpolation == "spline":
        tangents = spline_tangents(diffs, hseg, clen)
    else:
        tangents = bessel_tangents(diffs, hseg, clen)
    # The position of each target inside its segment, (target - s0) / h0, is computed in
    # float64: for float32 input it would otherwise lose most of its digits on short segments.
    f64 = torch.float64
    s, L_in, L = s.to(f64), L, L.to(f64)
    u = torch.linspace(0.0, 1.0, n_out, dtype=f64, device=device)
    targets = u.unsqueeze(0) * L.unsqueeze(1)
    hi = (clen - 2).clamp_min(0).unsqueeze(1)
    idx = torch.searchsorted(s, targets, right=True) - 1
    idx = torch.minimum(idx.clamp_min(0), hi)  # segment [idx, idx + 1] holds each target
    h0_64 = hseg.to(f64).gather(1, idx)
    tau = ((targets - s.gather(1, idx)) / h0_64).clamp(0.0, 1.0).to(dtype)
    h0 = h0_64.to(dtype)
    # Hermite form: y = y0 + h01 D0 + h10 h0 m0 + h11 h0 m1 and its derivatives in s.
    t2 = tau * tau
    t3 = t2 * tau
    h01, h10, h11 = -2 * t3 + 3 * t2, t3 - 2 * t2 + tau, t3 - t2
    dh01, dh10, dh11 = -6 * t2 + 6 * tau, 3 * t2 - 4 * tau + 1, 3 * t2 - 2 * tau
    d2h01, d2h10, d2h11 = -12 * tau + 6, 6 * tau - 4, 6 * tau - 2
    Lc = L_in.unsqueeze(1)
    az, ab = cfg.alpha_z, cfg.alpha_z * cfg.beta
    # f = L^2 y'' + a_z L y' + a_z b_z y - a_z b_z g   (eq. 23 before the division)
    r0 = Lc / h0
    c_d = r0 * r0 * d2h01 + az * r0 * dh01 + ab * h01
    c_m0 = Lc * (r0 * d2h10 + az * dh10) + ab * h10 * h0
    c_m1 = Lc * (r0 * d2h11 + az * dh11) + ab * h11 * h0
    gi = idx.unsqueeze(1).expand(b, d, n_out)
    f = ab * pt.gather(2, gi)
    f = f + c_d.unsqueeze(1) * diffs.gather(2, gi)
    f = f + c_m0.unsqueeze(1) * tangents.gather(2, gi)
    f = f + c_m1.unsqueeze(1) * tangents.gather(2, gi + 1)
    return _project_targets(f, goal, amp, cfg), L_in.unsqueeze(-1) * tangents[:, :, 0]


def _project_targets(f: Tensor, goal: Tensor, amp: Tensor, cfg: ALDMPConfig) -> Tensor:
    """Weights (B, d, N) from forcing targets on the shared uniform grid, eqs. (21)-(24).

    ``f`` (B, d, n_out) holds ``L^2 y'' + a_z L y' + a_z b_z y`` at ``s / L = u_k``; the constant
    ``- a_z b_z g`` of eq. (23) and the division by ``amp x_k`` are folded into the projection.
    """
    b, d, n_out = f.shape
    u = torch.linspace(0.0, 1.0, n_out, dtype=torch.float64, device=f.device).to(f.dtype)
    x = torch.exp(-cfg.alpha_x * u)  # eq. (24), shared by the whole batch
    proj = ridge_projection(normalized_basis(x, cfg.n_basis, cfg.alpha_x), cfg.regularization)
    proj = proj / x.unsqueeze(1)  # the 1 / x_k of eq. (23)
    w = (f.reshape(b * d, n_out) @ proj).reshape(b, d, -1)
    w = w - (cfg.alpha_z * cfg.beta) * goal.unsqueeze(-1) * proj.sum(0)
    return w / amp.unsqueeze(-1)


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


def _fit_speed(s, ct, clen, L, cfg: ALDMPConfig) -> Tensor:
    """Speed weights ``v`` by eq. (28) at the measurement times, shape (B, M).

    As in the paper the regression runs over the samples in time, which puts more weight on the
    slow parts of the movement than a grid uniform in arc length would; the phase of each sample
    is that of its arc length (eq. 24) and its speed the forward difference of eq. (19).
    """
    b, k = s.shape
    mask = torch.arange(k, device=s.device).unsqueeze(0) < clen.unsqueeze(1)
    x = torch.exp(-cfg.alpha_x * s / L.unsqueeze(1))
    seg_speed = (s[:, 1:] - s[:, :-1]) / (ct[:, 1:] - ct[:, :-1]).clamp_min(1e-300)
    seg_idx = torch.minimum(
        torch.arange(k, device=s.device).unsqueeze(0), (clen - 2).clamp_min(0).unsqueeze(1)
    )
    speed = seg_speed.gather(1, seg_idx)  # eq. (19); the last sample repeats the last segment
    design_v = normalized_basis(x, cfg.n_speed_basis, cfg.alpha_x)
    return masked_ridge_solve(
        design_v, ((speed - 1.0) / x).unsqueeze(-1), mask, cfg.regularization
    ).squeeze(1)
