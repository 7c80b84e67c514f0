"""Stream a long-format Parquet data set in bounded batches of whole trajectories.

The in-memory path (:func:`~aldmp_torch.datasets.generic.load_long`, a
:class:`~aldmp_torch.datasets.TrajectorySet`) holds every sample at once; this module reads one
record batch at a time and yields :class:`TrajectoryBatch` objects of at most
``batch_trajectories`` whole trajectories, padded only within the batch. The feature
transformers take a batch like a TrajectorySet (it brings its timestamps and lengths), so
features of any number of trajectories are computed with memory bounded by the batch size.

Layout the data must have (checked as it is read)
-------------------------------------------------
- Long format (``docs/data_format.md``): one row per sample, columns ``trajectory_id``, ``t``
  (optional), one column per coordinate, ``label`` and ``subject`` (optional).
- The rows of a trajectory are **contiguous and in sample order** (sorted by time), and a
  trajectory lies in **one file**. Sorting by ``(trajectory_id, t)`` gives this layout, so
  does writing each trajectory's rows together (``TrajectorySet.to_parquet`` does). A folder is
  read file by file in sorted path order (``**/*.parquet``); hive-style partition folders
  (``label=walk/part-0.parquet``) supply constant columns for the files under them.
- An id whose rows are not contiguous is reported on every part of it from the one where its
  rows resume (a part read in an earlier batch has already been yielded).
- A trajectory belongs to the row group that holds its first row: work is split on row-group
  boundaries (:func:`plan_units`), which lets several workers (``--engine ray``) read one large
  file without a trajectory being cut in two.

Problems (too few samples, NaN/Inf positions, timestamps that do not increase, a label that
changes within a trajectory, an id whose rows are not contiguous) are found with vectorised
checks on each batch and worded by
:func:`~aldmp_torch.datasets.trajectory_set.find_sample_problems`; a bad trajectory is kept in
the batch with ``valid=False`` and its problem, so that the caller decides (raise, skip, mark).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from aldmp_torch.datasets.trajectory_set import find_sample_problems
from aldmp_torch.errors import ConfigError, DataError, TrajectoryProblem

__all__ = [
    "TrajectoryBatch",
    "ReadUnit",
    "ParquetTrajectorySource",
    "plan_units",
]

PathLike = str | os.PathLike


@dataclass
class TrajectoryBatch:
    """Whole trajectories of one read batch, padded to the longest of them.

    Accepted by the feature transformers wherever a TrajectorySet is (``to_padded``), without
    building one array per trajectory.

    Attributes
    ----------
    padded_positions : ndarray, shape (B, K, d)
        Padding repeats the last sample.
    padded_timestamps : ndarray, shape (B, K)
    lengths : ndarray of int64, shape (B,)
    ids : ndarray of object (str), shape (B,)
    labels, groups : ndarray, shape (B,), or None
    valid : ndarray of bool, shape (B,)
        False for trajectories with a problem (their samples are still in the arrays).
    problems : list of TrajectoryProblem
        ``index`` is the position in this batch.
    coord_names : list of str
    source : str
        File the batch was read from.
    """

    padded_positions: np.ndarray
    padded_timestamps: np.ndarray
    lengths: np.ndarray
    ids: np.ndarray
    labels: np.ndarray | None
    groups: np.ndarray | None
    valid: np.ndarray
    problems: list[TrajectoryProblem] = field(default_factory=list)
    coord_names: list[str] = field(default_factory=list)
    source: str = ""

    def __len__(self) -> int:
        return int(self.lengths.shape[0])

    @property
    def positions(self) -> np.ndarray:
        """The padded positions (the attribute the transformers look for)."""
        return self.padded_positions

    def to_padded(
        self, dtype: torch.dtype = torch.float64, device: torch.device | str | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``positions (B, K, d)``, ``timestamps (B, K)``, ``lengths (B,)`` as tensors."""
        pos = torch.from_numpy(self.padded_positions).to(dtype=dtype, device=device)
        tim = torch.from_numpy(self.padded_timestamps).to(dtype=dtype, device=device)
        return pos, tim, torch.from_numpy(self.lengths).to(device=device)

    def select(self, mask: np.ndarray) -> TrajectoryBatch:
        """The trajectories where ``mask`` is True (problems re-indexed)."""
        index = np.flatnonzero(mask)
        new = {int(old): i for i, old in enumerate(index)}
        k = int(self.lengths[index].max()) if index.size else 0
        return TrajectoryBatch(
            self.padded_positions[index, :k],
            self.padded_timestamps[index, :k],
            self.lengths[index],
            self.ids[index],
            None if self.labels is None else self.labels[index],
            None if self.groups is None else self.groups[index],
            self.valid[index],
            [
                TrajectoryProblem(new[p.index], p.reason, p.sample, p.trajectory_id, p.source)
                for p in self.problems
                if p.index in new
            ],
            list(self.coord_names),
            self.source,
        )


