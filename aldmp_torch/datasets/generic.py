"""Generic loaders: the long format (CSV or Parquet) and C3D motion-capture files.

The long format has one row per sample (see ``docs/data_format.md``)::

    trajectory_id, t, <coordinate columns...>, label, subject, q0, q1, ...

``trajectory_id`` and ``t`` are required; ``label`` (class), ``subject`` (group) and the query
columns ``q0, q1, ...`` are optional. Coordinate columns are configurable; by default they are
all other numeric columns. Rows of one trajectory are taken in file order (they are not sorted,
so out-of-order time stamps are reported, not hidden).

C3D files (the standard format of Vicon, Optotrak, Qualisys and similar systems) are read with
``ezc3d``; one file is one trajectory, made of the chosen markers' x, y, z.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from aldmp_torch.datasets._paths import package_resource
from aldmp_torch.datasets._report import Candidate, build_set
from aldmp_torch.datasets.trajectory_set import GAP_MODES, TrajectorySet, _runs, repair_gaps
from aldmp_torch.errors import ConfigError, DatasetNotFoundError, TrajectoryProblem, check_on_error

__all__ = ["load_long", "load_csv", "load_parquet", "load_c3d", "EXAMPLE_FILE"]

#: The example file shipped in the repository (``data/example_trajectories.csv``).
EXAMPLE_FILE = Path("data") / "example_trajectories.csv"

_FORMATS = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}
_QUERY_RE = re.compile(r"^q\d+$")

PathLike = str | os.PathLike


def _list_files(
    path: PathLike | Sequence[PathLike], suffixes: Sequence[str], what: str, recursive: bool = False
) -> list[Path]:
    """Files to read: one file, the matching files of a directory (sorted), or a list."""
    if isinstance(path, str | os.PathLike):
        p = Path(path).expanduser()
        if not p.exists():
            raise DatasetNotFoundError(
                f"{what}: {p} does not exist; pass an existing file or folder"
            )
        if p.is_dir():
            pattern = p.rglob("*") if recursive else p.iterdir()
            files = sorted(
                f for f in pattern if f.is_file() and _suffix(f) in {s.lower() for s in suffixes}
            )
            if not files:
                raise DatasetNotFoundError(
                    f"{what}: no {'/'.join(suffixes)} files in folder {p}"
                    + (" (searched subfolders too)" if recursive else "")
                )
            return files
        return [p]
    files = [Path(f).expanduser() for f in path]
    missing = [str(f) for f in files if not f.exists()]
    if missing:
        raise DatasetNotFoundError(f"{what}: files do not exist: {missing}")
    if not files:
        raise DatasetNotFoundError(f"{what}: empty list of files")
    return files


def _suffix(f: Path) -> str:
    suffixes = [s.lower() for s in f.suffixes]
    if len(suffixes) >= 2 and suffixes[-1] in (".gz", ".bz2", ".zip", ".xz"):
        return suffixes[-2]
    return f.suffix.lower()


def _to_python(value: Any) -> Any:
    """A numpy scalar as the matching python value; integral floats become ints."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def _is_missing(value: Any) -> bool:
    return value is None or (isinstance(value, float) and np.isnan(value))


def _id_strings(values: np.ndarray) -> np.ndarray:
    out = np.empty(values.shape[0], dtype=object)
    for i, v in enumerate(values):
        v = _to_python(v)
        out[i] = None if _is_missing(v) or v == "" else str(v)
    return out


def _per_trajectory_value(
    values: np.ndarray, what: str
) -> tuple[Any, tuple[int | None, str] | None]:
    """The one value of a column over a trajectory's rows, or the problem with it."""
    first = _to_python(values[0])
    missing = [_is_missing(_to_python(v)) for v in values]
    if any(missing):
        k = missing.index(True)
        return None, (k, f"missing {what} value")
    for k, v in enumerate(values):
        if _to_python(v) != first:
            return None, (
                k,
                f"{what} changes within the trajectory ({first!r} -> {_to_python(v)!r}); "
                "one trajectory has one " + what,
            )
    return first, None


