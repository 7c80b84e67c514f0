"""Checks of the samples of one trajectory, and the repair of gaps (lost tracking).

Pure numpy functions over one trajectory ``positions (T, d)``, ``timestamps (T,)`` (or None for
uniformly sampled data). They return :class:`~aldmp_torch.errors.TrajectoryProblem` records
worded by the problem table (:mod:`aldmp_torch.problems`) with ``index`` None; the loaders, the
container's :meth:`~aldmp_torch.datasets.TrajectorySet.validate` and the warps fill in where the
trajectory is (``dataclasses.replace``).
"""

from __future__ import annotations

import numpy as np

from aldmp_torch.errors import DataError, TrajectoryProblem
from aldmp_torch.problems import Problem

__all__ = ["find_sample_problems", "repair_gaps", "GAP_MODES", "runs", "span"]


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Start and stop (exclusive) of each run of True in a 1-D boolean mask."""
    if mask.size == 0 or not mask.any():
        return []
    padded = np.concatenate(([False], mask, [False])).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def span(a: int, b: int) -> str:
    return f"sample {a}" if b - a == 1 else f"samples {a}-{b - 1} ({b - a} samples)"


def find_sample_problems(
    positions: np.ndarray,
    timestamps: np.ndarray | None,
    *,
    min_samples: int = 2,
    check_finite: bool = True,
) -> list[TrajectoryProblem]:
    """Find what is wrong with the samples of one trajectory (the one validator of samples).

    Parameters
    ----------
    positions : array, shape (T, d)
    timestamps : array, shape (T,), or None
        None: uniformly sampled (no time to check).
    min_samples : int
        Fewer samples than this is a problem (a single sample has no path and no duration).
    check_finite : bool
        Report runs of non-finite positions (NaN/Inf).

    Returns
    -------
    problems : list of TrajectoryProblem
        Worded by the problem table (:mod:`aldmp_torch.problems`), ``index`` None (the caller
        places them); ``sample`` is the 0-based sample where the problem starts (None for the
        whole trajectory); one entry per run of consecutive bad samples, in sample order.
    """
    positions = np.asarray(positions)
    found: list[TrajectoryProblem] = []
    n = positions.shape[0]
    if n < min_samples:
        found.append(Problem.TOO_FEW_SAMPLES.at(None, n=n, min_samples=min_samples))
    if check_finite and positions.ndim == 2 and positions.shape[1] > 0:
        bad = ~np.isfinite(positions).all(axis=1)
    else:
        bad = np.zeros(n, dtype=bool)
    for a, b in runs(bad):
        found.append(Problem.NON_FINITE.at(None, sample=a, where=f"positions in {span(a, b)}"))
    if timestamps is not None:
        timestamps = np.asarray(timestamps)
        for a, b in runs(~np.isfinite(timestamps)):
            found.append(Problem.NON_FINITE.at(None, sample=a, where=f"timestamps in {span(a, b)}"))
        if n >= 2:
            with np.errstate(invalid="ignore"):
                step = np.diff(timestamps)
            for a, _ in runs(np.isfinite(step) & (step <= 0)):
                found.append(
                    Problem.NOT_INCREASING.at(
                        None,
                        sample=a + 1,
                        sample_before=a,
                        t_now=float(timestamps[a + 1]),
                        t_before=float(timestamps[a]),
                    )
                )
    found.sort(key=lambda p: -1 if p.sample is None else p.sample)
    return found


GAP_MODES = ("problem", "trim", "interpolate")


def repair_gaps(
    positions: np.ndarray,
    timestamps: np.ndarray,
    missing: np.ndarray,
    mode: str = "interpolate",
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, list[tuple[int, str]]]:
    """Handle missing samples (lost tracking, occluded markers) of one trajectory.

    Parameters
    ----------
    positions : array, shape (T, d)
    timestamps : array, shape (T,)
    missing : bool array, shape (T,)
        Samples whose positions are not valid.
    mode : {"problem", "trim", "interpolate"}
        ``"problem"``: every run of missing samples is a problem; ``"trim"``: leading and
        trailing runs are cut off, inner runs are problems; ``"interpolate"``: leading and
        trailing runs are cut off, inner runs are filled by linear interpolation in time.

    Returns
    -------
    positions : array, shape (T', d)
    timestamps : array, shape (T',)
    kept : int array, shape (T',)
        Original sample index of each returned sample.
    n_interpolated : int
        Number of filled samples.
    problems : list of (sample, reason)
        When there are problems, the trajectory is returned unchanged (nothing cut or filled),
        so that the sample indices refer to it.
    """
    if mode not in GAP_MODES:
        raise DataError(f"gap mode must be one of {GAP_MODES}, got {mode!r}")
    missing = np.asarray(missing, dtype=bool)
    n = missing.shape[0]
    gaps = runs(missing)
    problems: list[tuple[int, str]] = []
    if missing.all():
        return positions, timestamps, np.arange(n), 0, [(None, "no valid sample in the trajectory")]
    if mode == "problem":
        for a, b in gaps:
            problems.append((a, f"missing data (lost tracking) in {span(a, b)}"))
        return positions, timestamps, np.arange(n), 0, problems
    valid = np.flatnonzero(~missing)
    lo, hi = int(valid[0]), int(valid[-1]) + 1
    pos = positions[lo:hi].copy()
    tim = timestamps[lo:hi]
    inner = missing[lo:hi]
    n_filled = 0
    if inner.any():
        if mode == "trim":
            for a, b in runs(inner):
                problems.append(
                    (
                        a + lo,
                        f"missing data (lost tracking) in {span(a + lo, b + lo)} inside the "
                        "trajectory; pass the loader's interpolate option to fill such gaps",
                    )
                )
            return positions, timestamps, np.arange(n), 0, problems
        else:
            good = ~inner
            for j in range(pos.shape[1]):
                pos[inner, j] = np.interp(tim[inner], tim[good], pos[good, j])
            n_filled = int(inner.sum())
    return pos, tim, np.arange(lo, hi), n_filled, problems
