"""The fused CPU kernel of the uniform AL-DMP fit (``_uniform_kernel.py``), on the torch side:
when it runs (:func:`use_uniform_kernel`) and how its results become :class:`ALDMPParams`
(:func:`fit_chunk_kernel`, every trajectory it defers fitted by the torch reference)."""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np
import torch
from torch import Tensor

from ..errors import ConfigError, TrajectoryProblem
from ._aldmp_config import ALDMPConfig, ALDMPParams
from ._aldmp_core import uniform_projection
from ._batch import raise_or_keep
from ._params import default_chunk_size, run_chunked
from ._threads import intra_op_threads, kernel_threads, torch_on_one_thread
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

    The kernel writes every result (the weights already projected onto the basis), so the torch
    side only allocates: it runs on one intra-op thread (:func:`~._threads.torch_on_one_thread`),
    the torch refit of deferred rows on the kernel's threads.
    """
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
    pos = positions.detach().contiguous()
    t = None if timestamps is None else timestamps.detach().contiguous()
    lens = lengths.contiguous()
    threads = kernel_threads()
    with torch_on_one_thread():
        results, ok = _run_kernel(pos, t, lens, cfg, dt, fit_speed, data_dtype, threads)
        deferred = None if bool(ok.all()) else torch.nonzero(~ok).flatten()
    problems: list[TrajectoryProblem] = []
    if deferred is not None:
        idx = deferred
        if t is not None and raw_t is not None:
            t_sub = torch.as_tensor(raw_t)[idx.to(torch.as_tensor(raw_t).device)]
        else:
            t_sub = None if t is None else t[idx]
        with intra_op_threads(threads):  # in the torch code's chunks: its temporaries are large
            sub = run_chunked(
                reference,
                pos[idx],
                t_sub,
                lens[idx],
                default_chunk_size(pos.device),
                config=cfg,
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


@lru_cache(maxsize=16)
def _kernel_projection(cfg: ALDMPConfig, dtype: torch.dtype) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's projection arguments for a config (it depends on nothing else): ``P / x``
    of :func:`~._aldmp_core.uniform_projection` transposed, (N, J) in ``dtype``, and its
    sums over the grid (N,) in float64 (eqs. 21-24). Built once per config and dtype, not for every
    chunk (1 ms each time: 0.3 s of CPU over 300 batches of a streamed data set). The kernel
    only reads them."""
    proj = uniform_projection(cfg, torch.float64)[2]  # (J, N): the grid's P / x, eqs. (21)-(24)
    return proj.T.to(dtype).contiguous().numpy(), proj.sum(0).numpy()


def _run_kernel(pos, t, lens, cfg: ALDMPConfig, dt, fit_speed, data_dtype, threads):
    """The kernel over a chunk on ``threads`` threads: the results of :class:`ALDMPParams` by
    name (rows the kernel defers unset) and which rows it fitted."""
    from ._threads import run_in_threads
    from ._uniform_kernel import SCALING_CODES, STATUS_OK, uniform_targets

    b, _, d = pos.shape
    dtype = pos.dtype
    proj_t, proj_sum = _kernel_projection(cfg, dtype)
    results = {
        "weights": torch.empty(b, d, proj_t.shape[0], dtype=dtype),
        "speed_weights": torch.empty(b, cfg.n_speed_basis, dtype=dtype),
        "length": torch.empty(b, dtype=dtype),
        "goal": torch.empty(b, d, dtype=dtype),
        "start": torch.empty(b, d, dtype=dtype),
        "z0": torch.empty(b, d, dtype=dtype),
        "amplitude": torch.empty(b, d, dtype=dtype),
        "duration": torch.empty(b, dtype=dtype),
        "pause_duration": torch.empty(b, dtype=dtype),
        "valid": torch.ones(b, dtype=torch.bool),
    }
    if fit_speed:  # the kernel writes the speed weights in their dtype (rounded from float64)
        v = results["speed_weights"]
    else:
        v = torch.empty(1, 1, dtype=dtype)
        results["speed_weights"].fill_(float("nan"))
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
        SCALING_CODES[cfg.scaling],
        cfg.interpolation == "spline",
        float(cfg.alpha_z),
        float(cfg.beta),
        proj_t,
        proj_sum,
    )
    names = ("weights", "start", "goal", "amplitude", "length", "z0", "duration", "pause_duration")
    outputs = tuple(results[name].numpy() for name in names)
    speed = (centers.numpy(), basis_widths(centers).numpy(), float(cfg.alpha_x))
    speed = speed + (float(cfg.regularization), v.numpy(), fit_speed, status.numpy())
    run_in_threads(
        lambda lo, hi: uniform_targets(*args, lo, hi, *options, *outputs, *speed), b, threads
    )
    return results, status == STATUS_OK