def load_long(
    path: PathLike | Sequence[PathLike] | None = None,
    *,
    coords: Sequence[str] | None = None,
    id_column: str = "trajectory_id",
    time_column: str | None = "t",
    label_column: str | None = "label",
    group_column: str | None = "subject",
    query_columns: Sequence[str] | str | None = "auto",
    file_format: str | None = None,
    name: str | None = None,
    min_samples: int = 2,
    on_error: str = "raise",
) -> TrajectorySet:
    """Load trajectories stored in the long format (CSV or Parquet, one row per sample).

    Parameters
    ----------
    path : path-like or sequence of path-likes, optional
        A ``.csv`` (also ``.csv.gz``) or ``.parquet`` file, a folder (all such files in it,
        sorted by name) or a list of files. ``None`` loads the example file
        ``data/example_trajectories.csv`` of the repository.
    coords : sequence of str, optional
        Coordinate columns, in this order. ``None``: every numeric column that is not the id,
        time, label, group or a query column (in file order).
    id_column, time_column : str
        Trajectory id and time columns. ``time_column=None`` gives uniform steps ``0, 1, ...``.
    label_column, group_column : str or None
        Class and group (subject) columns; absent columns give no labels/groups. When several
        files are read and some have the column, the ones without it are reported.
    query_columns : "auto", sequence of str or None
        ``"auto"``: the columns named ``q0, q1, ...`` that are not in ``coords``. The query of
        a trajectory must be the same on all its rows.
    file_format : {"csv", "parquet"}, optional
        Override the format guessed from the file suffix.
    name : str, optional
        Name of the set (default: the file stem, or the folder name).
    min_samples : int
        Trajectories with fewer samples are reported.
    on_error : {"raise", "skip"}
        ``"raise"``: a :class:`~aldmp_torch.errors.DataError` lists every problem (unreadable
        files, missing columns, NaN runs, duplicate or decreasing times, too-short
        trajectories, labels that change within a trajectory). ``"skip"``: the bad trajectories
        and files are left out, one warning summarises them and ``metadata["skipped"]`` lists
        them.

    Returns
    -------
    TrajectorySet
        Ids are the ``trajectory_id`` values (as strings), prefixed with ``"<file stem>/"`` when
        several files are read. Problem rows are 1-based: in CSV files the header is row 1 (as a
        text editor counts), in Parquet files the first data row is row 1.
    """
    import pandas as pd

    check_on_error(on_error)
    if path is None:
        path = package_resource(EXAMPLE_FILE)
    dataset = name or (
        "long-format" if not isinstance(path, str | os.PathLike) else Path(path).stem
    )
    files = _list_files(path, [".csv", ".parquet", ".pq"], f"long-format data {dataset!r}")
    prefix = len(files) > 1
    file_problems: list[TrajectoryProblem] = []
    candidates: list[Candidate] = []
    ref_coords: list[str] | None = list(coords) if coords is not None else None
    ref_queries: list[str] | None = None
    if query_columns is not None and not isinstance(query_columns, str):
        ref_queries = list(query_columns)
    elif query_columns not in (None, "auto"):
        raise ConfigError(
            f"query_columns must be 'auto', a list of names or None, got {query_columns!r}"
        )
    has_label = has_group = False
    frames: list[tuple[Path, Any, int]] = []
    for f in files:
        fmt = file_format or _FORMATS.get(_suffix(f))
        if fmt not in ("csv", "parquet"):
            file_problems.append(
                TrajectoryProblem(
                    None, f"unknown file type {f.suffix!r} (use .csv or .parquet)", source=str(f)
                )
            )
            continue
        try:
            if fmt == "csv":
                # ids are text as written: "nan", "NA" or "007" are ids, an empty cell is none
                df = pd.read_csv(f, converters={id_column: str})
            else:
                df = pd.read_parquet(f)
        except Exception as exc:  # noqa: BLE001 - pandas raises many types for unreadable files
            file_problems.append(
                TrajectoryProblem(
                    None, f"cannot read file: {type(exc).__name__}: {exc}", source=str(f)
                )
            )
            continue
        frames.append((f, df, 2 if fmt == "csv" else 1))
        has_label |= label_column is not None and label_column in df.columns
        has_group |= group_column is not None and group_column in df.columns

    for f, df, row0 in frames:
        columns = [str(c) for c in df.columns]
        header_row = 1 if row0 == 2 else None
        reserved = {id_column, time_column, label_column, group_column}
        if ref_queries is None and query_columns == "auto":
            ref_queries = [
                c for c in columns if _QUERY_RE.match(c) and (coords is None or c not in coords)
            ]
        queries = ref_queries or []
        if ref_coords is None:
            ref_coords = [
                c
                for c in columns
                if c not in reserved and c not in queries and pd.api.types.is_numeric_dtype(df[c])
            ]
        required = [id_column] + ([time_column] if time_column else []) + ref_coords + queries
        if has_label and label_column:
            required.append(label_column)
        if has_group and group_column:
            required.append(group_column)
        missing = [c for c in required if c not in columns]
        if missing:
            file_problems.append(
                TrajectoryProblem(
                    None,
                    f"missing column(s) {missing}; the file has {columns}",
                    source=str(f),
                    row=header_row,
                )
            )
            continue
        bad_numeric = []
        numeric: dict[str, np.ndarray] = {}
        for c in ([time_column] if time_column else []) + ref_coords + queries:
            converted = pd.to_numeric(df[c], errors="coerce")
            wrong = converted.isna().to_numpy() & df[c].notna().to_numpy()
            if wrong.any():
                rows = (np.flatnonzero(wrong)[:3] + row0).tolist()
                bad_numeric.append(
                    f"{c!r} (rows {rows}, e.g. {df[c].iloc[np.flatnonzero(wrong)[0]]!r})"
                )
            numeric[c] = converted.to_numpy(
                dtype=np.float64 if converted.dtype.kind != "f" else None
            )
        if bad_numeric:
            file_problems.append(
                TrajectoryProblem(
                    None,
                    "non-numeric values in numeric column(s) " + "; ".join(bad_numeric),
                    source=str(f),
                    row=header_row,
                )
            )
            continue
        ids = _id_strings(df[id_column].to_numpy())
        no_id = np.flatnonzero(np.asarray([v is None for v in ids], dtype=bool))
        if no_id.size:
            file_problems.append(
                TrajectoryProblem(
                    None,
                    f"{no_id.size} row(s) without {id_column!r} (rows "
                    f"{(no_id[:5] + row0).tolist()}{'...' if no_id.size > 5 else ''}); "
                    "they belong to no trajectory",
                    source=str(f),
                    row=int(no_id[0] + row0),
                )
            )
        keep = np.flatnonzero(np.asarray([v is not None for v in ids], dtype=bool))
        if keep.size == 0:
            continue
        from aldmp_torch.datasets.trajectory_set import _group_rows

        uniq, groups_rows = _group_rows(ids[keep].astype(str))
        labels_col = df[label_column].to_numpy() if has_label and label_column else None
        groups_col = df[group_column].to_numpy() if has_group and group_column else None
        coord_block = np.stack([numeric[c] for c in ref_coords], axis=1) if ref_coords else None
        for tid, local in zip(uniq, groups_rows, strict=True):
            rows_idx = keep[local]
            problems: list[tuple[int | None, str]] = []
            label = group = query = None
            if labels_col is not None:
                label, prob = _per_trajectory_value(labels_col[rows_idx], "label")
                if prob:
                    problems.append(prob)
            if groups_col is not None:
                group, prob = _per_trajectory_value(groups_col[rows_idx], "subject")
                if prob:
                    problems.append(prob)
            if queries:
                qv = np.stack([numeric[c][rows_idx] for c in queries], axis=1)
                changes = np.flatnonzero(
                    ~np.all(np.isclose(qv, qv[:1], rtol=0, atol=0, equal_nan=True), axis=1)
                )
                if changes.size:
                    problems.append(
                        (int(changes[0]), f"query columns {queries} change within the trajectory")
                    )
                query = qv[0]
            positions = (
                coord_block[rows_idx] if coord_block is not None else np.zeros((len(rows_idx), 0))
            )
            t = (
                numeric[time_column][rows_idx]
                if time_column
                else np.arange(len(rows_idx), dtype=float)
            )
            candidates.append(
                Candidate(
                    trajectory_id=f"{f.stem}/{tid}" if prefix else str(tid),
                    positions=positions,
                    timestamps=t,
                    label=label,
                    group=group,
                    query=query,
                    source=str(f),
                    rows=rows_idx + row0,
                    problems=problems,
                )
            )
    if ref_coords is None:
        ref_coords = []
    # labels that are ints in some trajectories and strings in others cannot share one kind
    for attr in ("label", "group"):
        kinds = {type(getattr(c, attr)) for c in candidates if getattr(c, attr) is not None}
        if len(kinds) > 1 and str in kinds:
            for c in candidates:
                if getattr(c, attr) is not None:
                    setattr(c, attr, str(getattr(c, attr)))
    ts = build_set(
        dataset,
        candidates,
        file_problems,
        on_error,
        coord_names=ref_coords,
        metadata={
            "source": [str(f) for f in files],
            "format": "long",
            "columns": {
                "id": id_column,
                "time": time_column,
                "coords": ref_coords,
                "label": label_column if has_label else None,
                "group": group_column if has_group else None,
                "queries": ref_queries or [],
            },
        },
        name=dataset,
        min_samples=min_samples,
        has_labels=has_label,
        has_groups=has_group,
        has_queries=bool(ref_queries),
    )
    return ts


def load_csv(path: PathLike | Sequence[PathLike] | None = None, **kwargs: Any) -> TrajectorySet:
    """:func:`load_long` for CSV files (also when the suffix is not ``.csv``)."""
    return load_long(path, file_format="csv", **kwargs)


def load_parquet(path: PathLike | Sequence[PathLike] | None = None, **kwargs: Any) -> TrajectorySet:
    """:func:`load_long` for Parquet files (also when the suffix is not ``.parquet``)."""
    return load_long(path, file_format="parquet", **kwargs)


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
    files = _list_files(path, [".c3d"], f"C3D data {dataset!r}", recursive=recursive)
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
                for a, b in _runs(lost[m]):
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
