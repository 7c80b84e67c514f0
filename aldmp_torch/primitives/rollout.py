"""Reproduction: Algorithm 1 for AL-DMPs, Euler integration of DMPs, AL-DMP -> DMP conversion."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from ..errors import ConfigError
from ._threads import intra_op_threads, threads_for
from .aldmp import ALDMPParams
from .basis import forcing_term, speed_profile
from .dmp import DMPConfig, DMPParams, fit_dmp

__all__ = ["Rollout", "rollout_aldmp", "rollout_dmp", "aldmp_to_dmp"]


@dataclass
class Rollout:
    """Integrated trajectories of a batch.

    Attributes
    ----------
    positions, velocities : Tensor, shape (B, T, d)
        ``y`` and the robot velocity ``y_dot`` at each step (padding repeats the final state).
    times : Tensor, shape (B, T)
    phase : Tensor, shape (B, T)
    lengths : Tensor, shape (B,)
        Number of valid steps of each trajectory.
    """

    positions: Tensor
    velocities: Tensor
    times: Tensor
    phase: Tensor
    lengths: Tensor


def _per_batch(value, b: int, like: Tensor, name: str) -> Tensor:
    out = torch.as_tensor(value, dtype=like.dtype, device=like.device)
    if out.dim() == 0:
        out = out.expand(b)
    if out.shape != (b,):
        raise ConfigError(f"{name} must be a scalar or have shape ({b},), got {tuple(out.shape)}")
    if not bool((out > 0).all()):
        raise ConfigError(f"{name} must be positive")
    return out


def rollout_aldmp(
    params: ALDMPParams,
    dt: float | Tensor | None = None,
    *,
    speed: float | Tensor | Callable[[Tensor], Tensor] | None = None,
    duration: float | Tensor | None = None,
    min_speed: float = 1e-3,
    max_steps: int = 200_000,
) -> Rollout:
    """Integrate AL-DMPs with Euler steps of constant time, Algorithm 1 of the paper.

    Each step computes the arc-length derivatives of eqs. (9)-(11), the speed ``s_dot`` at the
    current phase, the time derivatives by eqs. (29), (36), (31), and an Euler step.

    Parameters
    ----------
    params : ALDMPParams
        Batch of B primitives (invalid ones are integrated too and stay NaN).
    dt : float or Tensor (B,), optional
        Servo period; default ``duration / 1000`` of each demonstration.
    speed : None, float, Tensor (B,) or callable
        ``None``: the fitted speed profile (eq. 27). A number or (B,) tensor: constant speed
        (``1.0`` is the paper's ``v = 0`` case, where time steps equal arc-length steps). A
        callable maps the phase (B,) to the speed (B,).
    duration : float or Tensor (B,), optional
        Integrate for this long instead of stopping at ``x = exp(-alpha_x)``.
    min_speed : float
        Floor on the speed, as a fraction of the mean demonstrated speed ``L / T``, so that a
        fitted profile that touches zero (still ends of point-to-point movements) cannot stall
        the integration.
    max_steps : int
        Safety bound on the number of steps.

    Returns
    -------
    Rollout
    """
    cfg = params.config
    y = params.start.clone()
    z = params.z0.clone()
    b, d = y.shape
    dtype, device = y.dtype, y.device
    L = params.length
    T = torch.nan_to_num(params.duration, nan=1.0)
    step = _per_batch(T / 1000.0 if dt is None else dt, b, y, "dt")
    x = torch.ones(b, dtype=dtype, device=device)
    x_end = math.exp(-cfg.alpha_x)
    floor = min_speed * torch.nan_to_num(L / T, nan=1.0).clamp_min(1e-300)
    limit = None if duration is None else _per_batch(duration, b, y, "duration")
    if callable(speed):
        speed_fn = speed
    elif speed is None:
        options = (cfg.basis, cfg.basis_options)
        speed_fn = lambda ph: speed_profile(ph, params.speed_weights, cfg.alpha_x, *options)  # noqa: E731
    else:
        const = _per_batch(speed, b, y, "speed")
        speed_fn = lambda ph: const  # noqa: E731
    t = torch.zeros(b, dtype=dtype, device=device)
    active = torch.ones(b, dtype=torch.bool, device=device)
    lengths = torch.ones(b, dtype=torch.long, device=device)
    # Every step is a few dozen operations on (B, d) and (B, N) tensors: small ones run on one
    # thread (see _threads.py).
    with intra_op_threads(threads_for(b * params.weights.shape[-1] * d, device)):
        ys, vs, ts, xs, lengths = _aldmp_steps(
            params, y, z, x, t, active, lengths, step, floor, limit, speed_fn, x_end, max_steps
        )
    velocities = torch.stack(vs, 1)
    return Rollout(torch.stack(ys, 1), velocities, torch.stack(ts, 1), torch.stack(xs, 1), lengths)


def _aldmp_steps(params, y, z, x, t, active, lengths, step, floor, limit, speed_fn, x_end, n):
    """The Euler steps of :func:`rollout_aldmp`; returns the lists of states and the lengths."""
    cfg = params.config
    L = params.length
    ys, vs, ts, xs = [y], [], [t], [x]
    for _ in range(n):
        f = forcing_term(
            x, params.weights, params.amplitude, cfg.alpha_x, cfg.basis, cfg.basis_options
        )
        Lc = L.unsqueeze(-1)
        z_s = (cfg.alpha_z * (cfg.beta * (params.goal - y) - z) + f) / Lc  # eq. (9)
        y_s = z / Lc  # eq. (10)
        x_s = -cfg.alpha_x * x / L  # eq. (11)
        sdot = torch.maximum(speed_fn(x), floor)
        y_t = y_s * sdot.unsqueeze(-1)  # eq. (29)
        z_t = z_s * sdot.unsqueeze(-1)  # eq. (36)
        x_t = x_s * sdot  # eq. (31)
        vs.append(torch.where(active.unsqueeze(-1), y_t, torch.zeros_like(y_t)))
        a = active.unsqueeze(-1)
        y = torch.where(a, y + y_t * step.unsqueeze(-1), y)
        z = torch.where(a, z + z_t * step.unsqueeze(-1), z)
        x = torch.where(active, x + x_t * step, x)
        t = torch.where(active, t + step, t)
        ys.append(y)
        ts.append(t)
        xs.append(x)
        lengths = lengths + active.to(torch.long)
        if limit is None:
            active = active & (x > x_end)
        else:
            active = active & (t < limit - 0.5 * step)
        if not bool(active.any()):
            break
    vs.append(torch.zeros_like(y))
    return ys, vs, ts, xs, lengths


def rollout_dmp(
    params: DMPParams,
    dt: float | Tensor | None = None,
    *,
    duration: float | Tensor | None = None,
) -> Rollout:
    """Euler integration of standard DMPs, eqs. (1)-(4), with a constant time step.

    Parameters
    ----------
    params : DMPParams
    dt : float or Tensor (B,), optional
        Time step; default ``tau / 1000``.
    duration : float or Tensor (B,), optional
        Integration time; default ``tau`` (the phase then ends at ``exp(-alpha_x)``).

    Returns
    -------
    Rollout
    """
    cfg = params.config
    y, z = params.start.clone(), params.z0.clone()
    b, d = y.shape
    tau = torch.nan_to_num(params.tau, nan=1.0)
    step = _per_batch(tau / 1000.0 if dt is None else dt, b, y, "dt")
    horizon = tau if duration is None else _per_batch(duration, b, y, "duration")
    n_steps = int(torch.ceil((horizon / step).max() - 1e-9).item())
    x = torch.ones(b, dtype=y.dtype, device=y.device)
    t = torch.zeros_like(x)
    ys, vs, ts, xs = [y], [], [t], [x]
    lengths = torch.ones(b, dtype=torch.long, device=y.device)
    tc = tau.unsqueeze(-1)
    with intra_op_threads(threads_for(b * params.weights.shape[-1] * d, y.device)):
        for _ in range(n_steps):
            active = t < horizon - 0.5 * step
            f = forcing_term(
                x, params.weights, params.amplitude, cfg.alpha_x, cfg.basis, cfg.basis_options
            )
            z_t = (cfg.alpha_z * (cfg.beta * (params.goal - y) - z) + f) / tc  # eq. (1)
            y_t = z / tc  # eq. (2)
            x_t = -cfg.alpha_x * x / tau  # eq. (3)
            a = active.unsqueeze(-1)
            vs.append(torch.where(a, y_t, torch.zeros_like(y_t)))
            y = torch.where(a, y + y_t * step.unsqueeze(-1), y)
            z = torch.where(a, z + z_t * step.unsqueeze(-1), z)
            x = torch.where(active, x + x_t * step, x)
            t = torch.where(active, t + step, t)
            lengths = lengths + active.to(torch.long)
            ys.append(y)
            ts.append(t)
            xs.append(x)
    vs.append(torch.zeros_like(y))
    return Rollout(
        torch.stack(ys, 1), torch.stack(vs, 1), torch.stack(ts, 1), torch.stack(xs, 1), lengths
    )


def aldmp_to_dmp(
    params: ALDMPParams,
    dt: float | Tensor | None = None,
    dmp_config: DMPConfig | None = None,
    *,
    speed: float | Tensor | Callable[[Tensor], Tensor] | None = None,
) -> DMPParams:
    """Convert AL-DMPs to standard DMPs for control (Sec. 7 of the paper).

    The AL-DMP is reproduced with Algorithm 1 at a high rate (default ``duration / 2000``) and a
    DMP is fitted to the synthetic samples, with ``tau`` equal to the reproduced duration.

    Parameters
    ----------
    params : ALDMPParams
    dt : float or Tensor (B,), optional
    dmp_config : DMPConfig, optional
        Default: same N, gains, phase decay and scaling as the AL-DMP.
    speed : see :func:`rollout_aldmp`

    Returns
    -------
    DMPParams
    """
    cfg = params.config
    if dmp_config is None:
        dmp_config = DMPConfig(
            n_basis=cfg.n_basis,
            alpha_z=cfg.alpha_z,
            beta_z=cfg.beta_z,
            alpha_x=cfg.alpha_x,
            scaling=cfg.scaling,
        )
    T = torch.nan_to_num(params.duration, nan=1.0)
    roll = rollout_aldmp(params, T / 2000.0 if dt is None else dt, speed=speed)
    out = fit_dmp(roll.positions, roll.times, roll.lengths, dmp_config, on_error="skip")
    out.valid = out.valid & params.valid
    return out