@dataclass(frozen=True)
class ReadUnit:
    """Trajectories whose first row lies in row groups ``[first_group, stop_group)`` of a file.

    ``partition`` holds hive partition values (column -> value) of the file's folders.
    """

    path: str
    first_group: int
    stop_group: int
    n_rows: int
    partition: tuple[tuple[str, str], ...] = ()


def _list_parquet(path: PathLike) -> list[Path]:
    p = Path(path).expanduser()
    if p.is_file():
        return [p]
    if p.is_dir():
        files = sorted(f for f in p.rglob("*") if f.is_file() and f.suffix in (".parquet", ".pq"))
        if not files:
            raise DataError(f"no .parquet files in {p}")
        return files
    raise DataError(f"{p} does not exist (give a .parquet file or a folder of them)")


def _partition(file: Path, root: Path) -> tuple[tuple[str, str], ...]:
    if file == root:
        return ()
    parts = file.relative_to(root).parts[:-1]
    return tuple(tuple(part.split("=", 1)) for part in parts if "=" in part)  # type: ignore[misc]


def plan_units(path: PathLike, rows_per_unit: int = 2_000_000) -> list[ReadUnit]:
    """Split a Parquet data set into units of work on row-group boundaries (in file order).

    Parameters
    ----------
    path : path-like
        A Parquet file or a folder of them.
    rows_per_unit : int
        Consecutive row groups are merged until a unit holds at least this many rows.

    Returns
    -------
    list of ReadUnit
        Processing the units in order reads every trajectory exactly once.
    """
    import pyarrow.parquet as pq

    root = Path(path).expanduser()
    units: list[ReadUnit] = []
    for f in _list_parquet(root):
        try:
            meta = pq.ParquetFile(f).metadata
        except Exception as exc:  # pyarrow raises several types for unreadable files
            raise DataError(f"cannot read Parquet file {f}: {exc}") from exc
        part = _partition(f, root)
        start, rows = 0, 0
        for g in range(meta.num_row_groups):
            rows += meta.row_group(g).num_rows
            if rows >= rows_per_unit or g == meta.num_row_groups - 1:
                units.append(ReadUnit(str(f), start, g + 1, rows, part))
                start, rows = g + 1, 0
    return units


def _ids_numpy(array: Any) -> np.ndarray:
    import pyarrow as pa

    if pa.types.is_dictionary(array.type):
        array = array.cast(array.type.value_type)
    return np.asarray(array.to_numpy(zero_copy_only=False), dtype=object).astype(str)


def _run_starts(ids: Any) -> np.ndarray:
    """Rows (> 0) of one id array where the id differs from the row before (vectorised).

    Dictionary-encoded ids are compared by their indices (one dictionary per chunk holds each
    value once), other ids with ``pyarrow.compute.not_equal``.
    """
    import pyarrow as pa
    import pyarrow.compute as pc

    n = len(ids)
    if n < 2:
        return np.zeros(0, dtype=np.int64)
    if pa.types.is_dictionary(ids.type):
        codes = ids.indices.to_numpy(zero_copy_only=False)
        return np.flatnonzero(codes[1:] != codes[:-1]) + 1
    change = pc.not_equal(ids.slice(1), ids.slice(0, n - 1))
    return np.flatnonzero(change.to_numpy(zero_copy_only=False)) + 1


