"""ROAG human reaching: 7 participants reaching to 49 goal positions.

One CSV file a participant (``pNN_h_complete_data.csv``) with shoulder, elbow and wrist
positions in mm (``h_Sh_*``, ``h_Elbow_*``, ``h_Wrist_*``), joint angles in degrees
(``h_Shoulder_Angle_{x,y,z}``, ``h_Elbow_Angle_x``, ...) and ``interval_label`` (1-49): consecutive
rows with one label are one reach. Only p01's file has goal columns (``goal_{x,y,z}``); for the
others the end of the wrist path is the reached goal (on p01 the two agree within 4.5 mm,
median 0.8 mm).

The files carry no timestamps and the publishers do not state the sampling rate. The default
``rate=100.0`` Hz is an assumption: it is a common motion-capture rate, and it gives reaches of
0.66-2.45 s (median 1.35 s) for wrist paths of 0.4-1.8 m (median 1.0 m) with a median peak
speed of 1.5 m/s, which is typical of human reaching. Pass another ``rate`` when the true one is
known; only the time axis scales.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence

import numpy as np

from aldmp_torch.datasets._paths import resolve_data_path
from aldmp_torch.datasets._report import Candidate, build_set
from aldmp_torch.datasets.trajectory_set import TrajectorySet
from aldmp_torch.errors import ConfigError, DatasetNotFoundError, TrajectoryProblem, check_on_error

__all__ = ["load_roag", "JOINT_COLUMNS", "WRIST_COLUMNS", "GOAL_COLUMNS", "FOLDER"]

FOLDER = "roag-reaching"
SOURCE = (
    "the ROAG human reaching data (pNN_h_complete_data.csv, one file a participant, "
    "published with the summer-school project on human reaching to 49 goals)"
)
#: Three shoulder angles and the elbow angle: the 4 DOF of the skill-learning arm.
JOINT_COLUMNS = (
    "h_Shoulder_Angle_x",
    "h_Shoulder_Angle_y",
    "h_Shoulder_Angle_z",
    "h_Elbow_Angle_x",
)
WRIST_COLUMNS = ("h_Wrist_x", "h_Wrist_y", "h_Wrist_z")
GOAL_COLUMNS = ("goal_x", "goal_y", "goal_z")
LABEL_COLUMN = "interval_label"
_NAME_RE = re.compile(r"^(p\d+)_h_complete_data\.csv$")


def load_roag(
    path: str | os.PathLike | None = None,
    *,
    space: str = "joints",
    radians: bool = True,
    meters: bool = True,
    rate: float = 100.0,
    participants: Sequence[str] | None = None,
    min_samples: int = 2,
    on_error: str = "raise",
) -> TrajectorySet:
    """Load the ROAG reaches, one trajectory per reach.

    Parameters
    ----------
    path : path-like, optional
        Folder with the participant files (or one file); ``None`` looks for
        ``roag-reaching`` under ``$ALDMP_DATA_DIR`` or ``<repo root>/../shared/data``.
    space : {"joints", "wrist"}
        ``"joints"``: the 3 shoulder angles and the elbow angle (4-D); ``"wrist"``: the wrist
        position (3-D).
    radians : bool
        Convert the angles from degrees to radians (``space="joints"``).
    meters : bool
        Convert positions (wrist path and query) from mm to m.
    rate : float
        Assumed sampling rate in Hz (not stated by the publishers; see module docstring).
    participants : sequence of str, optional
        Keep only these participants (``"p01"``, ...).
    on_error : {"raise", "skip"}

    Returns
    -------
    TrajectorySet
        Ids ``"p01_r01"``; labels the goal index (int 1-49, ``interval_label``); groups the
        participant (``"p01"``); queries the goal position (3-D, from the goal columns where
        the file has them, else the wrist end point; ``metadata["query_source"]`` says which);
        problem rows are CSV rows (header = row 1).
    """
    import pandas as pd

    check_on_error(on_error)
    if space not in ("joints", "wrist"):
        raise ConfigError(f"space must be 'joints' or 'wrist', got {space!r}")
    if not float(rate) > 0:
        raise ConfigError(f"rate must be positive, got {rate}")
    root = resolve_data_path(path, FOLDER, dataset="ROAG reaching", source=SOURCE)
    files = (
        [root] if root.is_file() else sorted(f for f in root.iterdir() if _NAME_RE.match(f.name))
    )
    if participants is not None:
        wanted = {str(p) for p in participants}
        files = [f for f in files if f.name.split("_")[0] in wanted]
    if not files:
        raise DatasetNotFoundError(
            f"ROAG reaching: no pNN_h_complete_data.csv files in {root}"
            + (f" for participants {sorted(participants)}" if participants is not None else "")
            + f". Get them from {SOURCE}."
        )
    columns = list(JOINT_COLUMNS if space == "joints" else WRIST_COLUMNS)
    angle_scale = np.pi / 180.0 if radians else 1.0
    length_scale = 1e-3 if meters else 1.0
    scale = angle_scale if space == "joints" else length_scale
    file_problems: list[TrajectoryProblem] = []
    candidates: list[Candidate] = []
    query_source: dict[str, str] = {}
    for f in files:
        participant = f.name.split("_")[0]
        try:
            df = pd.read_csv(f, float_precision="round_trip")  # exact numbers
        except Exception as exc:  # noqa: BLE001 - pandas raises many types for unreadable files
            file_problems.append(
                TrajectoryProblem(
                    None, f"cannot read file: {type(exc).__name__}: {exc}", source=str(f)
                )
            )
            continue
        needed = columns + list(WRIST_COLUMNS) + [LABEL_COLUMN]
        absent = [c for c in needed if c not in df.columns]
        if absent:
            file_problems.append(
                TrajectoryProblem(
                    None,
                    f"missing column(s) {absent}; the file has {list(df.columns)}",
                    source=str(f),
                    row=1,
                )
            )
            continue
        has_goal = all(c in df.columns for c in GOAL_COLUMNS)
        query_source[participant] = "goal columns" if has_goal else "wrist end point"
        values = df[columns].to_numpy(dtype=np.float64) * scale
        wrist = df[list(WRIST_COLUMNS)].to_numpy(dtype=np.float64) * length_scale
        goal = (
            df[list(GOAL_COLUMNS)].to_numpy(dtype=np.float64) * length_scale if has_goal else None
        )
        label = df[LABEL_COLUMN].to_numpy()
        bad_label = pd.isna(label)
        if bad_label.any():
            rows = (np.flatnonzero(bad_label)[:5] + 2).tolist()
            file_problems.append(
                TrajectoryProblem(
                    None, f"rows without {LABEL_COLUMN}: {rows}", source=str(f), row=rows[0]
                )
            )
        starts = np.flatnonzero(np.r_[True, label[1:] != label[:-1]])
        stops = np.r_[starts[1:], len(label)]
        seen: dict[int, int] = {}
        for a, b in zip(starts, stops, strict=True):
            if bad_label[a]:
                continue
            reach = int(label[a])
            seen[reach] = seen.get(reach, 0) + 1
            tid = f"{participant}_r{reach:02d}" + (f"_{seen[reach]}" if seen[reach] > 1 else "")
            problems: list[tuple[int | None, str]] = []
            if seen[reach] > 1:
                problems.append((None, f"interval_label {reach} appears again after other reaches"))
            if has_goal:
                g = goal[a:b]
                query = g[0]
                if not np.allclose(g, g[0], equal_nan=True):
                    problems.append(
                        (
                            int(np.flatnonzero(~np.all(g == g[0], axis=1))[0]),
                            "goal changes within the reach",
                        )
                    )
            else:
                query = wrist[b - 1]
            candidates.append(
                Candidate(
                    trajectory_id=tid,
                    positions=values[a:b],
                    timestamps=np.arange(b - a, dtype=np.float64) / float(rate),
                    label=reach,
                    group=participant,
                    query=query,
                    source=str(f),
                    rows=np.arange(a, b) + 2,
                    problems=problems,
                )
            )
    if space == "joints":
        coord_names = ["shoulder_x", "shoulder_y", "shoulder_z", "elbow"]
        units = "rad" if radians else "deg"
    else:
        coord_names = ["wrist_x", "wrist_y", "wrist_z"]
        units = "m" if meters else "mm"
    ts = build_set(
        "roag",
        candidates,
        file_problems,
        on_error,
        coord_names=coord_names,
        metadata={
            "source": str(root),
            "space": space,
            "columns": columns,
            "units": units,
            "query_units": "m" if meters else "mm",
            "query_names": ["goal_x", "goal_y", "goal_z"],
            "rate_hz": float(rate),
            "rate_assumed": True,
            "query_source": query_source,
        },
        min_samples=min_samples,
        has_labels=True,
        has_groups=True,
        has_queries=True,
    )
    return ts
