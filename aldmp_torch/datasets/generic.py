"""Generic loaders: the long format (CSV, Parquet or a DataFrame) and C3D motion-capture files.

The long-format reader lives in :mod:`aldmp_torch.datasets.long_format` (``load_long``,
``load_csv``, ``load_parquet``, re-exported here). C3D files (the standard format of Vicon,
Optotrak, Qualisys and similar systems) are read with ``ezc3d``; one file is one trajectory,
made of the chosen markers' x, y, z.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from aldmp_torch.datasets._files import list_files
from aldmp_torch.datasets._report import Candidate, build_set
from aldmp_torch.datasets._samples import GAP_MODES, repair_gaps, runs
from aldmp_torch.datasets.long_format import EXAMPLE_FILE, load_csv, load_long, load_parquet
from aldmp_torch.datasets.trajectory_set import TrajectorySet
from aldmp_torch.errors import ConfigError, TrajectoryProblem, check_on_error

__all__ = ["load_long", "load_csv", "load_parquet", "load_c3d", "EXAMPLE_FILE"]

PathLike = str | os.PathLike


# -------------------------------------------------------------------------------------- C3D

_UNIT_SCALE = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}


def _file_value(
    spec: str | Mapping[str, Any] | Callable[[Path], Any] | None, f: Path, root: Path | None
) -> Any:
    if spec is None:
        return None
    if callable(spec):
        return spec(f)
    if isinstance(spec, Mapping):
        return spec.get(f.stem)
    if spec == "parent":
        return f.parent.name
    if spec == "stem":
        return f.stem
    raise ConfigError(
        f"label/group must be None, 'parent', 'stem', a mapping or a callable, got {spec!r}"
    )


def load_c3d(
    path: PathLike | Sequence[PathLike] | None = None,
    *,
    markers: Sequence[str] | None = None,
    units: str | None = "m",
    label: str | Mapping[str, Any] | Callable[[Path], Any] | None = None,
    group: str | Mapping[str, Any] | Callable[[Path], Any] | None = None,
    missing: str = "problem",
    recursive: bool = True,
    name: str | None = None,
    min_samples: int = 2,
    on_error: str = "raise",
) -> TrajectorySet:
    """Load C3D motion-capture files, one trajectory per file, with a marker selection.

    Parameters
    ----------
    path : path-like or sequence of path-likes
        A ``.c3d`` file, a folder of them (``recursive``: also in subfolders) or a list.
    markers : sequence of str, optional
        Point labels to keep, in this order (``POINT:LABELS``, surrounding spaces ignored);
        their x, y, z are concatenated: ``d = 3 * len(markers)``. ``None``: all points.
    units : {"m", "mm", "cm"} or None
        Output length unit (converted from ``POINT:UNITS``); ``None`` keeps the file's unit.
    label, group : None, "parent", "stem", mapping or callable
        Class / group of each file: the parent folder's name, the file stem, a
        ``{stem: value}`` mapping or a function of the path.
    missing : {"problem", "trim", "interpolate"}
        A marker is missing in a frame when its residual is negative or its coordinates are
        NaN. ``"problem"``: every run of missing frames is reported (naming marker and frames);
        ``"trim"``: missing frames at both ends are cut, inner ones reported;
        ``"interpolate"``: ends cut, inner gaps filled linearly in time.
    on_error : {"raise", "skip"}

    Returns
    -------
    TrajectorySet
        Timestamps ``k / POINT:RATE`` (seconds from the first frame); coordinate names
        ``"<marker>_x"``, ...; ids are the file paths relative to ``path`` without suffix.
        ``metadata["frame_rate"]`` maps id to the frame rate.
    """
    import ezc3d

    check_on_error(on_error)
    if path is None:
        raise ConfigError("load_c3d needs path=... (a .c3d file, a folder of them or a list)")
    if missing not in GAP_MODES:
        raise ConfigError(f"missing must be one of {GAP_MODES}, got {missing!r}")
    root = Path(path) if isinstance(path, str | os.PathLike) and Path(path).is_dir() else None
    dataset = name or (Path(path).stem if isinstance(path, str | os.PathLike) else "c3d")
    files = list_files(path, [".c3d"], f"C3D data {dataset!r}", recursive=recursive)
    file_problems: list[TrajectoryProblem] = []
    candidates: list[Candidate] = []
    coord_names: list[str] | None = None
    rates: dict[str, float] = {}
    for f in files:
        tid = str(f.relative_to(root).with_suffix("")) if root is not None else f.stem
        try:
            c = ezc3d.c3d(str(f))
        except Exception as exc:  # noqa: BLE001 - ezc3d raises RuntimeError/IOError variants
            file_problems.append(
                TrajectoryProblem(
                    None, f"cannot read C3D file: {exc}", trajectory_id=tid, source=str(f)
                )
            )
            continue
        point = c["parameters"]["POINT"]
        labels = [str(s).strip() for s in point["LABELS"]["value"]]
        chosen = list(labels) if markers is None else [str(m).strip() for m in markers]
        absent = [m for m in chosen if m not in labels]
        if absent:
            file_problems.append(
                TrajectoryProblem(
                    None,
                    f"markers {absent} not in the file; it has {labels}",
                    trajectory_id=tid,
                    source=str(f),
                )
            )
            continue
        names = [f"{m}_{ax}" for m in chosen for ax in "xyz"]
        if coord_names is None:
            coord_names = names
        elif names != coord_names:
            file_problems.append(
                TrajectoryProblem(
                    None,
                    f"marker set {chosen} differs from the first file's",
                    trajectory_id=tid,
                    source=str(f),
                )
            )
            continue
        rate = float(c["header"]["points"]["frame_rate"])
        if not rate > 0:
            file_problems.append(
                TrajectoryProblem(
                    None, f"invalid frame rate {rate}", trajectory_id=tid, source=str(f)
                )
            )
            continue
        file_unit = str(point["UNITS"]["value"][0]).strip().lower() if "UNITS" in point else "mm"
        if units is None:
            scale = 1.0
        elif file_unit in _UNIT_SCALE and units in _UNIT_SCALE:
            scale = _UNIT_SCALE[file_unit] / _UNIT_SCALE[units]
        else:
            raise ConfigError(f"cannot convert C3D unit {file_unit!r} of {f} to {units!r}")
        idx = [labels.index(m) for m in chosen]
        pts = np.asarray(c["data"]["points"], dtype=np.float64)[:3, idx, :]  # (3, M, F)
        residuals = np.asarray(c["data"]["meta_points"]["residuals"])[0, idx, :]  # (M, F)
        lost = (residuals < 0) | np.isnan(pts).any(axis=0)  # (M, F)
        positions = np.transpose(pts, (2, 1, 0)).reshape(pts.shape[2], -1) * scale
        positions[np.repeat(lost.T, 3, axis=1)] = np.nan
        t = np.arange(positions.shape[0], dtype=np.float64) / rate
        problems: list[tuple[int | None, str]] = []
        if missing == "problem":
            for m, name_m in enumerate(chosen):
                for a, b in runs(lost[m]):
                    frames = f"frame {a}" if b - a == 1 else f"frames {a}-{b - 1}"
                    problems.append(
                        (a, f"marker {name_m!r} missing (residual < 0 or NaN) in {frames}")
                    )
            kept_pos, kept_t = positions, t
        else:
            kept_pos, kept_t, _, _, gap_problems = repair_gaps(
                positions, t, lost.any(axis=0), missing
            )
            problems.extend(gap_problems)
        rates[tid] = rate
        candidates.append(
            Candidate(
                trajectory_id=tid,
                positions=kept_pos,
                timestamps=kept_t,
                label=_file_value(label, f, root),
                group=_file_value(group, f, root),
                source=str(f),
                problems=problems,
                # missing markers are reported above by name; C3D has no rows: the sample
                # index is the frame index
                check_finite=not problems,
            )
        )
    ts = build_set(
        dataset,
        candidates,
        file_problems,
        on_error,
        coord_names=coord_names or [],
        metadata={
            "source": [str(f) for f in files],
            "format": "c3d",
            "markers": None if markers is None else list(markers),
            "units": units,
            "missing": missing,
            "frame_rate": rates,
        },
        name=dataset,
        min_samples=min_samples,
        has_labels=label is not None,
        has_groups=group is not None,
        has_queries=False,
    )
    ts.metadata["frame_rate"] = {tid: rates[tid] for tid in ts.ids.tolist()}
    return ts