class ParquetTrajectorySource:
    """Iterate over a long-format Parquet data set in batches of whole trajectories.

    Parameters
    ----------
    path : path-like
        A ``.parquet`` file or a folder of them (see the module docstring for the layout).
    coords : sequence of str, optional
        Coordinate columns in order; None: every numeric column that is not the id, time,
        label or group column (in file order).
    id_column, time_column, label_column, group_column : str or None
        As in :func:`~aldmp_torch.datasets.generic.load_long`; ``time_column=None`` or a
        missing time column gives uniform steps ``0, 1, ...``; missing label/group columns
        give no labels/groups.
    batch_trajectories : int
        At most this many trajectories a batch.
    min_samples : int
        Trajectories with fewer samples are marked invalid.
    read_rows : int
        Rows read from the file at a time (the memory bound together with the batch).
    rows_per_unit : int
        Size of the units of :func:`plan_units` (the split of work between workers).
    units : sequence of ReadUnit, optional
        Units already planned (a worker given its share); None plans them from ``path``.

    Notes
    -----
    The hot path is vectorised: trajectory boundaries come from comparing neighbouring ids
    (``pyarrow.compute``), the checks are array operations over all rows of a batch, and the
    padded arrays are built by one gather. Only trajectories that fail a check go through a
    per-trajectory call (to word the problem).
    """

    def __init__(
        self,
        path: PathLike,
        *,
        coords: Sequence[str] | None = None,
        id_column: str = "trajectory_id",
        time_column: str | None = "t",
        label_column: str | None = "label",
        group_column: str | None = "subject",
        batch_trajectories: int = 4096,
        min_samples: int = 2,
        read_rows: int = 1_000_000,
        rows_per_unit: int = 2_000_000,
        units: Sequence[ReadUnit] | None = None,
    ) -> None:
        if int(batch_trajectories) < 1:
            raise ConfigError(f"batch_trajectories must be >= 1, got {batch_trajectories}")
        if int(read_rows) < 1 or int(rows_per_unit) < 1:
            raise ConfigError("read_rows and rows_per_unit must be >= 1")
        self.path = Path(path).expanduser()
        self.coords = None if coords is None else [str(c) for c in coords]
        self.id_column = id_column
        self.time_column = time_column
        self.label_column = label_column
        self.group_column = group_column
        self.batch_trajectories = int(batch_trajectories)
        self.min_samples = int(min_samples)
        self.read_rows = int(read_rows)
        self.rows_per_unit = int(rows_per_unit)
        self.units = list(units) if units is not None else plan_units(self.path, self.rows_per_unit)
        self.n_rows = sum(u.n_rows for u in self.units)
        self._columns = self._resolve_columns()

    # ------------------------------------------------------------------ schema

    def _resolve_columns(self) -> dict[str, Any]:
        import pyarrow as pa
        import pyarrow.parquet as pq

        if not self.units:
            raise DataError(f"{self.path}: the data set has no rows")
        schema = pq.ParquetFile(self.units[0].path).schema_arrow
        names = list(schema.names)
        part_names = [k for k, _ in self.units[0].partition]
        if self.id_column not in names:
            raise DataError(
                f"{self.units[0].path}: no id column {self.id_column!r} (columns: {names})"
            )
        time = self.time_column if self.time_column in names else None
        label = self.label_column if self.label_column in names + part_names else None
        group = self.group_column if self.group_column in names + part_names else None
        reserved = {self.id_column, time, label, group}
        if self.coords is None:
            coords = [
                n
                for n in names
                if n not in reserved
                and (
                    pa.types.is_floating(schema.field(n).type)
                    or pa.types.is_integer(schema.field(n).type)
                )
            ]
        else:
            coords = list(self.coords)
            missing = [c for c in coords if c not in names]
            if missing:
                raise DataError(f"{self.units[0].path}: missing coordinate columns {missing}")
        if not coords:
            raise DataError(f"{self.units[0].path}: no numeric coordinate columns")
        return {"time": time, "label": label, "group": group, "coords": coords}

    @property
    def coord_names(self) -> list[str]:
        """The coordinate columns read, in order."""
        return list(self._columns["coords"])

    # ------------------------------------------------------------------ reading

    def __iter__(self) -> Iterator[TrajectoryBatch]:
        for unit in self.units:
            yield from self.iter_unit(unit)

    def _record_batches(self, unit: ReadUnit) -> Iterator[Any]:
        """Record batches of the unit, then of the following groups until the last trajectory
        of the unit ends (rows of trajectories that began earlier are dropped)."""
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        file = pq.ParquetFile(unit.path, read_dictionary=[self.id_column])
        cols = self._columns
        present = set(file.schema_arrow.names)
        columns = [self.id_column, *cols["coords"]]
        columns += [c for c in (cols["time"], cols["label"], cols["group"]) if c in present]
        columns = list(dict.fromkeys(columns))
        skip_id = None
        if unit.first_group > 0:
            prev = file.read_row_group(unit.first_group - 1, columns=[self.id_column])
            skip_id = prev.column(0)[-1]
        groups = list(range(unit.first_group, unit.stop_group))
        tail_id = None
        for batch in file.iter_batches(self.read_rows, row_groups=groups, columns=columns):
            if skip_id is not None:
                keep = pc.not_equal(batch.column(self.id_column), skip_id)
                first = pc.index(keep, True).as_py()
                if first < 0:
                    continue
                batch = batch.slice(first)
                skip_id = None
            if batch.num_rows:
                tail_id = batch.column(self.id_column)[-1]
                yield pa.Table.from_batches([batch])
        if tail_id is None:
            return
        # the unit's last trajectory may go on in the next row groups: read on until it ends
        for g in range(unit.stop_group, file.metadata.num_row_groups):
            for batch in file.iter_batches(65_536, row_groups=[g], columns=columns):
                same = pc.equal(batch.column(self.id_column), tail_id)
                stop = pc.index(same, False).as_py()
                if stop < 0:
                    yield pa.Table.from_batches([batch])
                    continue
                if stop > 0:
                    yield pa.Table.from_batches([batch.slice(0, stop)])
                return

    def iter_unit(self, unit: ReadUnit) -> Iterator[TrajectoryBatch]:
        """The batches of one unit (what one worker of ``--engine ray`` computes)."""
        import pyarrow as pa

        buf: pa.Table | None = None  # rows not yielded yet
        starts = np.zeros(0, dtype=np.int64)  # their trajectories' first rows (last one open)
        seen: set[str] = set()
        size = self.batch_trajectories
        for table in self._record_batches(unit):
            ids = table.column(self.id_column).combine_chunks()
            new = _run_starts(ids)  # where a new trajectory starts inside this chunk
            if buf is None:
                buf, starts = table, np.concatenate(([0], new)).astype(np.int64)
            else:
                offset = buf.num_rows
                if ids[0].as_py() != buf.column(self.id_column)[-1].as_py():
                    new = np.concatenate(([0], new))
                buf = pa.concat_tables([buf, table])
                starts = np.concatenate((starts, new + offset)).astype(np.int64)
            complete = starts.size - 1  # the last trajectory may go on in the next chunk
            if complete >= size:
                k = (complete // size) * size
                cut = int(starts[k])
                yield from self._emit(buf.slice(0, cut), starts[:k], unit, seen)
                buf, starts = buf.slice(cut), starts[k:] - cut
        if buf is not None and buf.num_rows:
            yield from self._emit(buf, starts, unit, seen)

    def _emit(
        self, table: Any, starts: np.ndarray, unit: ReadUnit, seen: set[str]
    ) -> Iterator[TrajectoryBatch]:
        n_rows = table.num_rows
        stops = np.append(starts[1:], n_rows)
        for a in range(0, starts.size, self.batch_trajectories):
            s = starts[a : a + self.batch_trajectories]
            e = stops[a : a + self.batch_trajectories]
            first, last = int(s[0]), int(e[-1])
            yield self._build(table.slice(first, last - first), s - first, e - first, unit, seen)

    def _column(self, table: Any, name: str | None, unit: ReadUnit) -> Any:
        if name is None:
            return None
        if name in table.column_names:
            return table.column(name)
        value = dict(unit.partition).get(name)
        return None if value is None else value

    def _build(
        self, table: Any, starts: np.ndarray, stops: np.ndarray, unit: ReadUnit, seen: set[str]
    ) -> TrajectoryBatch:
        cols = self._columns
        b = starts.size
        lengths = (stops - starts).astype(np.int64)
        flat = np.stack(
            [np.asarray(table.column(c).to_numpy(), dtype=np.float64) for c in cols["coords"]],
            axis=1,
        )
        n_rows = flat.shape[0]
        if cols["time"] is not None and cols["time"] in table.column_names:
            t_flat = np.array(table.column(cols["time"]).to_numpy(), dtype=np.float64)
        else:
            t_flat = (np.arange(n_rows) - np.repeat(starts, lengths)).astype(np.float64)
        ids = _ids_numpy(table.column(self.id_column).take(starts))

        def per_trajectory(name: str | None) -> tuple[np.ndarray | None, np.ndarray | None]:
            column = self._column(table, name, unit)
            if column is None:
                return None, None
            if isinstance(column, str):  # a hive partition value
                return np.full(b, column, dtype=object), None
            values = column.to_numpy(zero_copy_only=False)
            first = values[starts]
            changed = np.flatnonzero(values != np.repeat(first, lengths))
            return first, changed

        labels, label_changed = per_trajectory(cols["label"])
        groups, group_changed = per_trajectory(cols["group"])

        # vectorised checks: a flag per trajectory, the wording only for the flagged ones
        row_bad = ~np.isfinite(flat).all(axis=1) | ~np.isfinite(t_flat)
        step_bad = ~(t_flat[1:] > t_flat[:-1])  # time must increase within a trajectory
        step_bad[starts[1:] - 1] = False  # ... not across the border of two trajectories
        row_bad[1:] |= step_bad
        flagged = np.logical_or.reduceat(row_bad, starts) | (lengths < self.min_samples)
        problems: list[TrajectoryProblem] = []
        for changed, what in ((label_changed, "label"), (group_changed, "group")):
            if changed is not None and changed.size:
                owner = np.searchsorted(starts, changed, side="right") - 1
                for i in np.unique(owner):
                    problems.append(
                        TrajectoryProblem(
                            int(i),
                            f"{what} changes within the trajectory; a trajectory has one {what}",
                            trajectory_id=str(ids[i]),
                            source=unit.path,
                        )
                    )
        fresh = ids.tolist()
        repeated = seen.intersection(fresh)
        if len(set(fresh)) != len(fresh) or repeated:
            counts: dict[str, int] = {}
            for tid in fresh:
                counts[tid] = counts.get(tid, 0) + 1
            bad = repeated | {t for t, c in counts.items() if c > 1}
            for i in np.flatnonzero(np.isin(ids, sorted(bad))):
                problems.append(
                    TrajectoryProblem(
                        int(i),
                        f"the rows of trajectory {ids[i]!r} are not contiguous in {unit.path}: "
                        "sort the data by (trajectory_id, t) or write each trajectory's rows "
                        "together",
                        trajectory_id=str(ids[i]),
                        source=unit.path,
                    )
                )
        seen.update(fresh)
        for i in np.flatnonzero(flagged):
            a, e = int(starts[i]), int(stops[i])
            for p in find_sample_problems(flat[a:e], t_flat[a:e], min_samples=self.min_samples):
                problems.append(
                    dataclasses.replace(
                        p, index=int(i), trajectory_id=str(ids[i]), source=unit.path
                    )
                )
        valid = np.ones(b, dtype=bool)
        valid[np.asarray([p.index for p in problems], dtype=np.int64)] = False
        problems.sort(key=lambda p: p.index)

        # one gather pads the batch (the last sample repeated)
        k = int(lengths.max())
        if bool((lengths == k).all()):  # equal lengths: the rows are the padded batch already
            padded_p, padded_t = flat.reshape(b, k, -1), t_flat.reshape(b, k)
        else:
            take = starts[:, None] + np.minimum(np.arange(k)[None, :], lengths[:, None] - 1)
            padded_p, padded_t = flat[take], t_flat[take]
        return TrajectoryBatch(
            padded_positions=padded_p,
            padded_timestamps=padded_t,
            lengths=lengths,
            ids=ids,
            labels=labels,
            groups=groups,
            valid=valid,
            problems=problems,
            coord_names=list(cols["coords"]),
            source=unit.path,
        )
