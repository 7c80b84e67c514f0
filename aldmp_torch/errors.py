"""The project's exceptions and the record of a bad trajectory.

Every error the library raises on purpose derives from :class:`ALDMPError`, so callers can catch
the whole family at once. Problems with individual trajectories are described by
:class:`TrajectoryProblem` records; batched functions either raise an
:class:`InvalidTrajectoryError` carrying all of them (``on_error="raise"``) or return them next to
the results of the good trajectories (``on_error="skip"``): the caller picks the policy.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import IntEnum

__all__ = [
    "ALDMPError",
    "TrajectoryProblem",
    "InvalidTrajectoryError",
    "DataError",
    "DatasetNotFoundError",
    "ConfigError",
    "ShapeError",
    "KinematicsError",
    "UnreachableTargetError",
    "ModelError",
    "check_on_error",
]


class ALDMPError(Exception):
    """Base class of every exception raised on purpose by ``aldmp_torch``."""


@dataclass(frozen=True)
class TrajectoryProblem:
    """What is wrong with one trajectory, precise enough to find it.

    Parameters
    ----------
    index : int or None
        Position of the trajectory in the batch or data set (0-based).
    reason : str
        Human-readable description of the problem and, where possible, what to do about it.
    sample : int or None
        0-based sample (time step) inside the trajectory where the problem starts.
    trajectory_id : str or None
        Stable id of the trajectory, when it has one (data sets, files).
    source : str or None
        File the trajectory came from.
    row : int or None
        Row in ``source`` (1-based, as a text editor counts lines; header is row 1 for CSV).
    code : Problem or None
        The problem's entry in the one table of :mod:`aldmp_torch.problems` (None for problems
        worded elsewhere, e.g. unreadable files). Build coded records with
        ``Problem.X.at(index, ...)``.
    """

    index: int | None
    reason: str
    sample: int | None = None
    trajectory_id: str | None = None
    source: str | None = None
    row: int | None = None
    code: IntEnum | None = None  # a Problem (problems.py builds on this module, not the reverse)

    def describe(self) -> str:
        """One line that names the trajectory, the place and the problem."""
        where = []
        if self.source is not None:
            where.append(f"file {self.source}")
        if self.row is not None:
            where.append(f"row {self.row}")
        if self.trajectory_id is not None:
            where.append(f"trajectory {self.trajectory_id!r}")
        if self.index is not None:
            where.append(f"index {self.index}")
        if self.sample is not None:
            where.append(f"sample {self.sample}")
        prefix = ", ".join(where) if where else "trajectory"
        return f"{prefix}: {self.reason}"

    def __str__(self) -> str:
        return self.describe()


class InvalidTrajectoryError(ALDMPError, ValueError):
    """One or more trajectories cannot be processed.

    Attributes
    ----------
    problems : list of TrajectoryProblem
        Every problem found, not only the first.
    """

    def __init__(self, problems: Iterable[TrajectoryProblem] | str, *, max_listed: int = 10):
        if isinstance(problems, str):
            problems = [TrajectoryProblem(index=None, reason=problems)]
        self.problems: list[TrajectoryProblem] = list(problems)
        n = len(self.problems)
        lines = [p.describe() for p in self.problems[:max_listed]]
        more = f"\n  ... and {n - max_listed} more" if n > max_listed else ""
        hint = (
            "\nPass on_error='skip' to process the good trajectories and get these reported "
            "instead."
            if n
            else ""
        )
        super().__init__(
            f"{n} invalid trajector{'y' if n == 1 else 'ies'}:\n  "
            + "\n  ".join(lines)
            + more
            + hint
        )


class DataError(ALDMPError, ValueError):
    """A data file or data set cannot be read as expected (names file, trajectory and row)."""

    def __init__(self, message: str, problems: Sequence[TrajectoryProblem] = ()):
        self.problems = list(problems)
        super().__init__(message)


class DatasetNotFoundError(DataError, FileNotFoundError):
    """A data set is not where it was looked for; the message says where to get it."""


class ConfigError(ALDMPError, ValueError):
    """A configuration value is invalid; the message names the key and the allowed values."""


class ShapeError(ALDMPError, ValueError):
    """An array does not have the shape the function documents (e.g. ``(B, K, d)``)."""


class KinematicsError(ALDMPError):
    """Forward or inverse kinematics failed."""


class UnreachableTargetError(KinematicsError, ValueError):
    """An inverse-kinematics target lies outside the workspace of the robot."""


class ModelError(ALDMPError):
    """A saved or exported model cannot be used with the given data (or was tampered with)."""


def check_on_error(on_error: str) -> str:
    """Validate an ``on_error`` policy argument (``"raise"`` or ``"skip"``)."""
    if on_error not in ("raise", "skip"):
        raise ConfigError(f"on_error must be 'raise' or 'skip', got {on_error!r}")
    return on_error
