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
one pass; the batched torch code is the reference (GPUs, gradients, and every trajectory the
kernel leaves to it).

The module is split along its jobs: options and results in ``_aldmp_config.py``; the
branch-free mathematics of the fit, shared with the ONNX feature graph
(:class:`~aldmp_torch.primitives.traceable.TraceableALDMP`), in ``_aldmp_core.py``; the torch
side of the kernel in ``_aldmp_kernel.py``; the forcing-term scaling in ``_scaling.py``. This
module is the fit itself: chunks, the float16/float32 precision policy, the problem reports
and ``on_error`` around the core, and the penalised spline. Its public names stay importable
from here.

Regular curves (Sec. 2): segments shorter than ``stationary_threshold`` times the mean chord
are pauses (including the still ends of point-to-point movements). They are skipped in the spatial
fit and their total time is reported as ``pause_duration``; the speed profile (eq. 28) is fitted
over all samples, pauses included, since they are part of the timing.
"""

from __future__ import annotations

from dataclasses import replace

import torch
from torch import Tensor

from ..errors import ConfigError, TrajectoryProblem
from ..problems import Problem
from ._aldmp_config import INTERPOLATIONS, ALDMPConfig, ALDMPParams
from ._aldmp_core import (
    MovingPath,
    adaptive_weights,
    compacted_path,
    moving_path,
    path_codes,
    path_ends,
    penalized_weights,
    speed_weights,
    uniform_projection,
    uniform_weights,
)
from ._aldmp_kernel import fit_chunk_kernel, use_uniform_kernel
from ._batch import (
    cast_results,
    coerce_inputs,
    mark_bad,
    prepare_batch,
    raise_or_keep,
)
from ._params import default_chunk_size, nan_invalid, run_chunked
from ._scaling import (
    GOAL_CONDITIONING_LIMIT,
    SCALINGS,
    IllConditionedWarning,
    amplitude_of,
    scaling_problems,
    scaling_reports,
    warn_ill_conditioned,
)
from ._threads import (
    KERNEL_CHUNK_SIZE,
    TORCH_CPU_CHUNK_SIZE,
    UNIFORM_KERNEL_CHUNK_SIZE,
    torch_on_one_thread,
)

__all__ = [
    "ALDMPConfig",
    "ALDMPParams",
    "IllConditionedWarning",
    "fit_aldmp",
    "aldmp_chunk_size",
    "amplitude_of",
    "SCALINGS",
    "INTERPOLATIONS",
    "GOAL_CONDITIONING_LIMIT",
    "KERNEL_CHUNK_SIZE",
    "UNIFORM_KERNEL_CHUNK_SIZE",
    "TORCH_CPU_CHUNK_SIZE",
    "scaling_problems",
    "warn_ill_conditioned",
]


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
        Trajectories processed at once (default 2048 for the torch code on CPU, where large
        temporaries are slow to allocate and fall out of the caches, 65536 on the fused kernel
        of the uniform method, which has none, and 131072 on GPUs); results do not depend on
        it.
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
    on_kernel = _on_the_kernel(positions, config, backend)
    if chunk_size is None:
        chunk_size = aldmp_chunk_size(positions, config, backend)
    with torch_on_one_thread(on_kernel):  # the kernel takes the cores (see _threads.py)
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


def _on_the_kernel(positions: Tensor, config: ALDMPConfig | None, backend: str) -> bool:
    """Whether the fit runs on the fused kernel (a bad option: no; the fit reports it)."""
    try:
        cfg = (config or ALDMPConfig()).check()
        return positions.dim() == 3 and use_uniform_kernel(backend, positions, cfg)
    except ConfigError:
        return False


def aldmp_chunk_size(positions, config: ALDMPConfig | None = None, backend: str = "auto") -> int:
    """Default trajectories per chunk of :func:`fit_aldmp` for this input and backend."""
    if not torch.is_tensor(positions):
        positions = torch.as_tensor(positions)
    if positions.dim() == 3 and use_uniform_kernel(
        backend, positions, (config or ALDMPConfig()).check()
    ):
        return UNIFORM_KERNEL_CHUNK_SIZE
    if positions.device.type == "cpu":
        return TORCH_CPU_CHUNK_SIZE
    return default_chunk_size(positions.device)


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
    the data were given in, whose rounding the degeneracy tests allow for.

    The torch backend is the branch-free core of ``_aldmp_core.py`` (the feature graph's) with
    the reports around it: the batch is validated (``prepare_batch``), the trajectories the
    core's problem codes flag are reported and neutralised, then the weights are fitted.
    """
    cfg = (config or ALDMPConfig()).check()
    if backend != "torch":
        raw_t = timestamps  # the deferred trajectories' problems quote the times as given
        positions, timestamps, lengths = coerce_inputs(
            positions, timestamps, lengths, dt=dt, relative_time=True
        )
        if use_uniform_kernel(backend, positions, cfg):
            return fit_chunk_kernel(
                positions,
                timestamps,
                lengths,
                cfg,
                dt,
                on_error,
                fit_speed,
                data_dtype,
                raw_t,
                reference=_fit_chunk,
            )
        timestamps = raw_t  # the torch code below makes them relative itself
    batch = prepare_batch(
        positions, timestamps, lengths, dt=dt, min_samples=cfg.min_samples, relative_time=True
    )
    dtype = data_dtype or batch.positions.dtype
    for _ in range(2):
        path = moving_path(batch.positions, batch.timestamps, batch.lengths, cfg)
        bad, problems = _path_problems(batch.valid, path, cfg, dtype)
        if not bad.any():
            break
        batch = mark_bad(batch, bad, problems)
    raise_or_keep(batch.problems, on_error)
    n = batch.lengths
    if cfg.method == "uniform" and cfg.interpolation == "penalized":
        L, start, goal = path_ends(path, n)
        amp = amplitude_of(cfg.scaling, start, goal, L)
        w, z0 = penalized_weights(path, n, L, goal, amp, cfg)
    else:
        pt, clen, diffs, seg, s, L, start, goal = compacted_path(path, n)
        amp = amplitude_of(cfg.scaling, start, goal, L)
        if cfg.method == "uniform":
            proj = uniform_projection(cfg, pt.dtype, pt.device)[2]
            w, z0 = uniform_weights(pt, diffs, seg, s, clen, L, goal, amp, cfg, proj)
        else:
            w, z0 = adaptive_weights(pt, clen, s, L, goal, amp, cfg)
    if fit_speed:
        # Eq. (28) runs over all measurement times, pauses included: only the spatial fit needs
        # a regular curve, and the slow samples are what the timing of the movement consists of.
        # The phase of each sample is that of its arc length along the moving path (eq. 24).
        v = speed_weights(path.s_mov, batch.timestamps, n, L, cfg)
    else:
        v = torch.full(
            (w.shape[0], cfg.n_speed_basis), float("nan"), dtype=w.dtype, device=w.device
        )
    valid = batch.valid
    w, v, L, goal, start, z0, amp, duration, pause = nan_invalid(
        valid, w, v, L, goal, start, z0, amp, path.duration, path.pause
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


def _path_problems(
    valid: Tensor, path: MovingPath, cfg: ALDMPConfig, dtype: torch.dtype
) -> tuple[Tensor, list[TrajectoryProblem]]:
    """The core's problem codes (:func:`~._aldmp_core.path_codes`) as problem reports."""
    codes, scale, coincide = path_codes(valid, path, cfg, torch.finfo(dtype).eps)
    few = codes == Problem.FEW_MOVING
    problems = scaling_reports(torch.where(few, 0, codes), path.total, scale, coincide, dtype)
    for i in torch.nonzero(few).flatten().tolist():
        problems.append(
            Problem.FEW_MOVING.at(i, n_moving=int(path.n_moving[i]), min_samples=cfg.min_samples)
        )
    return codes > 0, sorted(problems, key=lambda p: p.index)
