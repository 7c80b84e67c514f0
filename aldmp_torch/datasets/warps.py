"""Time warps: re-time trajectories without changing their spatial path.

A warp is a monotone map ``sigma`` from the *new* time ``t'`` (seconds since the start of the
new trajectory) to the *old* time (seconds since the start of the original one), with
``sigma(0) = 0`` and ``sigma(T') = T``, where ``T`` and ``T'`` are the old and new durations.
The new trajectory is ``y'(t') = y(sigma(t'))``: it visits the same points in the same order,
and its speed is the old speed times ``dsigma/dt'``. :func:`retime` samples it at a constant
time step (by default the original one, so a faster movement has fewer samples), interpolating
the original samples with a cubic spline, so the warped samples lie on the original path
within interpolation error; the first and last samples are the original end points exactly.

Warps provided:

- :func:`paper_warp` -- the warp of the paper (Sec. 6.1 and Fig. 1): the speed is multiplied by
  ``2 (t' + 1) exp((t' + 1)^2 - 2)``, ``t'`` the new time in seconds, i.e.
  ``sigma(t') = exp((t' + 1)^2 - 2) - exp(-1)`` and ``T' = sqrt(2 + ln(T + exp(-1))) - 1``
  (``T = 1.0579 s`` gives the ``T' = 0.5345 s`` of Fig. 1).
- :func:`random_warp` -- a seeded random monotone warp: ``dsigma/dt'`` is proportional to
  ``exp(strength * g(u))`` with ``g`` a smooth random Fourier series of unit pointwise
  variance on the normalised time ``u = t'/T'``; ``strength = 0`` is the identity.
- :func:`speed_up` -- uniform speed change by a factor (``sigma(t') = factor * t'``).
- :func:`insert_pause` -- the hand stands still for a given time at a given fraction of the
  arc length, with smooth (raised-cosine) braking and restarting ramps.
- :func:`resample_shift` -- no re-timing: the same interpolant sampled half a step off the
  original samples, the fair reference for a warped test set of noisy recordings.

:func:`warp_set` applies any of them to every trajectory of a :class:`TrajectorySet` and
returns a new set (labels, groups, queries, ids kept; ``metadata["warps"]`` records the warp).
All functions take numpy arrays or torch tensors and return the same kind (dtype and device
kept); the interpolation itself runs in float64 with scipy.
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from scipy.interpolate import CubicSpline, PchipInterpolator
from scipy.optimize import brentq

from aldmp_torch.datasets._report import apply_policy
from aldmp_torch.datasets.trajectory_set import TrajectorySet, find_sample_problems
from aldmp_torch.errors import (
    ConfigError,
    InvalidTrajectoryError,
    TrajectoryProblem,
    check_on_error,
)

__all__ = [
    "WARPS",
    "insert_pause",
    "paper_sigma",
    "paper_speed_factor",
    "paper_warp",
    "paper_warp_duration",
    "random_warp",
    "random_warp_map",
    "resample_shift",
    "retime",
    "speed_up",
    "warp_set",
]

Sigma = Callable[[np.ndarray], np.ndarray]
_INTERPOLATIONS = ("cubic", "pchip", "linear")
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(48)


# --------------------------------------------------------------------------------------------
# array kind helpers (numpy in -> numpy out, tensor in -> tensor out)
# --------------------------------------------------------------------------------------------


def _to_numpy(x: Any) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def _like(x: np.ndarray, ref: Any) -> Any:
    if isinstance(ref, torch.Tensor):
        return torch.as_tensor(x, dtype=ref.dtype, device=ref.device)
    ref_dtype = np.asarray(ref).dtype
    return x.astype(ref_dtype if ref_dtype.kind == "f" else np.float64, copy=False)


def _check_trajectory(positions: np.ndarray, timestamps: np.ndarray) -> None:
    if positions.ndim != 2 or timestamps.ndim != 1 or positions.shape[0] != timestamps.shape[0]:
        raise InvalidTrajectoryError(
            f"need positions (T, d) and timestamps (T,), got {positions.shape} and "
            f"{timestamps.shape}"
        )
    found = find_sample_problems(positions, timestamps, min_samples=2)
    if found:
        raise InvalidTrajectoryError(found)


# --------------------------------------------------------------------------------------------
# core
# --------------------------------------------------------------------------------------------


def _new_times(new_duration: float, dt: float) -> np.ndarray:
    """``0, dt, 2 dt, ...`` and the exact end ``new_duration`` (last step in [dt/2, 3dt/2))."""
    n_steps = max(1, int(round(new_duration / dt)))
    times = np.arange(n_steps + 1, dtype=np.float64) * dt
    times[-1] = new_duration
    return times


def _solve_duration(sigma: Sigma, old_duration: float) -> float:
    """Smallest ``T'`` with ``sigma(T') = old_duration`` (sigma monotone, sigma(0) = 0)."""

    def f(t: float) -> float:
        return float(np.asarray(sigma(np.asarray([t])), dtype=np.float64)[0]) - old_duration

    hi = max(old_duration, 1e-12)
    for _ in range(200):
        if f(hi) >= 0.0:
            break
        hi *= 2.0
    else:
        raise ConfigError(
            f"the warp never reaches the old duration {old_duration:g} s; pass new_duration"
        )
    return float(brentq(f, 0.0, hi, xtol=1e-14, rtol=4 * np.finfo(float).eps, maxiter=500))


def retime(
    positions: Any,
    timestamps: Any,
    sigma: Sigma,
    new_duration: float | None = None,
    *,
    dt: float | None = None,
    interpolation: str = "cubic",
) -> tuple[Any, Any]:
    """Re-time one trajectory by a monotone map from new to old time.

    Parameters
    ----------
    positions : array or Tensor, shape (T, d)
    timestamps : array or Tensor, shape (T,)
        Strictly increasing sample times (seconds).
    sigma : callable
        ``sigma(t_new) -> t_old`` on arrays of times since the start (new times in
        ``[0, new_duration]``, old times in ``[0, T]`` with ``T = timestamps[-1] -
        timestamps[0]``); non-decreasing with ``sigma(0) = 0``. Values are clipped into
        ``[0, T]``.
    new_duration : float, optional
        ``T'`` with ``sigma(T') = T``; found by root finding when None.
    dt : float, optional
        Time step of the new samples (default: the median step of ``timestamps``).
    interpolation : {"cubic", "pchip", "linear"}
        Interpolant of the original samples: a not-a-knot cubic spline (default, error
        ``O(h^4)``), the shape-preserving PCHIP (no overshoot, ``O(h^3)``) or linear.

    Returns
    -------
    positions : array or Tensor, shape (T_new, d)
        Samples of ``y(sigma(t'))``; the first and last equal the original end points.
    timestamps : array or Tensor, shape (T_new,)
        ``t0 + [0, dt, 2 dt, ..., T']`` with ``t0 = timestamps[0]``; the last step lies in
        ``[dt/2, 3 dt/2)`` so that the end time is exact.

    Raises
    ------
    InvalidTrajectoryError
        Fewer than 2 samples, non-finite values or non-increasing timestamps.
    ConfigError
        Bad ``interpolation``, ``dt`` or ``new_duration``, or a decreasing ``sigma``.
    """
    if interpolation not in _INTERPOLATIONS:
        raise ConfigError(f"interpolation must be one of {_INTERPOLATIONS}, got {interpolation!r}")
    pos = np.asarray(_to_numpy(positions), dtype=np.float64)
    tim = np.asarray(_to_numpy(timestamps), dtype=np.float64)
    if pos.ndim == 1:
        pos = pos.reshape(-1, 1)
    _check_trajectory(pos, tim)
    rel = tim - tim[0]
    old_duration = float(rel[-1])
    if dt is None:
        dt = float(np.median(np.diff(rel)))
    if not np.isfinite(dt) or dt <= 0:
        raise ConfigError(f"dt must be a positive number, got {dt}")
    if new_duration is None:
        new_duration = _solve_duration(sigma, old_duration)
    new_duration = float(new_duration)
    if not np.isfinite(new_duration) or new_duration <= 0:
        raise ConfigError(f"new_duration must be positive, got {new_duration}")

    t_new = _new_times(new_duration, dt)
    t_old = np.asarray(sigma(t_new), dtype=np.float64).reshape(-1)
    if t_old.shape != t_new.shape or not np.isfinite(t_old).all():
        raise ConfigError("sigma must return one finite old time per new time")
    if (np.diff(t_old) < -1e-12 * max(old_duration, 1.0)).any():
        raise ConfigError("sigma must be non-decreasing (a time warp never goes back in time)")
    t_old = np.clip(t_old, 0.0, old_duration)
    t_old = np.maximum.accumulate(t_old)

    if interpolation == "cubic":
        interp = CubicSpline(rel, pos, axis=0, bc_type="not-a-knot")
    elif interpolation == "pchip":
        interp = PchipInterpolator(rel, pos, axis=0)
    else:

        def interp(x: np.ndarray) -> np.ndarray:
            return np.stack([np.interp(x, rel, pos[:, j]) for j in range(pos.shape[1])], 1)

    out = np.asarray(interp(t_old), dtype=np.float64)
    # exact end points (the interpolants pass through them up to rounding)
    out[t_old <= 0.0] = pos[0]
    out[t_old >= old_duration] = pos[-1]
    out[0] = pos[0]
    out[-1] = pos[-1]
    new_tim = tim[0] + t_new
    return _like(out, positions), _like(new_tim, timestamps)


# --------------------------------------------------------------------------------------------
# the paper's warp (Sec. 6.1, Fig. 1)
# --------------------------------------------------------------------------------------------


def paper_speed_factor(t: Any) -> np.ndarray:
    """Speed factor of the paper, ``2 (t + 1) exp((t + 1)^2 - 2)`` (``t``: new time, seconds)."""
    t = np.asarray(t, dtype=np.float64)
    return 2.0 * (t + 1.0) * np.exp((t + 1.0) ** 2 - 2.0)


def paper_sigma(t: Any) -> np.ndarray:
    """Old time of the paper's warp, ``sigma(t) = exp((t + 1)^2 - 2) - exp(-1)``.

    The integral of :func:`paper_speed_factor` from 0 to ``t``.
    """
    t = np.asarray(t, dtype=np.float64)
    return np.exp((t + 1.0) ** 2 - 2.0) - np.exp(-1.0)


def paper_warp_duration(old_duration: Any) -> np.ndarray:
    """New duration of the paper's warp: ``T' = sqrt(2 + ln(T + exp(-1))) - 1``."""
    old = np.asarray(old_duration, dtype=np.float64)
    return np.sqrt(2.0 + np.log(old + np.exp(-1.0))) - 1.0


def paper_warp(
    positions: Any,
    timestamps: Any,
    *,
    dt: float | None = None,
    interpolation: str = "cubic",
) -> tuple[Any, Any]:
    """The paper's nonlinear temporal scaling (Sec. 6.1): speed times ``2(t+1)e^{(t+1)^2-2}``.

    Time is in the units of ``timestamps`` (seconds, as in the paper), counted from the
    trajectory's first sample. A trajectory of duration ``T`` gets the duration
    :func:`paper_warp_duration` ``(T)`` (shorter when ``T > 0.359 s``): it starts at 0.74 times
    the original speed and speeds up. See :func:`retime` for parameters and returns.
    """
    tim = np.asarray(_to_numpy(timestamps), dtype=np.float64)
    old = float(tim[-1] - tim[0]) if tim.size else 0.0
    new_duration = float(paper_warp_duration(old)) if old > 0 else None
    return retime(
        positions, timestamps, paper_sigma, new_duration, dt=dt, interpolation=interpolation
    )


# --------------------------------------------------------------------------------------------
# uniform speed change and pauses
# --------------------------------------------------------------------------------------------


def speed_up(
    positions: Any,
    timestamps: Any,
    factor: float,
    *,
    dt: float | None = None,
    interpolation: str = "cubic",
) -> tuple[Any, Any]:
    """Uniform speed change: ``sigma(t') = factor * t'`` (``factor > 1`` is faster).

    The new duration is ``T / factor``. See :func:`retime` for parameters and returns.
    """
    factor = float(factor)
    if not np.isfinite(factor) or factor <= 0:
        raise ConfigError(f"speed-up factor must be positive, got {factor}")
    tim = np.asarray(_to_numpy(timestamps), dtype=np.float64)
    old = float(tim[-1] - tim[0]) if tim.size else 0.0
    return retime(
        positions,
        timestamps,
        lambda t: factor * np.asarray(t, dtype=np.float64),
        old / factor if old > 0 else None,
        dt=dt,
        interpolation=interpolation,
    )


def _time_at_fraction(positions: np.ndarray, rel: np.ndarray, fraction: float) -> float:
    """Old time at which the chord arc length reaches ``fraction * L``."""
    seg = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    s = np.concatenate(([0.0], np.cumsum(seg)))
    total = s[-1]
    if total <= 0.0:
        return fraction * rel[-1]
    target = fraction * total
    k = int(np.searchsorted(s, target, side="left"))
    if k == 0:
        return 0.0
    if k >= s.size:
        return float(rel[-1])
    a, b = s[k - 1], s[k]
    w = 0.0 if b == a else (target - a) / (b - a)
    return float(rel[k - 1] + w * (rel[k] - rel[k - 1]))


def _pause_sigma(t_p: float, pause: float, ramp: float) -> Sigma:
    """Warp that brakes (raised cosine over ``ramp``), holds ``t_p`` for ``pause``, restarts."""
    t_a = t_p + 0.5 * ramp  # new time at which the hand stops
    down0 = t_a - ramp
    up0 = t_a + pause

    def sigma(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        out = np.empty_like(t)
        before = t < down0
        out[before] = t[before]
        down = (t >= down0) & (t < t_a)
        if ramp > 0:
            tau = t[down] - down0
            out[down] = down0 + 0.5 * tau + ramp / (2 * np.pi) * np.sin(np.pi * tau / ramp)
        hold = (t >= t_a) & (t < up0)
        out[hold] = t_p
        up = (t >= up0) & (t < up0 + ramp)
        if ramp > 0:
            tau = t[up] - up0
            out[up] = t_p + 0.5 * tau - ramp / (2 * np.pi) * np.sin(np.pi * tau / ramp)
        after = t >= up0 + ramp
        out[after] = t_p + 0.5 * ramp + (t[after] - up0 - ramp)
        return out

    return sigma


def insert_pause(
    positions: Any,
    timestamps: Any,
    duration: float,
    at: float = 0.5,
    *,
    ramp: float = 0.1,
    dt: float | None = None,
    interpolation: str = "cubic",
) -> tuple[Any, Any]:
    """Make the movement stand still for ``duration`` seconds at a fraction ``at`` of its path.

    Parameters
    ----------
    positions, timestamps
        See :func:`retime`.
    duration : float
        Length of the standstill (seconds, >= 0).
    at : float in [0, 1]
        Where to stop, as a fraction of the (chord) arc length.
    ramp : float
        Length of the braking and of the restarting phase (seconds): the speed factor falls
        from 1 to 0 and rises back along raised cosines, so the speed stays continuous
        (``ramp = 0``: abrupt stop). Shortened where the stop is closer than ``ramp / 2`` to an
        end. The new duration is ``T + duration + ramp``.
    dt, interpolation
        See :func:`retime`.
    """
    duration, at, ramp = float(duration), float(at), float(ramp)
    if not np.isfinite(duration) or duration < 0:
        raise ConfigError(f"pause duration must be >= 0 seconds, got {duration}")
    if not 0.0 <= at <= 1.0:
        raise ConfigError(f"pause position 'at' is a fraction of the path in [0, 1], got {at}")
    if not np.isfinite(ramp) or ramp < 0:
        raise ConfigError(f"pause ramp must be >= 0 seconds, got {ramp}")
    pos = np.asarray(_to_numpy(positions), dtype=np.float64)
    tim = np.asarray(_to_numpy(timestamps), dtype=np.float64)
    if pos.ndim == 1:
        pos = pos.reshape(-1, 1)
    _check_trajectory(pos, tim)
    rel = tim - tim[0]
    old = float(rel[-1])
    t_p = _time_at_fraction(pos, rel, at)
    ramp = min(ramp, 2.0 * t_p, 2.0 * (old - t_p))
    return retime(
        positions,
        timestamps,
        _pause_sigma(t_p, duration, ramp),
        old + duration + ramp,
        dt=dt,
        interpolation=interpolation,
    )


# --------------------------------------------------------------------------------------------
# random monotone warps
# --------------------------------------------------------------------------------------------


def _cumulative_integral(f: Callable[[np.ndarray], np.ndarray], u: np.ndarray) -> np.ndarray:
    """``int_0^u f`` for every entry of ``u`` by 48-point Gauss-Legendre (f smooth)."""
    u = np.asarray(u, dtype=np.float64)
    half = 0.5 * u[..., None]
    x = half * (_GL_NODES + 1.0)
    return (half * _GL_WEIGHTS * f(x)).sum(axis=-1)


def random_warp_map(
    strength: float, rng: np.random.Generator | int | None = None, *, n_terms: int = 4
) -> Sigma:
    """A random monotone map ``S`` of ``[0, 1]`` onto itself with ``S(0) = 0``, ``S(1) = 1``.

    ``S'(u)`` is proportional to ``exp(strength * g(u))`` with

    .. math::

        g(u) = \\frac{1}{c} \\sum_{j=1}^{J} \\frac{a_j \\cos(j \\pi u) + b_j \\sin(j \\pi u)}{j},
        \\quad a_j, b_j \\sim \\mathcal{N}(0, 1),\\ c^2 = \\sum_{j=1}^{J} j^{-2},

    a smooth random function with unit variance at every ``u``: ``strength`` is the standard
    deviation of the log speed factor; ``strength = 0`` gives the identity.

    Parameters
    ----------
    strength : float, >= 0
    rng : numpy Generator or int seed, optional
    n_terms : int
        ``J``, the number of Fourier terms (higher: faster speed changes).

    Returns
    -------
    callable
        ``S(u)`` on arrays of ``u`` in ``[0, 1]``.
    """
    strength = float(strength)
    if not np.isfinite(strength) or strength < 0:
        raise ConfigError(f"warp strength must be >= 0, got {strength}")
    if int(n_terms) < 1:
        raise ConfigError(f"n_terms must be >= 1, got {n_terms}")
    rng = np.random.default_rng(rng)
    j = np.arange(1, int(n_terms) + 1, dtype=np.float64)
    a = rng.standard_normal(j.size)
    b = rng.standard_normal(j.size)
    scale = strength / np.sqrt(np.sum(1.0 / j**2))

    def rate(x: np.ndarray) -> np.ndarray:
        arg = np.pi * x[..., None] * j
        g = ((a * np.cos(arg) + b * np.sin(arg)) / j).sum(axis=-1)
        return np.exp(scale * g)

    total = float(_cumulative_integral(rate, np.ones(1))[0])

    def warp_map(u: np.ndarray) -> np.ndarray:
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
        if strength == 0.0:
            return u.copy()
        return _cumulative_integral(rate, u) / total

    return warp_map


def random_warp(
    positions: Any,
    timestamps: Any,
    strength: float,
    rng: np.random.Generator | int | None = None,
    *,
    n_terms: int = 4,
    speed_range: tuple[float, float] | None = None,
    dt: float | None = None,
    interpolation: str = "cubic",
) -> tuple[Any, Any]:
    """Re-time by a random monotone warp (see :func:`random_warp_map`).

    ``sigma(t') = T * S(t' / T')`` with ``T' = T / c``: the overall speed factor ``c`` is 1, or
    drawn uniformly from ``speed_range`` (after the warp coefficients, from the same
    generator). See :func:`retime` for the other parameters and the returns.
    """
    rng = np.random.default_rng(rng)
    warp_map = random_warp_map(strength, rng, n_terms=n_terms)
    factor = 1.0
    if speed_range is not None:
        lo, hi = (float(v) for v in speed_range)
        if not (0 < lo <= hi and np.isfinite(hi)):
            raise ConfigError(
                f"speed_range must be (low, high) with 0 < low <= high, got {speed_range}"
            )
        factor = float(rng.uniform(lo, hi))
    tim = np.asarray(_to_numpy(timestamps), dtype=np.float64)
    old = float(tim[-1] - tim[0]) if tim.size else 0.0
    new_duration = old / factor if old > 0 else None

    def sigma(t: np.ndarray) -> np.ndarray:
        return old * warp_map(np.asarray(t, dtype=np.float64) / new_duration)

    return retime(positions, timestamps, sigma, new_duration, dt=dt, interpolation=interpolation)


# --------------------------------------------------------------------------------------------
# whole sets
# --------------------------------------------------------------------------------------------


#: Warps known to :func:`warp_set` by name.
def resample_shift(
    positions: Any,
    timestamps: Any,
    shift: float = 0.5,
    *,
    dt: float | None = None,
    interpolation: str = "cubic",
) -> tuple[Any, Any]:
    """The same timing, new samples: the interpolant of the warps, ``shift`` steps off the samples.

    ``sigma(t') = t' + shift * dt`` (clipped to the duration): no re-timing at all, but the samples
    are values of the same interpolant every warp evaluates, so they are smoothed the same way.
    On noisy recordings (Kinect skeletons) that interpolation low-passes the noise, which flatters
    any method on a warped test set; evaluating the unwarped test set after this resampling gives
    both test sets the same treatment (issue 12). See :func:`retime` for the other parameters.
    """
    shift = float(shift)
    if not np.isfinite(shift) or not 0.0 <= shift < 1.0:
        raise ConfigError(f"shift must be a fraction of a step in [0, 1), got {shift}")
    tim = np.asarray(_to_numpy(timestamps), dtype=np.float64)
    rel = tim - tim[0] if tim.size else tim
    old = float(rel[-1]) if tim.size else 0.0
    step = float(np.median(np.diff(rel))) if dt is None and tim.size > 1 else (dt or 0.0)
    return retime(
        positions,
        timestamps,
        lambda t: np.minimum(np.asarray(t, dtype=np.float64) + shift * step, old),
        old if old > 0 else None,
        dt=dt,
        interpolation=interpolation,
    )


WARPS: dict[str, Callable[..., tuple[Any, Any]]] = {
    "resample": resample_shift,
    "paper": paper_warp,
    "random": random_warp,
    "speed_up": speed_up,
    "pause": insert_pause,
}


def _trajectory_rng(seed: int | None, trajectory_id: str) -> np.random.Generator:
    """Generator of one trajectory: depends only on the seed and the trajectory id."""
    key = zlib.crc32(trajectory_id.encode("utf-8"))
    entropy = 0 if seed is None else int(seed)
    return np.random.default_rng(np.random.SeedSequence([entropy, key]))


def _json_safe(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple | list | np.ndarray):
        return [_json_safe(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    return value


def warp_set(
    ts: TrajectorySet,
    warp: str | Callable[..., tuple[Any, Any]],
    *,
    seed: int | None = 0,
    on_error: str = "raise",
    **params: Any,
) -> TrajectorySet:
    """Apply a time warp to every trajectory of a set.

    Parameters
    ----------
    ts : TrajectorySet
        Timestamps in seconds (the warps' parameters are in the set's time unit). A set without
        timestamps is warped from ``k * ts.dt`` (``k`` in samples when it has no ``dt``); the
        result has timestamps. Build such a set with ``dt=...`` when durations or speeds of the
        warped and unwarped sets are compared.
    warp : {"paper", "random", "speed_up", "pause"} or callable
        A name of :data:`WARPS` or a function ``(positions, timestamps, **params) ->
        (positions, timestamps)``.
    seed : int or None
        For ``"random"``: trajectory ``i`` uses a generator seeded by ``(seed, crc32(id_i))``,
        so its warp does not depend on the other trajectories of the set.
    on_error : {"raise", "skip"}
        Trajectories that cannot be warped (too short, NaN, non-increasing time): raise an
        :class:`~aldmp_torch.errors.InvalidTrajectoryError` listing all of them, or leave them
        out with a warning and list them in ``metadata["skipped"]``.
    **params
        Passed to the warp (``factor=2.0``, ``strength=0.5``, ``duration=0.3, at=0.5``, ...).

    Returns
    -------
    TrajectorySet
        Same ids, labels, groups, queries, coordinate names and name; positions and
        timestamps warped; ``metadata["warps"]`` gets ``{"kind": ..., "seed": ..., params}``
        appended.
    """
    check_on_error(on_error)
    if isinstance(warp, str):
        if warp not in WARPS:
            raise ConfigError(f"unknown warp {warp!r}; choose one of {sorted(WARPS)}")
        kind, fn = warp, WARPS[warp]
    elif callable(warp):
        kind, fn = getattr(warp, "__name__", "custom"), warp
    else:
        raise ConfigError(f"warp must be a name in {sorted(WARPS)} or a callable, got {warp!r}")

    new_pos: list[Any] = []
    new_tim: list[Any] = []
    keep: list[int] = []
    problems: list[TrajectoryProblem] = []
    # a set without timestamps is re-timed in samples (or in its step dt)
    for i, (p, t) in enumerate(zip(ts.positions, ts.sample_times(dt=1.0), strict=True)):
        tid = str(ts.ids[i])
        call_params = dict(params)
        if kind == "random" and fn is random_warp:
            call_params["rng"] = _trajectory_rng(seed, tid)
        try:
            wp, wt = fn(p, t, **call_params)
        except InvalidTrajectoryError as exc:
            for prob in exc.problems:
                problems.append(dataclasses.replace(prob, index=i, trajectory_id=tid))
            continue
        new_pos.append(np.asarray(wp, dtype=p.dtype))
        new_tim.append(np.asarray(wt, dtype=t.dtype))
        keep.append(i)

    metadata = dict(ts.metadata)
    record = {"kind": kind, "seed": seed if kind == "random" else None, **_json_safe(params)}
    metadata["warps"] = [*metadata.get("warps", []), record]
    if problems and on_error == "raise":
        raise InvalidTrajectoryError(problems)
    if problems:
        records = apply_policy(
            f"warp {kind!r} of {ts.name or 'trajectory set'}",
            problems,
            on_error,
            n_good=len(keep),
        )
        metadata["skipped"] = [*metadata.get("skipped", []), *records]
    base = ts.subset(np.asarray(keep, dtype=np.int64)) if problems else ts
    return base.replace(positions=new_pos, timestamps=new_tim, metadata=metadata)
