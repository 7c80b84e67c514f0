"""Franka Panda co-manipulation: one 2-D symbol traced six times with speed changes and pauses.

``symbol_data.mat`` holds a struct array ``symbol_data`` of 6 recordings with fields ``pos``,
``vel`` and ``F`` (3 x T each, m, m/s, N), sampled at 1 kHz. All six follow one path from one
start to one end but last 5.5-17.7 s and stand still for long stretches: a hard case for
arc-length parametrization. The loader keeps the pauses (the primitives segment them) and
reports how much of each recording is paused.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from aldmp_torch.datasets._paths import resolve_data_path
from aldmp_torch.datasets._report import Candidate, build_set
from aldmp_torch.datasets.kuka import read_mat
from aldmp_torch.datasets.trajectory_set import TrajectorySet
from aldmp_torch.errors import ConfigError, DatasetNotFoundError, TrajectoryProblem, check_on_error

__all__ = ["load_panda", "pause_fraction", "RATE_HZ", "FOLDER"]

FOLDER = "panda-comanip"
SOURCE = "the Panda co-manipulation symbol recordings (symbol_data.mat, MIT licence)"
FILE = "symbol_data.mat"
RATE_HZ = 1000.0
_AXES = ("x", "y", "z")


def pause_fraction(positions: np.ndarray, timestamps: np.ndarray, threshold: float = 0.1) -> float:
    """Fraction of the time steps during which the trajectory stands (nearly) still.

    A step ``k -> k+1`` is a pause when its speed ``|p[k+1] - p[k]| / (t[k+1] - t[k])`` is below
    ``threshold`` times the mean speed ``L / (t[-1] - t[0])`` (``L`` the path length).

    Parameters
    ----------
    positions : array, shape (T, d)
    timestamps : array, shape (T,)
    threshold : float
        Relative speed under which a step counts as a pause.
    """
    step = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    dt = np.diff(timestamps)
    if step.size == 0 or timestamps[-1] <= timestamps[0]:
        return 0.0
    mean_speed = step.sum() / (timestamps[-1] - timestamps[0])
    if mean_speed == 0:
        return 1.0
    return float(np.mean(step / dt < threshold * mean_speed))


def load_panda(
    path: str | os.PathLike | None = None,
    *,
    downsample: int = 10,
    coords: Sequence[str] = _AXES,
    pause_threshold: float = 0.1,
    min_samples: int = 2,
    on_error: str = "raise",
) -> TrajectorySet:
    """Load the six Panda recordings of one symbol.

    Parameters
    ----------
    path : path-like, optional
        Folder with ``symbol_data.mat`` (or the file); ``None`` looks for ``panda-comanip``
        under ``$ALDMP_DATA_DIR`` or ``<repo root>/../shared/data``.
    downsample : int
        Keep every ``downsample``-th sample (default 10: 1 kHz -> 100 Hz). The positions are
        smooth at 1 kHz, so plain decimation loses nothing of the path.
    coords : sequence of {"x", "y", "z"}
        Axes to keep (the symbol lies in a plane of constant z to within about 1 mm; pass
        ``("x", "y")`` for the 2-D symbol).
    pause_threshold : float
        Relative speed under which a step counts as paused, for ``metadata["pause_fraction"]``
        (see :func:`pause_fraction`).
    on_error : {"raise", "skip"}

    Returns
    -------
    TrajectorySet
        Ids ``"rec0"`` .. ``"rec5"``; every label ``"symbol"``; queries the end point (m);
        timestamps in s; ``metadata["pause_fraction"]`` per id and ``metadata["rate_hz"]``.
    """
    check_on_error(on_error)
    if int(downsample) != downsample or downsample < 1:
        raise ConfigError(f"downsample must be a positive integer, got {downsample}")
    axes = [str(c) for c in coords]
    if not axes or any(c not in _AXES for c in axes):
        raise ConfigError(f"coords must be a non-empty subset of {_AXES}, got {list(coords)}")
    columns = [_AXES.index(c) for c in axes]
    root = resolve_data_path(path, FOLDER, dataset="Panda co-manipulation", source=SOURCE)
    f = root if root.is_file() else root / FILE
    if not f.exists():
        raise DatasetNotFoundError(
            f"Panda co-manipulation: {f} does not exist. Get it from {SOURCE}."
        )
    file_problems: list[TrajectoryProblem] = []
    candidates: list[Candidate] = []
    try:
        mat = read_mat(f)
        records = np.asarray(mat["symbol_data"]).ravel()
        _ = records.dtype.names.index("pos")
    except (KeyError, AttributeError, ValueError, TypeError, OSError, NotImplementedError) as exc:
        file_problems.append(
            TrajectoryProblem(
                None,
                "cannot read the struct array symbol_data with field pos: "
                f"{type(exc).__name__}: {exc}",
                source=str(f),
            )
        )
        records = np.zeros(0)
    step = int(downsample)
    for k, rec in enumerate(records):
        tid = f"rec{k}"
        pos = np.asarray(rec["pos"], dtype=np.float64)
        if pos.ndim != 2 or pos.shape[0] != 3:
            file_problems.append(
                TrajectoryProblem(
                    k,
                    f"pos has shape {pos.shape}, expected (3, T)",
                    trajectory_id=tid,
                    source=str(f),
                )
            )
            continue
        positions = np.ascontiguousarray(pos[columns, ::step].T)
        t = np.arange(pos.shape[1], dtype=np.float64)[::step] / RATE_HZ
        candidates.append(
            Candidate(
                trajectory_id=tid,
                positions=positions,
                timestamps=t,
                label="symbol",
                query=positions[-1].copy(),
                source=str(f),
            )
        )
    ts = build_set(
        "panda",
        candidates,
        file_problems,
        on_error,
        coord_names=axes,
        metadata={
            "source": str(f),
            "units": "m",
            "rate_hz": RATE_HZ / step,
            "downsample": step,
            "pause_threshold": float(pause_threshold),
            "query_names": [f"end_{c}" for c in axes],
        },
        min_samples=min_samples,
        has_labels=True,
        has_groups=False,
        has_queries=True,
    )
    ts.metadata["pause_fraction"] = {
        tid: pause_fraction(p, t, pause_threshold)
        for tid, (p, t) in zip(ts.ids.tolist(), ts, strict=True)
    }
    return ts
