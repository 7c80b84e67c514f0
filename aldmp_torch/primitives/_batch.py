"""Internal helpers shared by the fits: batch preparation, validation, compaction, resampling.

Everything here works on the project's one shape contract: ``positions (B, K, d)``,
``timestamps (B, K)``, ``lengths (B,)``; samples ``k >= lengths[b]`` are padding.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..errors import ConfigError, InvalidTrajectoryError, ShapeError, TrajectoryProblem
from ..problems import Problem

_TINY = 1e-30


@dataclass
class Batch:
    """A validated, padded batch; bad trajectories are replaced by a harmless straight line."""

    positions: Tensor  # (B, K, d)
    timestamps: Tensor  # (B, K)
    lengths: Tensor  # (B,) long
    valid: Tensor  # (B,) bool
    problems: list[TrajectoryProblem]

    @property
    def mask(self) -> Tensor:
        k = torch.arange(self.positions.shape[1], device=self.positions.device)
        return k.unsqueeze(0) < self.lengths.unsqueeze(1)


def _gather_last(values: Tensor, lengths: Tensor) -> Tensor:
    """``values[b, lengths[b] - 1]`` for values of shape (B, K, ...)."""
    idx = (lengths - 1).clamp_min(0)
    shape = (values.shape[0], 1) + values.shape[2:]
    idx = idx.view(-1, *([1] * (values.dim() - 1))).expand(shape)
    return values.gather(1, idx).squeeze(1)


def gather_time(values: Tensor, index: Tensor) -> Tensor:
    """``out[b, j] = values[b, index[b, j]]`` for values (B, K) or (B, K, d), index (B, J)."""
    if values.dim() == 2:
        return values.gather(1, index)
    return values.gather(1, index.unsqueeze(-1).expand(-1, -1, values.shape[-1]))


def coerce_inputs(
    positions, timestamps=None, lengths=None, *, dt: float = 1.0, relative_time: bool = False
):
    """Convert the inputs of a fit to tensors and check their shapes (no per-trajectory checks).

    Parameters
    ----------
    relative_time : bool
        Subtract each trajectory's first timestamp in the precision the timestamps were given in
        (float64 for integers) before they are cast to the dtype of the positions, so that
        absolute clock times (epoch seconds, a time offset of 1e5 s) do not lose their
        differences to float32 rounding. Fits whose results depend only on time differences
        (AL-DMP, DMP) ask for it.

    Returns
    -------
    positions : Tensor, shape (B, K, d), floating
    timestamps : Tensor, shape (B, K), or None when absent (uniform with step ``dt``)
    lengths : Tensor of int64, shape (B,)
    """
    if not torch.is_tensor(positions):
        positions = torch.as_tensor(positions)
    if positions.is_complex():
        raise ShapeError(
            f"positions must be real numbers, got {positions.dtype}; a trajectory is a sequence "
            "of real coordinates: pass the real part (or real and imaginary parts as separate "
            "dimensions) explicitly"
        )
    if not positions.is_floating_point():
        positions = positions.to(torch.get_default_dtype())
    if positions.dim() != 3:
        raise ShapeError(
            f"positions must have shape (B, K, d), got {tuple(positions.shape)}; "
            "use positions[None] for a single trajectory"
        )
    b, k, d = positions.shape
    dtype, device = positions.dtype, positions.device
    if lengths is None:
        lengths_t = torch.full((b,), k, dtype=torch.long, device=device)
    else:
        lengths_t = torch.as_tensor(lengths, device=device).to(torch.long).reshape(-1)
        if lengths_t.shape[0] != b:
            raise ShapeError(f"lengths must have shape ({b},), got {tuple(lengths_t.shape)}")
        if (lengths_t > k).any() or (lengths_t < 0).any():
            raise ShapeError(f"lengths must lie in [0, {k}], got {lengths_t.tolist()[:10]}...")
    t = None
    if timestamps is None:
        if not dt > 0:
            raise ConfigError(f"dt must be positive, got {dt}")
    else:
        t = torch.as_tensor(timestamps, device=device)
        if t.is_complex():
            raise ShapeError(f"timestamps must be real numbers, got {t.dtype}")
        if t.shape != (b, k):
            raise ShapeError(f"timestamps must have shape ({b}, {k}), got {tuple(t.shape)}")
        if relative_time and (t.dtype == dtype or not _start_at_zero(t)):
            t = relative_timestamps(t)
        t = t.to(dtype)  # a copy: relative times, or times that start at +0 cast to dtype
    return positions, t, lengths_t


def _start_at_zero(t: Tensor) -> bool:
    """Every trajectory's first timestamp is +0.0 (floating, no gradient): ``t - t[:, :1]`` is
    then ``t`` itself to the bit (``x - (+0.0) == x``, -0.0 included), so the subtraction, a
    pass over (B, K) and a (B, K) temporary, can be left out (-0.0 is not +0: ``-0.0 - -0.0``
    is +0.0)."""
    if not t.is_floating_point() or t.requires_grad or t.dim() != 2 or t.shape[1] == 0:
        return False
    first = t[:, 0]
    return bool(((first == 0) & ~torch.signbit(first)).all())


def relative_timestamps(t: Tensor) -> Tensor:
    """``t - t[:, 0]`` in the precision of ``t`` (float64 for integer timestamps).

    A non-finite first timestamp is left for the finiteness check to report (it is not
    subtracted, so the other samples keep their values).
    """
    if not t.is_floating_point():
        t = t.to(torch.float64)
    if t.shape[1] == 0:
        return t
    t0 = t[:, :1]
    t0 = torch.where(torch.isfinite(t0), t0, torch.zeros_like(t0))
    return t - t0


def validation_codes(
    positions: Tensor, t: Tensor, lengths: Tensor, min_samples: int, check_time: bool = True
) -> tuple[Tensor, Tensor, Tensor]:
    """The checks of every fit's input, branch-free (the eager fits and the feature graph).

    In this order: fewer than ``min_samples`` samples (:attr:`~Problem.TOO_FEW_SAMPLES`),
    non-finite positions (or timestamps, with ``check_time``) among the valid samples
    (:attr:`~Problem.NON_FINITE`), timestamps that do not increase strictly
    (:attr:`~Problem.NOT_INCREASING`; only with ``check_time``: generated timestamps increase
    by construction).

    Parameters
    ----------
    positions : Tensor, shape (B, K, d)
    t : Tensor, shape (B, K)
    lengths : Tensor, shape (B,)

    Returns
    -------
    codes : Tensor of int64, shape (B,)
        0 or the first problem's code.
    nonfinite : Tensor of bool, shape (B, K)
        The valid samples that are not finite.
    non_increasing : Tensor of bool, shape (B, K-1)
        The steps ``t[k] -> t[k+1]`` that do not increase, of trajectories with no earlier
        problem.
    """
    k = positions.shape[1]
    mask = torch.arange(k, device=positions.device).unsqueeze(0) < lengths.unsqueeze(1)
    few = lengths < min_samples
    codes = torch.where(few, int(Problem.TOO_FEW_SAMPLES), torch.zeros_like(lengths))
    eager = not (torch.jit.is_tracing() or torch.compiler.is_compiling())
    if eager and _all_finite(positions) and (not check_time or _all_finite(t)):
        # The common case, found by one min/max pass: nothing is non-finite, padding included.
        nonfinite = torch.zeros_like(mask)
    else:
        # x - x is 0 exactly where x is finite (NaN at NaN and +-inf): isfinite of the same
        # result in two passes over (B, K, d) instead of four.
        finite = ((positions - positions) == 0).all(-1)
        if check_time:
            finite = finite & torch.isfinite(t)
        nonfinite = ~finite & mask
        codes = torch.where(nonfinite.any(1) & ~few, int(Problem.NON_FINITE), codes)
    if eager and not check_time:  # generated timestamps increase by construction
        return codes, nonfinite, torch.zeros_like(mask[:, 1:])
    steps = torch.nan_to_num(t[:, 1:] - t[:, :-1], nan=1.0)
    non_increasing = (steps <= 0) & mask[:, 1:] & (codes == 0).unsqueeze(1)
    if not check_time:
        non_increasing = torch.zeros_like(non_increasing)
    codes = torch.where(non_increasing.any(1), int(Problem.NOT_INCREASING), codes)
    return codes, nonfinite, non_increasing


def _all_finite(x: Tensor) -> bool:
    """Whether every element of floating ``x`` is finite: its minimum and maximum are (NaN
    propagates through both, +-inf reaches one of them); about ten times faster than
    ``isfinite(x).all()`` on CPUs."""
    if x.numel() == 0 or not x.is_floating_point():
        return True  # nothing, or integers: no value is non-finite
    lo, hi = torch.aminmax(x.detach())
    return bool(torch.isfinite(lo) & torch.isfinite(hi))


def neutralise(pos: Tensor, t: Tensor, lengths: Tensor, bad: Tensor):
    """Replace the trajectories flagged ``bad`` by a unit straight line over all K samples
    (uniform timestamps), so that the batched math stays finite for everyone; branch-free."""
    b, k, d = pos.shape
    ramp = torch.arange(k, device=pos.device).to(pos.dtype)
    line = ramp / ramp.amax(dim=0).clamp_min(1.0)  # linspace(0, 1, K) with K from the input
    dummy = line.view(1, -1, 1) + torch.arange(d, dtype=pos.dtype, device=pos.device).view(1, 1, -1)
    pos = torch.where(bad.view(-1, 1, 1), dummy.expand_as(pos), pos)
    uniform_t = torch.arange(k, device=t.device).to(t.dtype).expand_as(t)
    t = torch.where(bad.view(-1, 1), uniform_t, t)
    lengths = torch.where(bad, torch.zeros_like(lengths) + k, lengths)
    return pos, t, lengths


def fill_padding(pos: Tensor, t: Tensor, lengths: Tensor) -> tuple[Tensor, Tensor]:
    """Padding filled with the last valid sample (positions) and unit time steps after the last
    valid timestamp (so that timestamps increase over the whole padded length); branch-free."""
    k = pos.shape[1]
    ar = torch.arange(k, device=pos.device).unsqueeze(0)
    mask = ar < lengths.unsqueeze(1)
    last = _gather_last(pos, lengths)
    pos = torch.where(mask.unsqueeze(-1), pos, last.unsqueeze(1))
    t_last = _gather_last(t, lengths)
    steps = (ar - lengths.unsqueeze(1) + 1).to(t.dtype)
    return pos, torch.where(mask, t, t_last.unsqueeze(1) + steps)


def prepare_batch(
    positions,
    timestamps=None,
    lengths=None,
    *,
    dt: float = 1.0,
    min_samples: int = 3,
    relative_time: bool = False,
) -> Batch:
    """Convert, check and sanitise a batch (padding filled, bad trajectories neutralised).

    Checks each trajectory for: too few samples, non-finite positions or timestamps, and
    non-increasing timestamps. Problems are collected, not raised; their trajectories are replaced
    by a straight line so that downstream batched math stays finite for everyone.
    ``relative_time``: see :func:`coerce_inputs` (the returned timestamps then start at 0).
    """
    raw_t = timestamps
    if timestamps is not None and relative_time and not torch.is_tensor(raw_t):
        raw_t = torch.as_tensor(raw_t)
    positions, t, lengths_t = coerce_inputs(
        positions, timestamps, lengths, dt=dt, relative_time=relative_time
    )
    b, k, d = positions.shape
    dtype, device = positions.dtype, positions.device
    if t is None:
        t = (torch.arange(k, dtype=dtype, device=device) * dt).expand(b, k)
    if k < max(min_samples, 2):
        # Every trajectory is too short; pad the time axis so the batched math still runs on the
        # neutralised placeholders (their results are NaN).
        pad = max(min_samples, 2) - k
        positions = (
            torch.cat([positions, positions[:, -1:].expand(b, pad, d)], 1)
            if k
            else (torch.zeros(b, pad, d, dtype=dtype, device=device))
        )
        t = torch.cat(
            [
                t,
                (t[:, -1:] if k else t.new_zeros(b, 1))
                + 1
                + torch.arange(pad, dtype=dtype, device=device),
            ],
            1,
        )
        k = positions.shape[1]
    codes, nonfinite, non_increasing = validation_codes(
        positions, t, lengths_t, min_samples, check_time=timestamps is not None
    )
    problems: list[TrajectoryProblem] = []
    bad = codes > 0
    if bool(bad.any()):
        first_nonfinite = nonfinite.to(torch.int8).argmax(1)
        first_step = non_increasing.to(torch.int8).argmax(1)
        for i in torch.nonzero(bad).flatten().tolist():
            code = int(codes[i])
            if code == Problem.TOO_FEW_SAMPLES:
                n_i = int(lengths_t[i])
                problems.append(Problem.TOO_FEW_SAMPLES.at(i, n=n_i, min_samples=min_samples))
            elif code == Problem.NON_FINITE:
                problems.append(Problem.NON_FINITE.at(i, sample=int(first_nonfinite[i])))
            else:  # the first step that does not increase
                j = int(first_step[i]) + 1
                problems.append(_non_increasing_problem(raw_t, t, i, j, relative_time))
        positions, t, lengths_t = neutralise(positions, t, lengths_t, bad)
    pos = positions
    if (lengths_t < k).any():
        pos, t = fill_padding(pos, t, lengths_t)
    problems.sort(key=lambda p: p.index)
    return Batch(pos, t, lengths_t, ~bad, problems)


def _non_increasing_problem(raw_t, t: Tensor, i: int, j: int, relative: bool):
    """``t[i, j] <= t[i, j - 1]``, with the values as given and, where the rounding of a dtype
    collapsed distinct times, what happened and what to do."""
    given = raw_t[i] if relative and torch.is_tensor(raw_t) else t[i]
    a, b = float(given[j]), float(given[j - 1])
    fields = dict(sample=j, sample_before=j - 1, t_now=a, t_before=b)
    if a < b:
        return Problem.NOT_INCREASING.at(i, **fields)
    if relative and given.is_floating_point() and given.dtype != t.dtype and a != b:
        # distinct as given, equal once made relative and cast to the positions' dtype
        return Problem.TIME_RESOLUTION.at(i, dtype=t.dtype, **fields)
    tdt = given.dtype if given.is_floating_point() else t.dtype
    ulp = torch.finfo(tdt).eps * abs(a)
    if tdt != torch.float64 and ulp >= 1e-4:
        return Problem.TIME_RESOLUTION.at(i, dtype=tdt, magnitude=abs(a), ulp=ulp, **fields)
    return Problem.NOT_INCREASING.at(i, **fields)


def cast_results(
    valid: Tensor, problems: list[TrajectoryProblem], dtype: torch.dtype, tensors: dict
) -> tuple[dict, Tensor, list[TrajectoryProblem]]:
    """Cast the results of a fit done in a wider dtype back to ``dtype``, row by row.

    A valid row with a value ``dtype`` cannot represent (it overflows to Inf or is NaN) becomes
    invalid with a problem that says so; its values are NaN. Rows of invalid trajectories are
    NaN already.

    Parameters
    ----------
    valid : Tensor, shape (B,) bool
    tensors : dict of name -> Tensor, each with the batch first (floating ones are cast)
    """
    out = {k: (v.to(dtype) if v.is_floating_point() else v) for k, v in tensors.items()}
    over = torch.zeros_like(valid)
    for v in out.values():
        if v.is_floating_point():
            over = over | ~torch.isfinite(v.reshape(v.shape[0], -1)).all(1)
    over = over & valid
    if not over.any():
        return out, valid, problems
    rows = torch.nonzero(over).flatten().tolist()
    new = []
    for i in rows:
        names = [
            k
            for k, v in tensors.items()
            if v.is_floating_point() and not torch.isfinite(out[k][i]).all()
        ]
        peak = max(float(tensors[k][i].abs().nan_to_num(0.0).amax()) for k in names)
        new.append(Problem.OUT_OF_RANGE.at(i, names=", ".join(names), peak=peak, dtype=dtype))
    valid = valid & ~over
    shape = {k: (-1,) + (1,) * (v.dim() - 1) for k, v in out.items()}
    out = {
        k: torch.where(valid.view(shape[k]), v, torch.full_like(v, float("nan")))
        if v.is_floating_point()
        else v
        for k, v in out.items()
    }
    return out, valid, sorted(problems + new, key=lambda p: p.index)


def mark_bad(batch: Batch, bad: Tensor, problems: list[TrajectoryProblem]) -> Batch:
    """Add problems found after preparation and neutralise those trajectories."""
    if not bad.any():
        return batch
    pos, t, lengths = neutralise(batch.positions, batch.timestamps, batch.lengths, bad)
    allp = sorted(batch.problems + problems, key=lambda p: p.index)
    return Batch(pos, t, lengths, batch.valid & ~bad, allp)


def raise_or_keep(problems: list[TrajectoryProblem], on_error: str) -> None:
    if on_error not in ("raise", "skip"):
        raise ConfigError(f"on_error must be 'raise' or 'skip', got {on_error!r}")
    if problems and on_error == "raise":
        raise InvalidTrajectoryError(problems)


def chord_arc_length(positions: Tensor, lengths: Tensor) -> tuple[Tensor, Tensor]:
    """Cumulative chord length ``s`` (B, K) and total length ``L`` (B,) (padding: plateau at L)."""
    b, k, _ = positions.shape
    chords = torch.linalg.vector_norm(positions[:, 1:] - positions[:, :-1], dim=-1)
    valid_pair = torch.arange(1, k, device=positions.device).unsqueeze(0) < lengths.unsqueeze(1)
    chords = torch.where(valid_pair, chords, torch.zeros_like(chords))
    s = torch.cat([torch.zeros_like(chords[:, :1]), torch.cumsum(chords, dim=1)], dim=1)
    return s, _gather_last(s, lengths)


def hermite_resample(
    values: Tensor, param: Tensor, lengths: Tensor, targets: Tensor, tangents: Tensor | None = None
) -> tuple[Tensor, Tensor, Tensor]:
    """Evaluate the C1 cubic Hermite interpolant of ``values(param)`` and its two derivatives.

    Parameters
    ----------
    values : Tensor, shape (B, K, d)
    param : Tensor, shape (B, K)
        Strictly increasing on each valid prefix; padding must not decrease (plateau).
    lengths : Tensor, shape (B,), all >= 2
    targets : Tensor, shape (B, J)
        Parameter values to evaluate at, inside ``[param[b, 0], param[b, lengths[b] - 1]]``.
    tangents : Tensor, shape (B, K, d), optional
        Derivatives at the samples (default: Bessel tangents, the derivative of the parabola
        through each sample and its two neighbours).

    Returns
    -------
    y, dy, d2y : Tensor, each (B, J, d)
    """
    if tangents is None:
        from ._spline import bessel_tangents

        vt = values.transpose(1, 2)
        h = (param[:, 1:] - param[:, :-1]).clamp_min(_TINY)
        tangents = bessel_tangents(vt[:, :, 1:] - vt[:, :, :-1], h, lengths).transpose(1, 2)
    idx = torch.searchsorted(param.contiguous(), targets.contiguous(), right=True) - 1
    hi = (lengths - 2).clamp_min(0).unsqueeze(1)
    idx = torch.minimum(idx.clamp_min(0), hi)
    p0, p1 = gather_time(param, idx), gather_time(param, idx + 1)
    hseg = (p1 - p0).clamp_min(_TINY)
    tau = ((targets - p0) / hseg).clamp(0.0, 1.0).unsqueeze(-1)
    hs = hseg.unsqueeze(-1)
    y0, y1 = gather_time(values, idx), gather_time(values, idx + 1)
    m0, m1 = gather_time(tangents, idx) * hs, gather_time(tangents, idx + 1) * hs
    t2, t3 = tau * tau, tau * tau * tau
    y = (
        (2 * t3 - 3 * t2 + 1) * y0
        + (t3 - 2 * t2 + tau) * m0
        + (-2 * t3 + 3 * t2) * y1
        + (t3 - t2) * m1
    )
    dy = (
        (6 * t2 - 6 * tau) * (y0 - y1) + (3 * t2 - 4 * tau + 1) * m0 + (3 * t2 - 2 * tau) * m1
    ) / hs
    d2y = ((12 * tau - 6) * (y0 - y1) + (6 * tau - 4) * m0 + (6 * tau - 2) * m1) / (hs * hs)
    return y, dy, d2y
