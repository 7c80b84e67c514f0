"""The fused CPU kernel of the uniform AL-DMP fit (``_uniform_kernel.py``), on the torch side:
when it runs (:func:`use_uniform_kernel`) and how its targets become :class:`ALDMPParams`
(:func:`fit_chunk_kernel`, every trajectory it defers fitted by the torch reference)."""

from __future__ import annotations

from dataclasses import replace

import torch
from torch import Tensor

from ..errors import ConfigError, TrajectoryProblem
from ._aldmp_config import ALDMPConfig, ALDMPParams
from ._aldmp_core import project_uniform_targets
from ._batch import _gather_last, raise_or_keep
from ._scaling import amplitude_of
from .basis import basis_centers, basis_widths

__all__ = ["use_uniform_kernel", "fit_chunk_kernel"]


def use_uniform_kernel(backend: str, positions: Tensor, cfg: ALDMPConfig) -> bool:
    """Whether the fused CPU kernel runs a chunk (ConfigError when ``"numba"`` cannot)."""
    from ._time_kernel import BACKENDS, kernel_reasons  # numba loads on first use

    if backend not in BACKENDS:
        raise ConfigError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "torch":
        return False
    fit = []
    if cfg.method != "uniform":
        fit.append(f"method={cfg.method!r} (the kernel implements method='uniform')")
    elif cfg.interpolation == "penalized":
        fit.append("interpolation='penalized' (the kernel implements the interpolants)")
    elif cfg.basis != "gaussian":
        fit.append(f"basis {cfg.basis!r} (the kernel implements the Gaussian speed basis)")
    reasons = kernel_reasons(positions) + fit
    if backend == "numba" and reasons:
        raise ConfigError("backend='numba' cannot run: " + "; ".join(reasons))
    return not reasons


def fit_chunk_kernel(
    positions: Tensor,
    timestamps: Tensor | None,
    lengths: Tensor,
    cfg: ALDMPConfig,
    dt: float,
    on_error: str,
    fit_speed: bool,
    data_dtype: torch.dtype | None = None,
    raw_t=None,
    *,
    reference,
) -> ALDMPParams:
    """One chunk by the fused CPU kernel; trajectories it defers are fitted by the torch code.

    ``timestamps`` are relative to each trajectory's start (:func:`~._batch.coerce_inputs`);
    ``raw_t`` are those given, for the deferred trajectories' problem reports.
    ``reference(positions, timestamps, lengths, cfg, **options)`` is the torch chunk fit
    (``aldmp._fit_chunk``).
    """
    from ._threads import run_in_threads
    from ._uniform_kernel import STATUS_OK, uniform_targets

    raise_or_keep([], on_error)  # validates on_error before any work
    b, k, d = positions.shape
    if b == 0 or k < cfg.min_samples:  # nothing the kernel could fit
        return reference(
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
    w = project_uniform_targets(f, goal, amp, cfg)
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
        sub = reference(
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
