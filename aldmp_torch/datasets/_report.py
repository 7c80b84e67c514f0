"""Applying the caller's ``on_error`` policy to what a loader found.

Loaders collect :class:`~aldmp_torch.errors.TrajectoryProblem` records for bad files and bad
trajectories, then call :func:`apply_policy`: with ``on_error="raise"`` a
:class:`~aldmp_torch.errors.DataError` lists every problem; with ``"skip"`` one warning
summarises what was left out, and the records themselves go into ``metadata["skipped"]`` (they
stay objects in memory; only the Parquet writer turns them into JSON and its reader back).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from aldmp_torch.datasets._samples import find_sample_problems
from aldmp_torch.errors import DataError, TrajectoryProblem, check_on_error

if TYPE_CHECKING:  # torch, imported where a set is built (a streaming reader needs none)
    from aldmp_torch.datasets.trajectory_set import TrajectorySet

__all__ = [
    "SkippedTrajectoriesWarning",
    "Candidate",
    "apply_policy",
    "build_set",
    "raise_problems",
]


class SkippedTrajectoriesWarning(UserWarning):
    """A loader left out bad trajectories or files (``on_error="skip"``)."""


def _listing(problems: Sequence[TrajectoryProblem], max_listed: int) -> str:
    lines = [p.describe() for p in problems[:max_listed]]
    more = len(problems) - max_listed
    tail = f"\n  ... and {more} more" if more > 0 else ""
    return "\n  " + "\n  ".join(lines) + tail


def raise_problems(
    dataset: str, problems: Sequence[TrajectoryProblem], *, max_listed: int = 20, hint: str = ""
) -> None:
    """Raise a :class:`DataError` listing ``problems`` (no-op when empty)."""
    if not problems:
        return
    n = len(problems)
    raise DataError(
        f"{dataset}: {n} problem{'s' if n != 1 else ''} in the input:"
        + _listing(problems, max_listed)
        + (f"\n{hint}" if hint else ""),
        problems,
    )


def apply_policy(
    dataset: str,
    problems: Sequence[TrajectoryProblem],
    on_error: str,
    *,
    n_good: int,
    max_listed: int = 10,
    stacklevel: int = 3,
) -> list[TrajectoryProblem]:
    """Raise or warn about ``problems``; return them for ``metadata["skipped"]``.

    Parameters
    ----------
    dataset : str
        Name used in messages.
    problems : sequence of TrajectoryProblem
        Everything that was wrong (files and trajectories).
    on_error : {"raise", "skip"}
    n_good : int
        Number of trajectories that will load. With ``"skip"`` and nothing good left, a
        :class:`DataError` is raised anyway: an empty data set is never what the caller wants.
    stacklevel : int
        Of the warning: 3 names the caller of the function that calls this one.

    Returns
    -------
    problems : list of TrajectoryProblem
        The problems (empty when there were none), for ``metadata["skipped"]``.
    """
    check_on_error(on_error)
    problems = list(problems)
    if not problems:
        return []
    if on_error == "raise":
        raise_problems(
            dataset,
            problems,
            hint="Fix the input, or pass on_error='skip' to load the good trajectories "
            "(the skipped ones are then listed in ts.metadata['skipped']).",
        )
    if n_good == 0:
        raise DataError(
            f"{dataset}: nothing left to load, every trajectory or file has a problem:"
            + _listing(problems, max_listed),
            problems,
        )
    n = len(problems)
    warnings.warn(
        f"{dataset}: skipped {n} bad item{'s' if n != 1 else ''} (loaded {n_good} "
        f"trajector{'y' if n_good == 1 else 'ies'}); see metadata['skipped']:"
        + _listing(problems, max_listed),
        SkippedTrajectoriesWarning,
        stacklevel=stacklevel,
    )
    return problems


@dataclass
class Candidate:
    """One trajectory as a loader read it, before the checks.

    ``rows[k]`` is the row (or line) of ``source`` holding sample ``k`` (None when the format has
    no rows); ``timestamps`` is None for uniformly sampled data; ``problems`` are problems the
    loader already found, as :class:`TrajectoryProblem` records (index and place filled in
    here) or ``(sample, reason)`` pairs (e.g. from :func:`repair_gaps`); sample indices refer
    to the returned positions unless ``rows`` says otherwise.
    ``check_finite=False`` skips the NaN/Inf check of the positions (when the loader has
    already reported those samples with a more precise reason).
    """

    trajectory_id: str
    positions: np.ndarray
    timestamps: np.ndarray | None
    label: Any = None
    group: Any = None
    query: np.ndarray | None = None
    source: str | None = None
    rows: np.ndarray | None = None
    problems: list[TrajectoryProblem | tuple[int | None, str]] = field(default_factory=list)
    check_finite: bool = True


def build_set(
    dataset: str,
    candidates: Sequence[Candidate],
    file_problems: Sequence[TrajectoryProblem],
    on_error: str,
    *,
    coord_names: Sequence[str],
    metadata: dict | None = None,
    name: str | None = None,
    min_samples: int = 2,
    has_labels: bool | None = None,
    has_groups: bool | None = None,
    has_queries: bool | None = None,
    dt: float | None = None,
) -> TrajectorySet:
    """Check every candidate, apply the ``on_error`` policy and build the :class:`TrajectorySet`.

    Each candidate's samples are checked with :func:`find_sample_problems`; problems name the
    file, the row of the first bad sample, the trajectory id, its index among the candidates
    and the sample. Bad candidates are left out with ``on_error="skip"`` (listed in
    ``metadata["skipped"]``); ``"raise"`` raises a :class:`DataError` listing all problems.
    The candidates have timestamps, or none has (uniform sampling, step ``dt`` if known).
    """
    check_on_error(on_error)
    if not candidates and not file_problems:
        raise DataError(f"{dataset}: found no trajectories to load (empty input)")
    problems = list(file_problems)
    good: list[Candidate] = []
    for index, c in enumerate(candidates):
        found = [
            p if isinstance(p, TrajectoryProblem) else TrajectoryProblem(None, p[1], p[0])
            for p in c.problems
        ]
        found += find_sample_problems(
            c.positions, c.timestamps, min_samples=min_samples, check_finite=c.check_finite
        )
        for p in found:
            row = p.row
            if row is None and c.rows is not None and len(c.rows):
                k = 0 if p.sample is None else min(p.sample, len(c.rows) - 1)
                row = int(c.rows[k])
            problems.append(
                dataclasses.replace(
                    p,
                    index=index,
                    trajectory_id=c.trajectory_id,
                    source=c.source if p.source is None else p.source,
                    row=row,
                )
            )
        if not found:
            good.append(c)
    # the warning names the caller of the loader (caller -> loader -> build_set -> apply_policy)
    skipped = apply_policy(dataset, problems, on_error, n_good=len(good), stacklevel=4)
    if has_labels is None:
        has_labels = any(c.label is not None for c in candidates)
    if has_groups is None:
        has_groups = any(c.group is not None for c in candidates)
    if has_queries is None:
        has_queries = any(c.query is not None for c in candidates)
    meta = dict(metadata or {})
    meta["skipped"] = skipped
    timed = {c.timestamps is not None for c in candidates}
    if len(timed) > 1:
        raise DataError(f"{dataset}: some trajectories have timestamps and others not")
    from aldmp_torch.datasets.trajectory_set import TrajectorySet

    return TrajectorySet(
        positions=[c.positions for c in good],
        timestamps=[c.timestamps for c in good] if timed != {False} else None,
        labels=[c.label for c in good] if has_labels else None,
        groups=[c.group for c in good] if has_groups else None,
        queries=np.stack([np.asarray(c.query, dtype=np.float64) for c in good])
        if has_queries
        else None,
        ids=[c.trajectory_id for c in good],
        coord_names=coord_names,
        metadata=meta,
        name=dataset if name is None else name,
        dt=dt if timed == {False} else None,
    )
