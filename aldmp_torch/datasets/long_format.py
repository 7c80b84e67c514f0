"""The one reader of the long format: CSV or Parquet files, or a pandas DataFrame.

The long format has one row per sample (see ``docs/data_format.md``)::

    trajectory_id, t, <coordinate columns...>, label, subject, q0, q1, ...

``trajectory_id`` is required; ``t`` (time), ``label`` (class), ``subject`` (group) and the query
columns ``q0, q1, ...`` are optional. Coordinate columns are configurable; by default they are
all other columns that hold numbers (a column that is numeric except for a few bad cells is a
coordinate with bad cells, reported by file, row, trajectory and value). Rows of one trajectory
are taken in file order (they are not sorted, so out-of-order time stamps are reported, not
hidden).

:func:`load_long` is the public entry point; :func:`read_long_candidates` is the reading part
without the ``on_error`` policy, used by the feature transformers, which keep one row per
trajectory (a bad trajectory gives a NaN feature row there instead of being dropped).

The jobs, one function each: list the sources (:func:`_sources`), read them into DataFrames
(:func:`_read_frame`), decide the columns (:func:`_columns`), convert the numeric columns and
report bad cells (:func:`_numeric`), and cut a frame into per-trajectory candidates
(:func:`_candidates`), which :func:`~aldmp_torch.datasets._report.build_set` checks.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from aldmp_torch.datasets._files import list_files, suffix
from aldmp_torch.datasets._paths import package_resource
from aldmp_torch.datasets._report import Candidate, build_set
from aldmp_torch.datasets._samples import runs
from aldmp_torch.datasets._values import group_rows
from aldmp_torch.errors import ConfigError, TrajectoryProblem, check_on_error
from aldmp_torch.problems import Problem

if TYPE_CHECKING:  # torch, imported where a set is built (a streaming reader needs none)
    from aldmp_torch.datasets.trajectory_set import TrajectorySet

__all__ = [
    "load_long",
    "load_csv",
    "load_parquet",
    "read_long_candidates",
    "frame_to_set",
    "is_frame",
    "choose_columns",
    "per_trajectory_value",
    "repeated_id",
    "missing_columns_reason",
    "no_id_problem",
    "EXAMPLE_FILE",
]

#: The example file shipped in the repository (``data/example_trajectories.csv``).
EXAMPLE_FILE = Path("data") / "example_trajectories.csv"

_FORMATS = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}
_QUERY_RE = re.compile(r"^q\d+$")

PathLike = str | os.PathLike


def is_frame(x: Any) -> bool:
    """Whether ``x`` is a pandas DataFrame (checked without importing pandas)."""
    return type(x).__name__ == "DataFrame" and hasattr(x, "columns") and hasattr(x, "iloc")


@dataclass
class _Frame:
    """One table to read: its rows, the name used in problems and its first data row number."""

    df: Any
    source: str | None  # file path; None for a DataFrame given in memory
    stem: str  # id prefix when several files are read
    row0: int  # number of the first data row (CSV: 2, the header is row 1; Parquet: 1; frame: 0)


@dataclass
class _Columns:
    """The columns of the long format, as resolved for the files being read."""

    id: str
    time: str | None
    label: str | None
    group: str | None
    coords: list[str] | None  # None until the first file decides (coords=None)
    queries: list[str] | None  # None until the first file decides (query_columns="auto")


# -------------------------------------------------------------------------------- to_python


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


def per_trajectory_value(values: np.ndarray, what: str) -> tuple[Any, TrajectoryProblem | None]:
    """The one value of a column over a trajectory's rows, or the problem with it.

    The rule of both readers (this module and the streaming one): a missing value
    (:attr:`~aldmp_torch.problems.Problem.MISSING_VALUE`) or a value that changes
    (:attr:`~aldmp_torch.problems.Problem.VALUE_CHANGES`) is a problem of the trajectory,
    placed at the first such sample.
    """
    first = _to_python(values[0])
    missing = [_is_missing(_to_python(v)) for v in values]
    if any(missing):
        k = missing.index(True)
        return None, Problem.MISSING_VALUE.at(None, sample=k, what=what)
    for k, v in enumerate(values):
        if _to_python(v) != first:
            return None, Problem.VALUE_CHANGES.at(
                None, sample=k, what=what, before=first, after=_to_python(v)
            )
    return first, None


# -------------------------------------------------------------------------------- sources


def _sources(
    source: Any, file_format: str | None, dataset: str, id_column: str
) -> tuple[list[_Frame], list[TrajectoryProblem], list[str]]:
    """The tables to read (DataFrames), the files that could not be read, and the source names."""
    if is_frame(source):
        return [_Frame(source, None, "frame", 0)], [], ["<DataFrame>"]
    files = list_files(source, [".csv", ".parquet", ".pq"], f"long-format data {dataset!r}")
    frames, problems = [], []
    for f in files:
        frame, problem = _read_frame(f, file_format, id_column)
        if problem is not None:
            problems.append(problem)
        else:
            frames.append(frame)
    return frames, problems, [str(f) for f in files]


def _read_frame(
    f: Path, file_format: str | None, id_column: str
) -> tuple[_Frame | None, TrajectoryProblem | None]:
    import pandas as pd

    fmt = file_format or _FORMATS.get(suffix(f))
    if fmt not in ("csv", "parquet"):
        reason = f"unknown file type {f.suffix!r} (use .csv or .parquet)"
        return None, TrajectoryProblem(None, reason, source=str(f))
    try:
        if fmt == "csv":
            # ids are text as written: "nan", "NA" or "007" are ids, an empty cell is none
            # float_precision="round_trip": pandas' default parser is off by one unit in the
            # last place for about a third of full-precision numbers
            df = pd.read_csv(f, converters={id_column: str}, float_precision="round_trip")
        else:
            df = pd.read_parquet(f)
    except Exception as exc:  # noqa: BLE001 - pandas raises many types for unreadable files
        reason = f"cannot read file: {type(exc).__name__}: {exc}"
        return None, TrajectoryProblem(None, reason, source=str(f))
    return _Frame(df, str(f), f.stem, 2 if fmt == "csv" else 1), None


# -------------------------------------------------------------------------------- columns


def _number_like(series: Any) -> tuple[np.ndarray, np.ndarray]:
    """Values of a column as floats (float32 stays float32) and the mask of its bad cells.

    A bad cell holds something that is not a number (missing or blank cells are NaN, not bad).
    """
    import pandas as pd

    kind = series.dtype.kind
    if kind in "iufb":
        if kind == "f" and isinstance(series.dtype, np.dtype):
            return series.to_numpy(), np.zeros(len(series), dtype=bool)
        values = series.to_numpy(dtype=np.float64, na_value=np.nan)
        return values, np.zeros(len(series), dtype=bool)
    numbers = pd.to_numeric(series, errors="coerce")
    values = numbers.to_numpy(dtype=np.float64, na_value=np.nan).copy()
    good = numbers.notna().to_numpy()
    # to_numeric rounds like pandas' default CSV parser (one unit in the last place for about a
    # third of full-precision numbers): the cells it accepts are converted again, exactly
    try:
        exact = series.to_numpy(dtype=object)[good].astype(np.float64)
    except (TypeError, ValueError):  # a cell to_numeric reads and float() does not: keep its value
        exact = values[good]
    values[good] = exact
    present = series.notna().to_numpy() & (series.astype(str).str.strip() != "").to_numpy()
    return values, present & np.isnan(values)


def _coordinate_like(series: Any) -> bool:
    """A column that holds numbers: more of its filled cells are numbers than not.

    An empty column (every cell missing) holds no coordinate.
    """
    values, bad = _number_like(series)
    n_numbers = int((~np.isnan(values)).sum())
    return n_numbers > 0 and n_numbers > int(bad.sum())


def choose_columns(
    names: Sequence[str],
    holds_numbers: Any,
    *,
    id_column: str,
    time_column: str | None,
    label_column: str | None,
    group_column: str | None,
    coords: Sequence[str] | None,
    queries: Sequence[str] | None,
) -> tuple[list[str], list[str]]:
    """The coordinate and query columns of a table (the one rule of both long-format readers).

    Parameters
    ----------
    names : sequence of str
        The table's columns, in order.
    holds_numbers : callable
        ``holds_numbers(name) -> bool``: whether a column holds numbers (a coordinate candidate).
    coords, queries : sequence of str or None
        Given columns; None decides them: queries are the ``q0, q1, ...`` columns not in
        ``coords``; coordinates every other column that holds numbers and is not the id, time,
        label, group or a query column, in table order.
    """
    reserved = {id_column, time_column, label_column, group_column}
    if queries is None:
        queries = [c for c in names if _QUERY_RE.match(c) and (coords is None or c not in coords)]
    if coords is None:
        coords = [c for c in names if c not in reserved and c not in queries and holds_numbers(c)]
    return list(coords), list(queries)


def missing_columns_reason(missing: Sequence[str], names: Sequence[str]) -> str:
    """The problem of a table that lacks required columns (worded once for both readers)."""
    return f"missing column(s) {list(missing)}; the file has {list(names)}"


def no_id_problem(
    no_id: np.ndarray, id_column: str, source: str | None, row0: int
) -> TrajectoryProblem | None:
    """The problem of rows without an id (0-based row positions ``no_id``); None if none."""
    if no_id.size == 0:
        return None
    listed = (no_id[:5] + row0).tolist()
    reason = (
        f"{no_id.size} row(s) without {id_column!r} (rows {listed}"
        f"{'...' if no_id.size > 5 else ''}); they belong to no trajectory"
    )
    return TrajectoryProblem(None, reason, source=source, row=int(no_id[0] + row0))


def _columns(cols: _Columns, frame: _Frame) -> list[str]:
    """Decide the coordinate and query columns from the first frame; return the required ones."""
    names = [str(c) for c in frame.df.columns]
    if cols.coords is None or cols.queries is None:
        cols.coords, cols.queries = choose_columns(
            names,
            lambda c: _coordinate_like(frame.df[c]),
            id_column=cols.id,
            time_column=cols.time,
            label_column=cols.label,
            group_column=cols.group,
            coords=cols.coords,
            queries=cols.queries,
        )
    return [cols.id] + ([cols.time] if cols.time else []) + cols.coords + cols.queries


def _numeric(
    frame: _Frame, names: Sequence[str]
) -> tuple[dict[str, np.ndarray], list[tuple[int, str, str]]]:
    """Numeric columns (bad cells NaN) and the bad cells as ``(row index, column, value)``."""
    values: dict[str, np.ndarray] = {}
    bad_cells: list[tuple[int, str, str]] = []
    for c in names:
        values[c], bad = _number_like(frame.df[c])
        bad_cells += [(int(r), c, str(frame.df[c].iloc[r])) for r in np.flatnonzero(bad)]
    return values, bad_cells


# -------------------------------------------------------------------------------- trajectories


def repeated_id(rows: np.ndarray, row0: int, min_samples: int) -> TrajectoryProblem | None:
    """Rows of one id that form two or more separate blocks of ``min_samples`` rows or more.

    Rows interleaved sample by sample (files sorted by time) are one trajectory; two long blocks
    of one id are two recordings that share the id. The rule of both readers (this module and
    the streaming one); ``rows`` are 0-based, sorted, ``row0`` the number of the first row.
    """
    contiguous = np.zeros(int(rows[-1] - rows[0]) + 1, dtype=bool)
    contiguous[rows - rows[0]] = True
    blocks = [(a, b) for a, b in runs(contiguous) if b - a >= max(min_samples, 2)]
    if len(blocks) < 2:
        return None
    start = int(rows[0]) + row0
    listed = ", ".join(f"rows {a + start}-{b - 1 + start}" for a, b in blocks[:4])
    return Problem.REPEATED_ID.at(
        None, row=int(blocks[1][0]) + start, n_blocks=len(blocks), blocks=listed
    )


def _candidates(
    frame: _Frame,
    cols: _Columns,
    *,
    prefix: bool,
    has_label: bool,
    has_group: bool,
    min_samples: int,
) -> tuple[list[Candidate], list[TrajectoryProblem]]:
    """Cut one frame into per-trajectory candidates (with the problems found on the way)."""
    df, row0 = frame.df, frame.row0
    names = [str(c) for c in df.columns]
    required = _columns(cols, frame)
    required += [c for c, has in ((cols.label, has_label), (cols.group, has_group)) if has and c]
    header_row = 1 if row0 == 2 else None
    missing = [c for c in required if c not in names]
    if missing:
        reason = missing_columns_reason(missing, names)
        return [], [TrajectoryProblem(None, reason, source=frame.source, row=header_row)]
    file_problems: list[TrajectoryProblem] = []
    ids = _id_strings(df[cols.id].to_numpy())
    no_id = np.flatnonzero(np.asarray([v is None for v in ids], dtype=bool))
    problem = no_id_problem(no_id, cols.id, frame.source, row0)
    if problem is not None:
        file_problems.append(problem)
    numeric_names = ([cols.time] if cols.time else []) + cols.coords + cols.queries
    numeric, bad_cells = _numeric(frame, numeric_names)
    cells_of: dict[str, list[tuple[int, str, str]]] = {}
    for r, c, value in bad_cells:
        if ids[r] is not None:
            cells_of.setdefault(ids[r], []).append((r, c, value))
    keep = np.flatnonzero(np.asarray([v is not None for v in ids], dtype=bool))
    if keep.size == 0:
        return [], file_problems
    uniq, rows_of = group_rows(ids[keep].astype(str))
    labels = df[cols.label].to_numpy() if has_label and cols.label else None
    groups = df[cols.group].to_numpy() if has_group and cols.group else None
    coord_block = (
        np.stack([numeric[c] for c in cols.coords], axis=1)
        if cols.coords
        else np.zeros((len(df), 0))
    )
    out = []
    for tid, local in zip(uniq, rows_of, strict=True):
        rows = keep[local]
        problems: list[Any] = [
            Problem.BAD_CELL.at(
                None, sample=int(np.searchsorted(rows, r)), row=r + row0, value=v, column=c
            )
            for r, c, v in sorted(cells_of.get(tid, []))
        ]
        repeated = repeated_id(rows, row0, min_samples)
        if repeated is not None:
            problems.append(repeated)
        label = group = query = None
        if labels is not None:
            label, prob = per_trajectory_value(labels[rows], "label")
            problems += [prob] if prob else []
        if groups is not None:
            group, prob = per_trajectory_value(groups[rows], "subject")
            problems += [prob] if prob else []
        if cols.queries:
            qv = np.stack([numeric[c][rows] for c in cols.queries], axis=1)
            changes = np.flatnonzero(~np.all((qv == qv[:1]) | (np.isnan(qv) & np.isnan(qv[:1])), 1))
            if changes.size:
                reason = f"query columns {cols.queries} change within the trajectory"
                problems.append((int(changes[0]), reason))
            query = qv[0]
        out.append(
            Candidate(
                trajectory_id=f"{frame.stem}/{tid}" if prefix else str(tid),
                positions=coord_block[rows],
                timestamps=numeric[cols.time][rows] if cols.time else None,
                label=label,
                group=group,
                query=query,
                source=frame.source,
                rows=rows + row0,
                problems=problems,
                # a bad cell is reported as such, not again as a NaN position
                check_finite=tid not in cells_of,
            )
        )
    return out, file_problems


def _unify_kinds(candidates: Sequence[Candidate]) -> None:
    """Labels that are ints in some trajectories and strings in others become strings."""
    for attr in ("label", "group"):
        kinds = {type(getattr(c, attr)) for c in candidates if getattr(c, attr) is not None}
        if len(kinds) > 1 and str in kinds:
            for c in candidates:
                if getattr(c, attr) is not None:
                    setattr(c, attr, str(getattr(c, attr)))


def read_long_candidates(
    source: Any,
    *,
    coords: Sequence[str] | None = None,
    id_column: str = "trajectory_id",
    time_column: str | None = "t",
    label_column: str | None = "label",
    group_column: str | None = "subject",
    query_columns: Sequence[str] | str | None = "auto",
    file_format: str | None = None,
    dataset: str = "long-format",
    min_samples: int = 2,
) -> tuple[list[Candidate], list[TrajectoryProblem], dict]:
    """Read the long format without applying a policy (see :func:`load_long` for the arguments).

    Returns
    -------
    candidates : list of Candidate
        One per trajectory id, with the problems found while reading (bad cells, repeated ids,
        labels that change); the sample checks are left to ``build_set``.
    file_problems : list of TrajectoryProblem
        Files that could not be read or lack columns, rows without an id.
    info : dict
        ``sources``, ``columns`` (the resolved column names), ``has_label``, ``has_group``.
    """
    if query_columns is not None and not isinstance(query_columns, str):
        queries: list[str] | None = list(query_columns)
    elif query_columns in (None, "auto"):
        queries = None if query_columns == "auto" else []
    else:
        raise ConfigError(
            f"query_columns must be 'auto', a list of names or None, got {query_columns!r}"
        )
    cols = _Columns(
        id_column,
        time_column,
        label_column,
        group_column,
        list(coords) if coords is not None else None,
        queries,
    )
    frames, file_problems, sources = _sources(source, file_format, dataset, id_column)
    has_label = any(label_column is not None and label_column in f.df.columns for f in frames)
    has_group = any(group_column is not None and group_column in f.df.columns for f in frames)
    candidates: list[Candidate] = []
    for frame in frames:
        found, problems = _candidates(
            frame,
            cols,
            prefix=len(frames) > 1,
            has_label=has_label,
            has_group=has_group,
            min_samples=min_samples,
        )
        candidates += found
        file_problems += problems
    _unify_kinds(candidates)
    info = {
        "sources": sources,
        "columns": {
            "id": id_column,
            "time": time_column,
            "coords": cols.coords or [],
            "label": label_column if has_label else None,
            "group": group_column if has_group else None,
            "queries": cols.queries or [],
        },
        "has_label": has_label,
        "has_group": has_group,
    }
    return candidates, file_problems, info


def load_long(
    path: PathLike | Sequence[PathLike] | Any | None = None,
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
    dt: float | None = None,
    on_error: str = "raise",
) -> TrajectorySet:
    """Load trajectories stored in the long format (CSV, Parquet or a DataFrame; a row a sample).

    Parameters
    ----------
    path : path-like, sequence of path-likes, pandas DataFrame, optional
        A ``.csv`` (also ``.csv.gz``) or ``.parquet`` file, a folder (all such files in it,
        sorted by name), a list of files, or a DataFrame with the same columns. ``None`` loads
        the example file ``data/example_trajectories.csv`` of the repository.
    coords : sequence of str, optional
        Coordinate columns, in this order. ``None``: every column that holds numbers (more of
        its cells are numbers than not) and is not the id, time, label, group or a query column
        (in file order). Cells that are not numbers are reported (file, row, trajectory,
        column and value); ``on_error="skip"`` then leaves out that trajectory only.
    id_column, time_column : str
        Trajectory id and time columns. ``time_column=None``: the file has no time; the set has
        no timestamps (uniform sampling with step ``dt``, or the consumer's step).
    label_column, group_column : str or None
        Class and group (subject) columns; absent columns give no labels/groups. When several
        files are read and some have the column, the ones without it are reported.
    query_columns : "auto", sequence of str or None
        ``"auto"``: the columns named ``q0, q1, ...`` that are not in ``coords``. The query of
        a trajectory must be the same on all its rows.
    file_format : {"csv", "parquet"}, optional
        Override the format guessed from the file suffix.
    name : str, optional
        Name of the set (default: the file stem, the folder name, or ``"DataFrame"``).
    min_samples : int
        Trajectories with fewer samples are reported.
    dt : float, optional
        Sampling step of data without a time column (kept as ``ts.dt``).
    on_error : {"raise", "skip"}
        ``"raise"``: a :class:`~aldmp_torch.errors.DataError` lists every problem (unreadable
        files, missing columns, non-numeric cells, NaN runs, duplicate or decreasing times,
        too-short trajectories, an id used by two separate blocks of rows, labels that change
        within a trajectory). ``"skip"``: the bad trajectories and files are left out, one
        warning summarises them and ``metadata["skipped"]`` lists them (as
        :class:`~aldmp_torch.errors.TrajectoryProblem` records).

    Returns
    -------
    TrajectorySet
        Ids are the ``trajectory_id`` values (as strings), prefixed with ``"<file stem>/"`` when
        several files are read. Problem rows are 1-based in files: in CSV files the header is
        row 1 (as a text editor counts), in Parquet files the first data row is row 1; in a
        DataFrame the row is its 0-based position (``df.iloc[row]``).
    """
    check_on_error(on_error)
    if path is None:
        path = package_resource(EXAMPLE_FILE)
    if name:
        dataset = name
    elif is_frame(path):
        dataset = "DataFrame"
    elif isinstance(path, str | os.PathLike):
        dataset = Path(path).stem
    else:
        dataset = "long-format"
    candidates, file_problems, info = read_long_candidates(
        path,
        coords=coords,
        id_column=id_column,
        time_column=time_column,
        label_column=label_column,
        group_column=group_column,
        query_columns=query_columns,
        file_format=file_format,
        dataset=dataset,
        min_samples=min_samples,
    )
    return build_set(
        dataset,
        candidates,
        file_problems,
        on_error,
        coord_names=info["columns"]["coords"],
        metadata={"source": info["sources"], "format": "long", "columns": info["columns"]},
        name=dataset,
        min_samples=min_samples,
        has_labels=info["has_label"],
        has_groups=info["has_group"],
        has_queries=bool(info["columns"]["queries"]),
        dt=dt,
    )


def load_csv(path: PathLike | Sequence[PathLike] | None = None, **kwargs: Any) -> TrajectorySet:
    """:func:`load_long` for CSV files (also when the suffix is not ``.csv``)."""
    return load_long(path, file_format="csv", **kwargs)


def load_parquet(path: PathLike | Sequence[PathLike] | None = None, **kwargs: Any) -> TrajectorySet:
    """:func:`load_long` for Parquet files (also when the suffix is not ``.parquet``)."""
    return load_long(path, file_format="parquet", **kwargs)


def frame_to_set(frame: Any, *, coords: Sequence[str] | None = None) -> TrajectorySet:
    """Every trajectory of a long-format DataFrame, bad ones included, in order of first row.

    For consumers that keep one result per trajectory (the feature transformers): nothing is
    dropped; bad cells are NaN (the fits report them as non-finite samples). Ids are the
    ``trajectory_id`` values; ``t`` gives timestamps when present; labels and subjects are kept.

    Raises
    ------
    DataError
        When the frame lacks the id column or the chosen coordinates, or has rows without id.
    """
    from aldmp_torch.datasets._report import raise_problems
    from aldmp_torch.datasets.trajectory_set import TrajectorySet

    has_time = "t" in frame.columns and bool(frame["t"].notna().any())
    candidates, file_problems, info = read_long_candidates(
        frame, coords=coords, time_column="t" if has_time else None, dataset="DataFrame"
    )
    raise_problems("DataFrame", file_problems)
    label_kind = {type(c.label) for c in candidates}
    return TrajectorySet(
        positions=[c.positions for c in candidates],
        timestamps=[c.timestamps for c in candidates] if has_time else None,
        labels=[c.label for c in candidates]
        if info["has_label"] and type(None) not in label_kind
        else None,
        ids=[c.trajectory_id for c in candidates],
        coord_names=info["columns"]["coords"],
        name="DataFrame",
    )
