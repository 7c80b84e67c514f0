"""Stream a long-format Parquet data set in bounded batches of whole trajectories.

The in-memory path (:func:`~aldmp_torch.datasets.generic.load_long`, a
:class:`~aldmp_torch.datasets.TrajectorySet`) holds every sample at once; this module reads one
record batch at a time and yields :class:`TrajectoryBatch` objects of at most
``batch_trajectories`` whole trajectories, padded only within the batch. The feature
transformers take a batch like a TrajectorySet (it brings its timestamps and lengths), so
features of any number of trajectories are computed with memory bounded by the batch size.

The rules are those of :mod:`~aldmp_torch.datasets.long_format` (one set, worded once)
------------------------------------------------------------------------------------------
- Long format (``docs/data_format.md``): one row per sample, columns ``trajectory_id``, ``t``,
  one column per coordinate, ``label`` and ``subject`` (optional). The coordinate and query
  columns are chosen by :func:`~aldmp_torch.datasets.long_format.choose_columns` (a Parquet
  column holds numbers when its type is numeric; text columns are never coordinates here);
  query columns (``q0, q1, ...``) are not coordinates and are not read.
- ``time_column=None``: no timestamps (uniform sampling with step ``dt``, or the consumer's
  step when ``dt`` is None), as ``load_long``; a named time column that the file lacks is a
  missing column.
- A trajectory's rows are taken in file order (not sorted): times that do not increase are
  reported. The rows of one id that lie in two or more separate blocks of ``min_samples`` rows
  or more are two recordings sharing the id (``Problem.REPEATED_ID``); rows interleaved sample
  by sample are one trajectory. Labels and subjects must be constant within a trajectory
  (``Problem.VALUE_CHANGES``, ``Problem.MISSING_VALUE``). Rows without an id belong to no
  trajectory (:attr:`ParquetTrajectorySource.file_problems`). The samples of each trajectory
  are checked by the one validator,
  :func:`~aldmp_torch.datasets._samples.find_sample_problems`.
- dtypes as ``load_long``'s: float32 coordinate columns give float32 positions, a float32 time
  column float32 timestamps; any other numbers give float64 (per file: the columns of the batch's
  file decide, so a folder mixing float32 and float64 files gives batches of both).
- Trajectories come in order of their first row, files in sorted path order (``**/*.parquet``);
  hive-style partition folders (``label=walk/part-0.parquet``) supply constant columns.
  Unlike ``load_long``, the ids of a folder are not prefixed with the file name: an id found in
  two files is a ``REPEATED_ID`` on each of its parts.

Layout and memory
-----------------
Before reading, :func:`plan_units` reads the id column of every file once (about a tenth of
the decoding work) to learn the layout. A file whose ids are contiguous (each id one block of
rows: sorted by ``(trajectory_id, t)``, or each trajectory's rows written together, as
``TrajectorySet.to_parquet`` does) is streamed with memory bounded by ``read_rows`` and the
batch; a trajectory belongs to the row group that holds its first row, so work is split on
row-group boundaries (several workers, ``--engine ray``, read one large file). A file whose ids
are not contiguous, or that has rows without an id, is read whole (memory of that file) and its
rows grouped by id: sort such data for bounded memory. The writer's other choices
(compression snappy/none/lz4, dictionary pages for the float columns or not) made no
difference to the reading rate beyond this machine's noise (measured); pyarrow's defaults do.
The columns decode into :func:`read_memory_pool` (jemalloc where pyarrow has it), which reuses
the buffers of one batch for the next instead of faulting in fresh memory.

A bad trajectory is kept in its batch with ``valid=False`` and its problems, so that the caller
decides (raise, skip, mark); :func:`apply_policy` (re-exported from the loaders) is
``load_long``'s ``on_error`` policy for a reader that collected them. The checks are vectorised over all rows of a batch; only flagged
trajectories go through the per-trajectory functions that word their problems.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import os
import queue
import sys
import threading
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from aldmp_torch.datasets._gather import put_rows, run_starts_reference
from aldmp_torch.datasets._gather import run_starts as runs_of
from aldmp_torch.datasets._parquet import unreadable
from aldmp_torch.datasets._report import apply_policy
from aldmp_torch.datasets._samples import find_sample_problems
from aldmp_torch.datasets.long_format import (
    choose_columns,
    missing_columns_reason,
    no_id_problem,
    per_trajectory_value,
    repeated_id,
)
from aldmp_torch.errors import ConfigError, DataError, TrajectoryProblem
from aldmp_torch.problems import Problem

if TYPE_CHECKING:  # torch only in to_padded: planning (a Ray driver) imports none
    import torch

__all__ = [
    "TrajectoryBatch",
    "ReadUnit",
    "ParquetTrajectorySource",
    "plan_units",
    "prefetch",
    "read_memory_pool",
    "apply_policy",
]

PathLike = str | os.PathLike

_ROW0 = 1  # Parquet rows are numbered from 1 in problems, as in load_long


@dataclass
class TrajectoryBatch:
    """Whole trajectories of one read batch, padded to the longest of them.

    Accepted by the feature transformers wherever a TrajectorySet is (``to_padded``), without
    building one array per trajectory.

    Attributes
    ----------
    padded_positions : ndarray, shape (B, K, d)
        Padding repeats the last sample. The dtype follows the data, as ``load_long``'s:
        float32 when every coordinate column of the batch's file is float32, else float64.
    padded_timestamps : ndarray, shape (B, K), or None
        None for data without a time column and without ``dt`` (the consumer's step applies);
        ``k * dt`` (float64) for data without a time column and a ``dt``. float32 for a float32
        time column, else float64.
    lengths : ndarray of int64, shape (B,)
    ids : ndarray of object (str), shape (B,)
    labels, groups : ndarray, shape (B,), or None
    valid : ndarray of bool, shape (B,)
        False for trajectories with a problem (their samples are still in the arrays).
    problems : list of TrajectoryProblem
        ``index`` is the position in this batch; ``row`` the 1-based row in ``source``.
    coord_names : list of str
    source : str
        File the batch was read from.
    """

    padded_positions: np.ndarray
    padded_timestamps: np.ndarray | None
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
        self,
        dtype: torch.dtype | None = None,
        device: torch.device | str | None = None,
        time_dtype: torch.dtype | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor]:
        """``positions (B, K, d)``, ``timestamps (B, K)`` or None, ``lengths (B,)`` as tensors
        in ``dtype`` (None: float64; ``time_dtype``, default ``dtype``: the timestamps' dtype).
        Positions already in ``dtype`` on the CPU are a view of the batch's buffer, not a copy."""
        import torch

        dtype = torch.float64 if dtype is None else dtype
        pos = torch.from_numpy(self.padded_positions).to(dtype=dtype, device=device)
        tim = None
        if self.padded_timestamps is not None:
            tim = torch.from_numpy(self.padded_timestamps).to(
                dtype=dtype if time_dtype is None else time_dtype, device=device
            )
        return pos, tim, torch.from_numpy(self.lengths).to(device=device)

    def select(self, mask: np.ndarray) -> TrajectoryBatch:
        """The trajectories where ``mask`` is True (problems re-indexed)."""
        index = np.flatnonzero(mask)
        new = {int(old): i for i, old in enumerate(index)}
        k = int(self.lengths[index].max()) if index.size else 0
        times = self.padded_timestamps
        return TrajectoryBatch(
            self.padded_positions[index, :k],
            None if times is None else times[index, :k],
            self.lengths[index],
            self.ids[index],
            None if self.labels is None else self.labels[index],
            None if self.groups is None else self.groups[index],
            self.valid[index],
            [dataclasses.replace(p, index=new[p.index]) for p in self.problems if p.index in new],
            list(self.coord_names),
            self.source,
        )


@dataclass(frozen=True)
class ReadUnit:
    """Trajectories whose first row lies in row groups ``[first_group, stop_group)`` of a file.

    ``partition`` holds hive partition values (column -> value) of the file's folders.
    ``grouped``: the file's ids are not contiguous (or some rows have no id), so the unit is the
    whole file, read at once and grouped by id. ``repeated``: ids that other files use too, with
    the blocks of rows that use them (``(id, n_blocks, blocks)``).
    """

    path: str
    first_group: int
    stop_group: int
    n_rows: int
    partition: tuple[tuple[str, str], ...] = ()
    grouped: bool = False
    repeated: tuple[tuple[str, int, str], ...] = ()


# ------------------------------------------------------------------------------ arrow helpers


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


def _read_footer(path: str | Path) -> tuple[Any, Any]:
    """The Parquet metadata and Arrow schema of a file (one read of its footer)."""
    import pyarrow.parquet as pq

    try:
        file = pq.ParquetFile(path)
        return file.metadata, file.schema_arrow
    except Exception as exc:  # pyarrow raises several types for unreadable files
        raise unreadable(path, exc) from exc


@functools.lru_cache(maxsize=1)
def read_memory_pool() -> Any:
    """The arrow memory pool the reader decodes into.

    jemalloc where this pyarrow has it, else pyarrow's default pool; pyarrow's default when
    the user chose one with ``ARROW_DEFAULT_MEMORY_POOL``. The reader decodes a few hundred MB
    a second into buffers that live for one batch. With pyarrow's default pool (mimalloc) on
    this machine, its arenas are advised for transparent huge pages and fresh 2 MB pages kept
    faulting in: 210-290 huge-page faults and 2.5-4.7 s of system CPU for ``write_features`` on
    250,000 trajectories of 200 x 3 (one file of ``scripts/bench_streaming.py``'s data; the page
    zeroing of a virtual machine), against about 60 faults and 0.3 s with jemalloc, which reuses
    the freed buffers in 4 KB pages (``/proc/vmstat`` ``thp_fault_alloc`` counted around each
    run; ``reports/streaming.md``, session 8).
    """
    import pyarrow as pa

    if (
        not os.environ.get("ARROW_DEFAULT_MEMORY_POOL")
        and "jemalloc" in getattr(pa, "supported_memory_backends", lambda: [])()
    ):
        try:
            return pa.jemalloc_memory_pool()
        except NotImplementedError:  # a build without it
            pass
    return pa.default_memory_pool()


def _scan(
    path: str | Path,
    row_groups: Sequence[int],
    columns: Sequence[str],
    batch_rows: int,
    schema: Any,
) -> Iterator[Any]:
    """Record batches of ``columns`` of row groups ``row_groups`` of a file, in row order.

    Text columns come as dictionary codes, the file is memory-mapped (several times faster
    than buffered reads of local files, measured) and the buffers come from
    :func:`read_memory_pool` (a dataset fragment: pyarrow's reader that takes a pool).

    Row order is checked, not assumed: pyarrow's ``make_fragment`` takes its ``row_groups``
    through a Python ``set`` and reads them in the set's order (pyarrow 26: groups 6, 7, 8 come
    as 8, 6, 7), which would pair one row group's ids with another's samples. Where the
    fragment's order is not the order asked for, each row group is read by a fragment of its
    own, in order.
    """
    import pyarrow as pa
    import pyarrow.dataset as ds
    import pyarrow.fs as pafs

    text = [
        n
        for n in columns
        if pa.types.is_string(schema.field(n).type)
        or pa.types.is_large_string(schema.field(n).type)
    ]
    groups = [int(g) for g in row_groups]
    try:
        fmt = ds.ParquetFileFormat(read_options=ds.ParquetReadOptions(dictionary_columns=text))
        filesystem = pafs.LocalFileSystem(use_mmap=True)
        fragment = fmt.make_fragment(str(path), filesystem=filesystem, row_groups=groups)
        fragments = [fragment]
        if len(groups) > 1 and [g.id for g in fragment.row_groups] != groups:
            fragments = [
                fmt.make_fragment(str(path), filesystem=filesystem, row_groups=[g]) for g in groups
            ]
        for part in fragments:
            yield from part.to_batches(
                columns=list(columns),
                batch_size=batch_rows,
                batch_readahead=1,  # the caller prefetches one more: memory stays a few batches
                fragment_readahead=1,
                memory_pool=read_memory_pool(),
            )
    except Exception as exc:  # pyarrow raises several types for unreadable files
        raise unreadable(path, exc) from exc


def _single(column: Any) -> Any:
    """One ``pyarrow.Array`` of a chunked column (dictionaries unified)."""
    import pyarrow as pa

    if isinstance(column, pa.ChunkedArray):
        if column.num_chunks == 1:
            return column.chunk(0)
        if pa.types.is_dictionary(column.type):
            column = column.unify_dictionaries()
        return column.combine_chunks()
    return column


def _codes(column: Any) -> tuple[np.ndarray, Any]:
    """Integer codes of a column: equal codes exactly where the values are equal, -1 for null.

    Returns ``(codes, values)``: ``values`` is the array the codes index (a dictionary), or None
    when the codes are the values themselves (integers without nulls).
    """
    import pyarrow as pa
    import pyarrow.compute as pc

    array = _single(column)
    if array.null_count == 0 and (
        pa.types.is_integer(array.type) or pa.types.is_boolean(array.type)
    ):
        return np.asarray(array.to_numpy(zero_copy_only=False)).astype(np.int64, copy=False), None
    if not pa.types.is_dictionary(array.type):
        array = pc.dictionary_encode(array)
    dictionary = array.dictionary
    indices = array.indices if array.null_count == 0 else array.indices.fill_null(-1)
    codes = np.asarray(indices.to_numpy())  # arrow's int32 buffer, not copied
    if codes.dtype.kind != "i":
        codes = codes.astype(np.int64)
    if not _distinct(dictionary):  # one value listed twice
        unique = pc.unique(dictionary)
        remap = np.asarray(pc.index_in(dictionary, value_set=unique).to_numpy(), dtype=np.int64)
        codes = np.where(codes >= 0, remap[np.maximum(codes, 0)], -1)
        dictionary = unique
    return codes, dictionary


def _distinct(values: Any) -> bool:
    """Whether no value of an arrow array (without nulls) is listed twice: values that rise
    strictly (sorted ids' dictionaries) by one comparison pass, else by a distinct count."""
    import pyarrow.compute as pc

    if len(values) < 2:
        return True
    if values.null_count == 0 and pc.all(pc.less(values[:-1], values[1:])).as_py():
        return True
    return pc.count_distinct(values).as_py() == len(values)


def _integer_chunks(column: Any) -> list[np.ndarray] | None:
    """The non-empty chunks of an integer or boolean column without nulls as int64 numpy
    arrays (views of arrow's buffers for int64), the codes :func:`_codes` would give; None
    for any other column."""
    import pyarrow as pa

    if column.null_count or not (
        pa.types.is_integer(column.type) or pa.types.is_boolean(column.type)
    ):
        return None
    chunks = column.chunks if isinstance(column, pa.ChunkedArray) else [column]
    return [
        np.asarray(c.to_numpy(zero_copy_only=False)).astype(np.int64, copy=False)
        for c in chunks
        if len(c)
    ]


def _changes_and_firsts(chunks: Sequence[np.ndarray], starts: np.ndarray) -> tuple[Any, Any]:
    """Rows whose value differs from the row before within a trajectory, and each
    trajectory's first value, of a column given as consecutive chunks (``starts``: the
    trajectories' first rows, rising from 0). What ``_build`` computes from the merged codes
    of :func:`_codes`, without merging the chunks (a copy of the column every batch)."""
    changes, row, last = [], 0, None
    bounds = np.zeros(len(chunks) + 1, dtype=np.int64)
    for c, values in enumerate(chunks):
        if last is not None and values[0] != last:
            changes.append(np.array([row]))
        changes.append(runs_of(values)[1:] + row)  # the rows r with values[r] != values[r - 1]
        last, row = values[-1], row + values.shape[0]
        bounds[c + 1] = row
    found = np.concatenate(changes) if changes else np.zeros(0, np.int64)
    if found.size:  # the first row of a trajectory is no change within it
        at = np.minimum(np.searchsorted(starts, found), starts.size - 1)
        found = found[starts[at] != found]
    which = np.searchsorted(bounds, starts, side="right") - 1
    firsts = np.empty(starts.shape[0], dtype=np.int64)
    for c, values in enumerate(chunks):
        mine = which == c
        firsts[mine] = values[starts[mine] - bounds[c]]
    return found, firsts


def _values(codes: np.ndarray, values: Any) -> np.ndarray:
    """The values of ``codes`` (from :func:`_codes`) as a numpy array (None where null)."""
    import pyarrow as pa

    if values is None:
        return codes
    taken = values.take(pa.array(codes, mask=codes < 0))
    if pa.types.is_integer(taken.type) and taken.null_count == 0:
        return np.asarray(taken.to_numpy())
    return np.asarray(taken.to_numpy(zero_copy_only=False), dtype=object)


def _id_text(codes: np.ndarray, values: Any) -> np.ndarray:
    """Ids as strings (object array), as ``load_long`` writes them."""
    import pyarrow as pa
    import pyarrow.compute as pc

    if values is None:
        return codes.astype(str).astype(object)
    taken = values.take(pa.array(codes))
    if not (pa.types.is_string(taken.type) or pa.types.is_large_string(taken.type)):
        taken = pc.cast(taken, pa.string())
    return np.asarray(taken.to_numpy(zero_copy_only=False), dtype=object)


def _positions_dtype(dtype: Any) -> np.dtype | None:
    """``positions_dtype`` of :class:`ParquetTrajectorySource` as a numpy dtype (or None)."""
    if dtype is None:
        return None
    try:
        out = np.dtype(dtype)
    except TypeError:
        out = None
    if out not in (np.float32, np.float64):
        raise ConfigError(f"positions_dtype must be None, 'float32' or 'float64', got {dtype!r}")
    return out


def _float_dtype(table: Any, names: Sequence[str]) -> np.dtype:
    """The dtype of the padded array of columns ``names``, as ``load_long`` gives it: float32
    when every column is float32 (float32 stays float32), else float64 (float64, integers)."""
    import pyarrow as pa

    single = all(pa.types.is_float32(table.schema.field(name).type) for name in names)
    return np.dtype(np.float32 if single else np.float64)


def _scatter(column: Any, out: np.ndarray, dest: np.ndarray | None) -> None:
    """Write a numeric column into ``out`` (nulls NaN), chunk by chunk, without merging chunks.

    Row ``r`` of the column goes to ``out[r]`` (``dest`` None) or ``out[dest[r]]``; each chunk
    is read as a numpy view of arrow's buffer where arrow allows it (one copy in all).
    """
    import pyarrow as pa

    chunks = column.chunks if isinstance(column, pa.ChunkedArray) else [column]
    row = 0
    for chunk in chunks:
        n = len(chunk)
        if n == 0:
            continue
        if chunk.null_count:
            chunk = chunk.cast(pa.float64()).fill_null(np.nan)
        values = chunk.to_numpy(zero_copy_only=False)
        if dest is None:
            out[row : row + n] = values
        else:
            out[dest[row : row + n]] = values
        row += n


def _flag_bad(padded: np.ndarray, padded_t: np.ndarray | None, lengths: np.ndarray) -> set[int]:
    """Trajectories (batch positions) with a non-finite value, or times that do not rise."""
    flagged: set[int] = set()
    bad = ~np.isfinite(padded)
    if bad.any():
        flagged.update(np.unique(np.nonzero(bad)[0]).tolist())
    if padded_t is not None:
        bad = ~np.isfinite(padded_t)
        if bad.any():
            flagged.update(np.unique(np.nonzero(bad)[0]).tolist())
        rising = padded_t[:, 1:] > padded_t[:, :-1]  # False for NaN too
        pad_i, pad_s = np.nonzero(np.arange(padded_t.shape[1])[None, :] >= lengths[:, None])
        rising[pad_i, pad_s - 1] = True  # steps into the padding (not checked)
        if not rising.all():
            flagged.update(np.unique(np.nonzero(~rising)[0]).tolist())
    return flagged


def _fill_reference(
    table: Any,
    cols: dict[str, Any],
    padded: np.ndarray,
    padded_t: np.ndarray | None,
    starts: np.ndarray,
    lengths: np.ndarray,
) -> set[int]:
    """Write the batch's rows into the padded arrays with numpy, one scatter per column, pad
    by repeating each trajectory's last sample, and return the trajectories that fail the
    value checks (:func:`_flag_bad`). The reference of :func:`_fill`."""
    b, k, d = padded.shape
    n_rows = int(lengths.sum())
    equal = bool((lengths == k).all())
    dest = None if equal else np.arange(n_rows) + np.repeat(np.arange(b) * k - starts, lengths)
    pad_i, pad_s = np.nonzero(np.arange(k)[None, :] >= lengths[:, None])
    flat = padded.reshape(b * k, d)
    for j, name in enumerate(cols["coords"]):
        _scatter(table.column(name), flat[:, j], dest)
    padded[pad_i, pad_s] = padded[pad_i, lengths[pad_i] - 1]
    if padded_t is not None:
        _scatter(table.column(cols["time"]), padded_t.reshape(b * k), dest)
        padded_t[pad_i, pad_s] = padded_t[pad_i, lengths[pad_i] - 1]
    return _flag_bad(padded, padded_t, lengths)


def _numbers(chunk: Any) -> np.ndarray:
    """One chunk of a numeric column as a float32/float64 numpy array (nulls NaN), a view of
    arrow's buffer where arrow allows it."""
    import pyarrow as pa

    if chunk.null_count:
        chunk = chunk.cast(pa.float64()).fill_null(np.nan)
    values = chunk.to_numpy(zero_copy_only=False)
    if values.dtype not in (np.float32, np.float64):
        values = values.astype(np.float64)
    return values


def _put_columns(
    table: Any,
    names: Sequence[str],
    out: np.ndarray,
    j: int,
    starts: np.ndarray,
    lengths: np.ndarray,
    rising: bool = False,
) -> tuple[bool, bool]:
    """Columns ``names`` (up to 3) into ``out[:, :, j:]``, chunk by chunk, one pass each;
    whether every value was finite and (``rising``) whether the first column rises."""
    chunked = [table.column(name).chunks for name in names]
    sizes = [[len(c) for c in chunks] for chunks in chunked]
    if any(s != sizes[0] for s in sizes[1:]):  # chunked differently: one column at a time
        parts = [_put_columns(table, [n], out, j + i, starts, lengths) for i, n in enumerate(names)]
        return all(f for f, _ in parts), True
    finite, increasing, row = True, True, 0
    for chunks in zip(*chunked, strict=True):
        n = len(chunks[0])
        if n == 0:
            continue
        f, up = put_rows([_numbers(c) for c in chunks], j, out, starts, lengths, row, rising)
        finite, increasing, row = finite and f, increasing and up, row + n
    return finite, increasing


def _fill_checked(
    table: Any,
    cols: dict[str, Any],
    padded: np.ndarray,
    padded_t: np.ndarray | None,
    starts: np.ndarray,
    lengths: np.ndarray,
) -> bool:
    """The batch's rows into the padded arrays by the one-pass kernel
    (:func:`~._gather.put_rows`), three columns a pass, padded on the way; True when every
    value is finite and the times rise (checked on the columns' own values, before any cast
    to the dtype of ``padded``)."""
    starts = np.ascontiguousarray(starts, dtype=np.int64)
    lengths = np.ascontiguousarray(lengths, dtype=np.int64)
    coords = list(cols["coords"])
    finite = True
    for j in range(0, len(coords), 3):
        finite = _put_columns(table, coords[j : j + 3], padded, j, starts, lengths)[0] and finite
    increasing = True
    if padded_t is not None:
        t_finite, increasing = _put_columns(
            table, [cols["time"]], padded_t[:, :, None], 0, starts, lengths, rising=True
        )
        finite = finite and t_finite
    return finite and increasing


def _fill(
    table: Any,
    cols: dict[str, Any],
    padded: np.ndarray,
    padded_t: np.ndarray | None,
    starts: np.ndarray,
    lengths: np.ndarray,
) -> set[int]:
    """:func:`_fill_reference` by the one-pass kernel (:func:`_fill_checked`): its flags prove
    good data good, and only a batch that fails them goes through :func:`_flag_bad` to find
    the trajectories."""
    if _fill_checked(table, cols, padded, padded_t, starts, lengths):
        return set()
    return _flag_bad(padded, padded_t, lengths)


def prefetch(
    items: Iterator[Any], depth: int = 1, name: str = "aldmp-parquet-prefetch"
) -> Iterator[Any]:
    """The items of ``items``, produced by a background thread up to ``depth`` items ahead.

    Parquet decoding releases the GIL, so the next record batch is decoded while the caller
    builds the current one (on two cores the loader's time is then about the larger of the
    two, not their sum); ``aldmp-features`` chains two of them (batches, fits). At most
    ``depth`` items wait in the queue (bounded memory). Errors of ``items`` are raised here;
    closing this generator stops the thread (after the item it is producing) and closes
    ``items``.
    """
    channel: queue.Queue[tuple[bool, Any]] = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(entry: tuple[bool, Any]) -> bool:
        while not stop.is_set():
            try:
                channel.put(entry, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def work() -> None:
        try:
            for item in items:
                if not put((True, item)):
                    return
            put((False, None))
        except BaseException as exc:  # handed to the consumer, raised there
            put((False, exc))
        finally:
            close = getattr(items, "close", None)
            if close is not None:
                close()

    thread = threading.Thread(target=work, name=name, daemon=True)
    thread.start()
    try:
        while True:
            more, item = channel.get()
            if not more:
                if item is not None:
                    raise item
                return
            yield item
    finally:
        stop.set()
        thread.join()


class _Buffers:
    """Buffers for the padded arrays, reused once nothing refers to them any more.

    Fresh memory costs a page fault per page at first write (about a third of the cost of
    writing a batch, measured); a buffer is handed out again only when the pool holds the
    sole reference to it, i.e. when the batch, and every view and tensor
    (``torch.from_numpy``) made of its arrays, is gone. A consumer may therefore keep any
    batch for as long as it likes: a kept batch's memory is never reused.

    ``slots``: buffers kept. A pipeline holds a few batches at once (the one being built, those
    queued for the fits, the one being fitted), each with a positions and a timestamps buffer:
    with fewer slots than that, every batch would get fresh memory.
    """

    def __init__(self, slots: int = 16) -> None:
        self._pool: list[np.ndarray] = []
        self._slots = slots

    def _free(self, i: int) -> bool:
        # the pool's reference and getrefcount's argument only: no batch, view or tensor (and
        # no local name of the caller: one would count as a third reference)
        return sys.getrefcount(self._pool[i]) <= 2

    def take(self, shape: tuple[int, ...], dtype: np.dtype | type = np.float64) -> np.ndarray:
        size = int(np.prod(shape))
        dtype = np.dtype(dtype)
        for i in range(len(self._pool)):
            if self._pool[i].dtype == dtype and self._pool[i].size >= size and self._free(i):
                return self._pool[i][:size].reshape(shape)
        fresh = np.empty(size, dtype=dtype)
        if len(self._pool) >= self._slots:
            # drop a free one (too small), else one a consumer keeps (it owns that one now)
            free = [i for i in range(len(self._pool)) if self._free(i)]
            del self._pool[free[0] if free else 0]
        self._pool.append(fresh)
        return fresh.reshape(shape)


# ------------------------------------------------------------------------------ planning


@dataclass
class _FileLayout:
    """What the id column of one file says: its blocks of rows (runs of one id)."""

    path: Path
    run_ids: Any  # pyarrow string array: the id of each run (null: rows without id)
    run_starts: np.ndarray  # first row (0-based) of each run
    run_lengths: np.ndarray
    footer: tuple[Any, Any] | None = None  # the file's Parquet metadata and Arrow schema

    @property
    def grouped(self) -> bool:
        import pyarrow.compute as pc

        if self.run_ids.null_count:
            return True
        return pc.count_distinct(self.run_ids).as_py() != len(self.run_ids)


def _layout(
    path: Path,
    id_column: str,
    groups: range | None = None,
    footer: tuple[Any, Any] | None = None,
) -> _FileLayout:
    """Read the id column of a file (or of row groups ``groups``) once: the runs of equal ids.

    Vectorised over the rows; ``run_starts`` are rows of the file. ``footer``: the file's
    metadata and schema if already read.
    """
    import pyarrow as pa
    import pyarrow.compute as pc

    footer = meta, schema = footer or _read_footer(path)
    if id_column not in schema.names:
        raise DataError(f"{path}: " + missing_columns_reason([id_column], schema.names))
    groups = range(meta.num_row_groups) if groups is None else groups
    offset = sum(meta.row_group(g).num_rows for g in range(groups.start))
    ids, starts, lengths = [], [], []
    if len(groups):
        for batch in _scan(path, groups, [id_column], 1 << 22, schema):
            chunk = batch.column(0)
            n = len(chunk)
            if n == 0:
                continue
            codes, values = _codes(chunk)
            first = run_starts_reference(codes)  # numpy: planning loads no compiled code
            if values is None:
                run = pa.array(codes[first])
            else:
                run = values.take(pa.array(codes[first], mask=codes[first] < 0))
            ids.append(run if pa.types.is_string(run.type) else pc.cast(run, pa.string()))
            starts.append(first + offset)
            lengths.append(np.diff(np.append(first, n)))
            offset += n
    if not ids:
        return _FileLayout(
            path, pa.array([], pa.string()), np.zeros(0, np.int64), np.zeros(0), footer
        )
    run_ids = pa.concat_arrays(ids)
    run_starts = np.concatenate(starts).astype(np.int64)
    run_lengths = np.concatenate(lengths).astype(np.int64)
    # runs cut by a chunk or row-group border are one run
    same = pc.fill_null(pc.equal(run_ids[1:], run_ids[:-1]), False).to_numpy(zero_copy_only=False)
    both_null = (
        run_ids.is_null().to_numpy(zero_copy_only=False)[1:]
        & run_ids.is_null().to_numpy(zero_copy_only=False)[:-1]
    )
    keep = np.concatenate(([True], ~(same | both_null)))
    if not keep.all():
        head = np.flatnonzero(keep)
        run_lengths = np.add.reduceat(run_lengths, head)
        run_starts, run_ids = run_starts[head], run_ids.filter(pa.array(keep))
    return _FileLayout(path, run_ids, run_starts, run_lengths, footer)


def _shared_ids(layouts: Sequence[_FileLayout]) -> dict[str, dict[str, tuple[int, str]]]:
    """Ids used by two or more files: ``{path: {id: (n_blocks, blocks)}}`` (usually empty)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    if len(layouts) < 2:
        return {}
    uniques = [pc.unique(layout.run_ids.drop_null()) for layout in layouts]
    counts = pc.value_counts(pa.concat_arrays(uniques))
    shared = counts.field("values").filter(pc.greater(counts.field("counts"), 1))
    if len(shared) == 0:
        return {}
    blocks: dict[str, list[str]] = {}
    for layout in layouts:
        hit = np.flatnonzero(pc.is_in(layout.run_ids, value_set=shared).to_numpy(False))
        for r in hit:
            a = int(layout.run_starts[r]) + _ROW0
            b = a + int(layout.run_lengths[r]) - 1
            tid = layout.run_ids[int(r)].as_py()
            blocks.setdefault(tid, []).append(f"{layout.path.name} rows {a}-{b}")
    out: dict[str, dict[str, tuple[int, str]]] = {}
    for layout in layouts:
        hit = pc.is_in(layout.run_ids, value_set=shared)
        for tid in set(layout.run_ids.filter(hit).to_pylist()):
            out.setdefault(str(layout.path), {})[tid] = (
                len(blocks[tid]),
                ", ".join(blocks[tid][:4]) + (", ..." if len(blocks[tid]) > 4 else ""),
            )
    return out


def _all_runs_unique(layouts: Sequence[_FileLayout]) -> bool:
    """Whether every block of rows of every file has its own id (and none lacks one).

    Sorted data in one comparison pass, without hashing: the run ids of each file rise strictly
    and the files' ranges of ids do not overlap (byte order, which is code point order in
    UTF-8). Otherwise one count of the distinct ids of all files (0.5 s for 10^6 ids here).
    """
    import pyarrow as pa
    import pyarrow.compute as pc

    if any(layout.run_ids.null_count for layout in layouts):
        return False
    ranges = []
    for layout in layouts:
        ids = layout.run_ids
        if len(ids) == 0:
            continue
        if len(ids) > 1 and not pc.all(pc.less(ids[:-1], ids[1:])).as_py():
            break
        ranges.append((ids[0].as_py(), ids[-1].as_py()))
    else:
        ranges.sort()
        if all(a[1] < b[0] for a, b in zip(ranges[:-1], ranges[1:], strict=True)):
            return True
    every = pa.concat_arrays([layout.run_ids for layout in layouts])
    return pc.count_distinct(every).as_py() == len(every)


def _plan(
    path: PathLike, rows_per_unit: int, id_column: str
) -> tuple[list[ReadUnit], list[TrajectoryProblem], dict[str, _FileLayout]]:
    root = Path(path).expanduser()
    files = _list_parquet(root)
    if len(files) > 1:  # pyarrow decodes without the GIL: the files' id columns in parallel
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(min(len(files), os.cpu_count() or 1)) as pool:
            layouts = list(pool.map(lambda f: _layout(f, id_column), files))
    else:
        layouts = [_layout(f, id_column) for f in files]
    # the usual case in one pass: every block of rows has its own id (no file grouped, no id
    # shared between files); else the per-file checks below find which
    unique = _all_runs_unique(layouts)
    shared = {} if unique else _shared_ids(layouts)
    units: list[ReadUnit] = []
    problems: list[TrajectoryProblem] = []
    for f, layout in zip(files, layouts, strict=True):
        meta = (layout.footer or _read_footer(f))[0]
        part = _partition(f, root)
        repeated = tuple(sorted((k, *v) for k, v in shared.get(str(f), {}).items()))
        null_runs = np.flatnonzero(layout.run_ids.is_null().to_numpy(zero_copy_only=False))
        if null_runs.size:
            rows = np.concatenate(
                [
                    np.arange(layout.run_starts[r], layout.run_starts[r] + layout.run_lengths[r])
                    for r in null_runs
                ]
            )
            problem = no_id_problem(rows, id_column, str(f), _ROW0)
            if problem is not None:
                problems.append(problem)
        if not unique and layout.grouped:  # read whole: ids not contiguous, or rows without id
            units.append(
                ReadUnit(str(f), 0, meta.num_row_groups, meta.num_rows, part, True, repeated)
            )
            continue
        start, rows_in = 0, 0
        for g in range(meta.num_row_groups):
            rows_in += meta.row_group(g).num_rows
            if rows_in >= rows_per_unit or g == meta.num_row_groups - 1:
                units.append(ReadUnit(str(f), start, g + 1, rows_in, part, False, repeated))
                start, rows_in = g + 1, 0
    return units, problems, {str(f): layout for f, layout in zip(files, layouts, strict=True)}


def _merged(units: Sequence[ReadUnit]) -> Iterator[ReadUnit]:
    """``units`` with each run of consecutive units of one contiguous file (row groups that
    follow each other) joined into one unit: the same trajectories, in the same order."""
    current: ReadUnit | None = None
    for unit in units:
        if (
            current is not None
            and not unit.grouped
            and not current.grouped
            and unit.path == current.path
            and unit.first_group == current.stop_group
            and (unit.partition, unit.repeated) == (current.partition, current.repeated)
        ):
            current = dataclasses.replace(
                current, stop_group=unit.stop_group, n_rows=current.n_rows + unit.n_rows
            )
            continue
        if current is not None:
            yield current
        current = unit
    if current is not None:
        yield current


def plan_units(
    path: PathLike, rows_per_unit: int = 2_000_000, *, id_column: str = "trajectory_id"
) -> list[ReadUnit]:
    """Split a Parquet data set into units of work on row-group boundaries (in file order).

    Reads the id column of every file once to learn its layout (see the module docstring).

    Parameters
    ----------
    path : path-like
        A Parquet file or a folder of them.
    rows_per_unit : int
        Consecutive row groups are merged until a unit holds at least this many rows (a file
        whose ids are not contiguous is one unit).
    id_column : str

    Returns
    -------
    list of ReadUnit
        Processing the units in order reads every trajectory exactly once.
    """
    return _plan(path, rows_per_unit, id_column)[0]


# ------------------------------------------------------------------------------ the source


class ParquetTrajectorySource:
    """Iterate over a long-format Parquet data set in batches of whole trajectories.

    Parameters
    ----------
    path : path-like
        A ``.parquet`` file or a folder of them (see the module docstring for the layout).
    coords : sequence of str, optional
        Coordinate columns in order; None: as ``load_long`` (every numeric column that is not
        the id, time, label, group or a query column, in file order).
    id_column, time_column, label_column, group_column : str or None
        As in :func:`~aldmp_torch.datasets.generic.load_long`: ``time_column=None`` gives no
        timestamps (step ``dt``); missing label/group columns give no labels/groups.
    dt : float, optional
        Sampling step of data without a time column (the timestamps are then ``k * dt``).
    batch_trajectories : int
        At most this many trajectories a batch.
    min_samples : int
        Trajectories with fewer samples are marked invalid (and the block rule of
        ``REPEATED_ID`` counts blocks of at least this many rows).
    read_rows : int
        Rows read from the file at a time (the memory bound together with the batch).
    rows_per_unit : int
        Size of the units of :func:`plan_units` (the split of work between workers).
    positions_dtype : {None, "float32", "float64"}
        dtype of the batches' positions: None follows the data (as ``load_long``); a dtype
        casts them on the way (rounding to nearest, as numpy's and torch's casts do), so that a
        consumer that fits in that dtype gets them without a cast of its own. The checks and
        the problems see the data's own values (a value finite in float64 is no problem of the
        data even where float32 cannot hold it). The timestamps keep the data's dtype. Also a
        settable attribute, read at every batch.
    units : sequence of ReadUnit, optional
        Units already planned (a worker given its share); None plans them from ``path``.

    Attributes
    ----------
    file_problems : list of TrajectoryProblem
        Problems of whole files found while planning (rows without an id).

    Notes
    -----
    The hot path is vectorised: the columns are decoded straight to numpy (text ids and labels
    as dictionary codes), trajectory boundaries come from comparing neighbouring codes, the
    checks are array operations over the padded arrays, and each column is written into the
    padded batch by one scatter straight from arrow's chunks (a batch that spans two record
    batches is never merged first). Only trajectories that fail a check go through the
    per-trajectory functions that word their problems. The next record batch is decoded in a
    background thread while the current batch is built.

    Memory of the batches: the padded arrays' buffers are reused, but only once nothing refers
    to them (the batch, a view of its arrays, a tensor of ``to_padded`` or ``torch.from_numpy``
    all keep them): a consumer may keep any batch as long as it likes and it is never
    overwritten; a consumer that drops each batch after use gets the same memory back (no
    page faults of fresh memory).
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
        dt: float | None = None,
        batch_trajectories: int = 4096,
        min_samples: int = 2,
        read_rows: int = 1_000_000,
        rows_per_unit: int = 2_000_000,
        positions_dtype: str | None = None,
        units: Sequence[ReadUnit] | None = None,
    ) -> None:
        if int(batch_trajectories) < 1:
            raise ConfigError(f"batch_trajectories must be >= 1, got {batch_trajectories}")
        if int(read_rows) < 1 or int(rows_per_unit) < 1:
            raise ConfigError("read_rows and rows_per_unit must be >= 1")
        if dt is not None and not float(dt) > 0:
            raise ConfigError(f"dt must be > 0, got {dt}")
        self.path = Path(path).expanduser()
        self.coords = None if coords is None else [str(c) for c in coords]
        self.id_column = id_column
        self.time_column = time_column
        self.label_column = label_column
        self.group_column = group_column
        self.dt = None if dt is None else float(dt)
        self.batch_trajectories = int(batch_trajectories)
        self.min_samples = int(min_samples)
        self.read_rows = int(read_rows)
        self.rows_per_unit = int(rows_per_unit)
        self.positions_dtype = positions_dtype
        self.file_problems: list[TrajectoryProblem] = []
        self._buffers = _Buffers()  # the padded arrays' memory, reused when released
        self._reference = False  # True: the numpy reference fills the batches (tests)
        self._layouts: dict[str, _FileLayout] = {}  # the id runs of each file, from planning
        self._footers: dict[str, tuple[Any, Any]] = {}  # each file's metadata and schema
        if units is None:
            planned, self.file_problems, self._layouts = _plan(
                self.path, self.rows_per_unit, id_column
            )
            self.units = planned
            self._footers = {p: x.footer for p, x in self._layouts.items() if x.footer}
        else:
            self.units = list(units)
        self.n_rows = sum(u.n_rows for u in self.units)
        self._columns = self._resolve_columns()

    # ------------------------------------------------------------------ schema

    def _resolve_columns(self) -> dict[str, Any]:
        import pyarrow as pa

        if not self.units or self.n_rows == 0:
            raise DataError(f"{self.path}: the data set has no rows")
        schema = self._footer(self.units[0].path)[1]
        names = list(schema.names)
        part_names = [k for k, _ in self.units[0].partition]

        def holds_numbers(name: str) -> bool:
            kind = schema.field(name).type
            return bool(
                pa.types.is_floating(kind)
                or pa.types.is_integer(kind)
                or pa.types.is_boolean(kind)
                or pa.types.is_decimal(kind)
            )

        label = self.label_column if self.label_column in names + part_names else None
        group = self.group_column if self.group_column in names + part_names else None
        coords, _ = choose_columns(
            names,
            holds_numbers,
            id_column=self.id_column,
            time_column=self.time_column,
            label_column=self.label_column,
            group_column=self.group_column,
            coords=self.coords,
            queries=None,
        )
        required = [self.id_column] + ([self.time_column] if self.time_column else []) + coords
        missing = [c for c in required if c not in names]
        if missing:
            raise DataError(f"{self.units[0].path}: " + missing_columns_reason(missing, names))
        if not coords:
            raise DataError(f"{self.units[0].path}: no numeric coordinate columns")
        return {"time": self.time_column, "label": label, "group": group, "coords": coords}

    @property
    def positions_dtype(self) -> np.dtype | None:
        """dtype of the batches' positions (None: the data's; see the class docstring)."""
        return self._positions_dtype

    @positions_dtype.setter
    def positions_dtype(self, dtype: str | np.dtype | None) -> None:
        self._positions_dtype = _positions_dtype(dtype)

    @property
    def coord_names(self) -> list[str]:
        """The coordinate columns read, in order."""
        return list(self._columns["coords"])

    def _read_columns(self, present: Sequence[str]) -> list[str]:
        cols = self._columns
        wanted = [self.id_column, *cols["coords"]]
        wanted += [c for c in (cols["time"], cols["label"], cols["group"]) if c in present]
        return list(dict.fromkeys(wanted))

    # ------------------------------------------------------------------ reading

    def __iter__(self) -> Iterator[TrajectoryBatch]:
        """The batches of every unit in order; consecutive units of one contiguous file are
        read as one (units split the work between workers; read alone, a unit of 10,000
        trajectories ended in a short batch: 300 batches of 10^6 instead of 248)."""
        for unit in _merged(self.units):
            yield from self.iter_unit(unit)

    def iter_unit(self, unit: ReadUnit) -> Iterator[TrajectoryBatch]:
        """The batches of one unit (what one worker of ``--engine ray`` computes)."""
        if unit.grouped:
            yield from self._iter_grouped(unit)
        else:
            yield from self._iter_contiguous(unit)

    def _unit_runs(self, unit: ReadUnit) -> tuple[np.ndarray, np.ndarray, Any]:
        """First rows, lengths and ids of the trajectories of a unit of a contiguous file.

        A trajectory belongs to the unit whose row groups hold its first row. The runs come
        from planning, or (a worker given its unit) from the id column of the unit's row
        groups, the one before it (does its first run go on from there?) and the one after it
        (does its last trajectory end at the border?); more only while the last trajectory
        goes on past what was read (the span read then doubles).
        """

        meta = self._footer(unit.path)[0]
        n_groups = meta.num_row_groups
        bounds = np.concatenate(
            ([0], np.cumsum([meta.row_group(g).num_rows for g in range(n_groups)]))
        )
        lo, hi = int(bounds[unit.first_group]), int(bounds[unit.stop_group])
        layout = self._layouts.get(unit.path)
        if layout is None:
            first = max(0, unit.first_group - 1)
            stop = min(n_groups, unit.stop_group + 1)
            while True:
                layout = _layout(
                    Path(unit.path), self.id_column, range(first, stop), self._footer(unit.path)
                )
                # The unit's last trajectory is whole when a run follows it in what was read, or
                # what was read ends the file. (A trajectory that ends exactly at the unit's
                # border, as in files written a whole number of trajectories a row group, is
                # followed by the next group's first run: one extra row group is enough.)
                owned_last = int(np.searchsorted(layout.run_starts, hi, side="left")) - 1
                if stop >= n_groups or owned_last < layout.run_starts.size - 1:
                    break
                if owned_last < 0 or layout.run_starts[owned_last] < lo:
                    break  # the unit starts no trajectory
                stop = min(n_groups, stop + (stop - first))
        owned = (layout.run_starts >= lo) & (layout.run_starts < hi)
        index = np.flatnonzero(owned)
        if index.size == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), layout.run_ids[:0]
        a, b = int(index[0]), int(index[-1]) + 1
        return layout.run_starts[a:b], layout.run_lengths[a:b], layout.run_ids[a:b]

    def _row_tables(self, unit: ReadUnit, lo: int, hi: int) -> Iterator[tuple[Any, int]]:
        """``(table, first file row)`` of the value columns (no id) for file rows [lo, hi)."""
        import pyarrow as pa

        meta, schema = self._footer(unit.path)
        columns = [c for c in self._read_columns(schema.names) if c != self.id_column]
        bounds = np.concatenate(
            ([0], np.cumsum([meta.row_group(g).num_rows for g in range(meta.num_row_groups)]))
        )
        first = int(np.searchsorted(bounds, lo, side="right")) - 1
        stop = int(np.searchsorted(bounds, hi, side="left"))
        row = int(bounds[first])

        def batches() -> Iterator[Any]:
            # a fresh memory map for every span of about rows_per_unit rows: the pages of a
            # mapped file count in the process's resident memory until it is unmapped (one
            # map over a whole file of 1.3 GB took the peak RSS of aldmp-features on 10^6
            # trajectories from 0.87 to 2.2 GB)
            a = first
            while a < stop:
                b = a + 1
                while b < stop and bounds[b + 1] - bounds[a] <= self.rows_per_unit:
                    b += 1
                yield from _scan(unit.path, range(a, b), columns, self.read_rows, schema)
                a = b

        with contextlib.closing(prefetch(batches())) as stream:  # the next one decodes meanwhile
            for batch in stream:
                a, b = max(lo - row, 0), min(hi - row, batch.num_rows)
                if b > a:
                    yield pa.Table.from_batches([batch.slice(a, b - a)]), row + a
                row += batch.num_rows
                if row >= hi:
                    return

    def _iter_contiguous(self, unit: ReadUnit) -> Iterator[TrajectoryBatch]:
        import pyarrow as pa

        starts, lengths, run_ids = self._unit_runs(unit)
        n = starts.size
        if n == 0:
            return
        ends = starts + lengths
        size = self.batch_trajectories
        pending: list[Any] = []  # tables of rows not yielded yet, from file row buf_row on
        buf_row = buf_end = int(starts[0])
        done = 0  # trajectories yielded
        for table, row in self._row_tables(unit, int(starts[0]), int(ends[-1])):
            pending.append(table)
            buf_end = row + table.num_rows
            while done < n:
                stop = min(done + size, n)
                if ends[stop - 1] > buf_end:  # its last trajectory is not read yet
                    break
                a, e = int(starts[done]), int(ends[stop - 1])
                rows = pa.concat_tables(pending) if len(pending) > 1 else pending[0]
                part = rows.slice(a - buf_row, e - a)
                ids = np.asarray(run_ids[done:stop].to_numpy(zero_copy_only=False), dtype=object)
                yield self._build(part, starts[done:stop] - a, a, unit, {}, ids)
                rest = rows.slice(e - buf_row)
                pending, buf_row, done = ([rest] if rest.num_rows else []), e, stop

    def _iter_grouped(self, unit: ReadUnit) -> Iterator[TrajectoryBatch]:
        """A file whose ids are not contiguous: read whole, rows grouped by id in file order,
        trajectories in order of their first row (as ``load_long``)."""
        import pyarrow as pa

        meta, schema = self._footer(unit.path)
        columns = self._read_columns(schema.names)
        batches = list(
            _scan(unit.path, range(meta.num_row_groups), columns, self.read_rows, schema)
        )
        if not batches:
            return
        table = pa.Table.from_batches(batches)

        codes, id_values = _codes(table.column(self.id_column))
        rows = np.flatnonzero(codes >= 0)  # rows without id belong to no trajectory
        keys = codes[rows]
        _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
        order = np.argsort(first, kind="stable")
        rank = np.empty_like(order)
        rank[order] = np.arange(order.size)
        traj = rank[inverse.ravel()]
        grouped = rows[np.argsort(traj, kind="stable")]  # rows of each trajectory, file order
        counts = np.bincount(traj, minlength=order.size)
        starts = np.concatenate(([0], np.cumsum(counts)[:-1])).astype(np.int64)
        # the blocks rule of load_long, for the ids whose rows are not one block
        is_start = np.zeros(grouped.size, dtype=bool)
        is_start[starts] = True
        breaks = np.flatnonzero((np.diff(grouped) != 1) & ~is_start[1:]) + 1
        known: dict[int, list[TrajectoryProblem]] = {}
        for i in np.unique(np.searchsorted(starts, breaks, side="right") - 1):
            a = int(starts[i])
            problem = repeated_id(grouped[a : a + int(counts[i])], _ROW0, self.min_samples)
            if problem is not None:
                known[int(i)] = [problem]
        ordered = table.take(pa.array(grouped))
        size = self.batch_trajectories
        for a in range(0, starts.size, size):
            s = starts[a : a + size]
            first_row = int(s[0])
            last_row = int(starts[a + size]) if a + size < starts.size else int(grouped.size)
            part = ordered.slice(first_row, last_row - first_row)
            yield self._build(
                part,
                s - first_row,
                grouped[first_row:last_row],
                unit,
                {i - a: p for i, p in known.items() if a <= i < a + size},
                _id_text(codes[grouped[s]], id_values),
            )

    def _footer(self, path: str) -> tuple[Any, Any]:
        """The Parquet metadata and Arrow schema of ``path``, read once (not for every unit:
        reading them took 1 ms)."""
        footer = self._footers.get(path)
        if footer is None:
            footer = self._footers[path] = _read_footer(path)
        return footer

    def _column(self, table: Any, name: str | None, unit: ReadUnit) -> Any:
        if name is None:
            return None
        if name in table.column_names:
            return table.column(name)
        return dict(unit.partition).get(name)

    def _build(
        self,
        table: Any,
        starts: np.ndarray,
        file_rows: int | np.ndarray,
        unit: ReadUnit,
        known: dict[int, list[TrajectoryProblem]],
        ids: np.ndarray,
    ) -> TrajectoryBatch:
        """One batch from the rows of whole trajectories (``starts``: their first rows).

        ``file_rows``: the 0-based file row of the table's first row (rows in file order), or
        of every table row (grouped files); ``known``: problems found on the way (by batch
        position); ``ids``: the trajectories' ids (str).
        """
        cols = self._columns
        n_rows, b = table.num_rows, starts.size
        lengths = np.diff(np.append(starts, n_rows)).astype(np.int64)
        k = int(lengths.max())
        inner = starts[1:] - 1  # steps between two trajectories (label/subject codes)
        d = len(cols["coords"])
        data_dtype = _float_dtype(table, cols["coords"])
        padded = self._buffers.take((b, k, d), self.positions_dtype or data_dtype)
        padded_t = None
        if cols["time"] is not None:
            padded_t = self._buffers.take((b, k), _float_dtype(table, [cols["time"]]))
        fill = _fill_reference if self._reference else _fill
        flagged: set[int] = set(known)
        # the positions in the data's own dtype, where the checks and problems see the values
        # (a value finite in float64 may not be in float32); None: not built (cast, all good)
        exact: np.ndarray | None = padded
        if padded.dtype != data_dtype:
            exact = None
            if self._reference or not _fill_checked(table, cols, padded, padded_t, starts, lengths):
                exact = np.empty((b, k, d), data_dtype)
                flagged.update(fill(table, cols, exact, padded_t, starts, lengths))
                with np.errstate(over="ignore"):  # rounds to nearest (inf beyond), as torch's .to
                    np.copyto(padded, exact, casting="unsafe")
        else:
            flagged.update(fill(table, cols, padded, padded_t, starts, lengths))
        if padded_t is None and self.dt is not None:
            padded_t = np.minimum(np.arange(k)[None, :], lengths[:, None] - 1) * self.dt

        flag_rows: list[np.ndarray] = []
        per_trajectory: dict[str, Any] = {}  # (codes, dictionary), a column, or None
        values_of: dict[str, np.ndarray | None] = {}
        for what, name in (("label", cols["label"]), ("subject", cols["group"])):
            column = self._column(table, name, unit)
            if column is None:
                values_of[what] = per_trajectory[what] = None
                continue
            if isinstance(column, str):  # a hive partition value
                values_of[what] = np.full(b, column, dtype=object)
                per_trajectory[what] = None
                continue
            chunks = None if self._reference else _integer_chunks(column)
            if chunks is not None:  # integers without nulls: chunk by chunk, never merged
                changes, values_of[what] = _changes_and_firsts(chunks, starts)
                if changes.size:
                    flag_rows.append(changes)
                per_trajectory[what] = column  # its codes only if a trajectory is flagged
                continue
            codes, dictionary = _codes(column)
            changed = codes[1:] != codes[:-1]
            changed[inner] = False
            if changed.any():
                flag_rows.append(np.flatnonzero(changed) + 1)
            if dictionary is not None and (codes < 0).any():
                flag_rows.append(np.flatnonzero(codes < 0))
            values_of[what] = _values(codes[starts], dictionary)
            per_trajectory[what] = (codes, dictionary)

        flagged.update(np.flatnonzero(lengths < self.min_samples).tolist())
        if flag_rows:
            owners = np.searchsorted(starts, np.concatenate(flag_rows), side="right") - 1
            flagged.update(np.unique(owners).tolist())
        problems: list[TrajectoryProblem] = []
        shared = {tid: (n, text) for tid, n, text in unit.repeated}
        if shared:
            for i in np.flatnonzero(np.isin(ids, list(shared))):
                n, text = shared[str(ids[i])]
                known.setdefault(int(i), []).insert(
                    0, Problem.REPEATED_ID.at(None, n_blocks=n, blocks=text)
                )
                flagged.add(int(i))
        if flagged and exact is None:  # the problems are worded on the data's own values
            exact = np.empty((b, k, d), data_dtype)
            times = None if cols["time"] is None else padded_t  # written again, the same values
            fill(table, cols, exact, times, starts, lengths)
        for i in sorted(flagged):
            a, e = int(starts[i]), int(starts[i]) + int(lengths[i])
            found = list(known.get(i, []))
            for what in ("label", "subject"):
                entry = per_trajectory[what]
                if entry is not None and not isinstance(entry, tuple):
                    entry = per_trajectory[what] = _codes(entry)
                if entry is not None:
                    _, problem = per_trajectory_value(_values(entry[0][a:e], entry[1]), what)
                    found += [problem] if problem is not None else []
            n_i = e - a
            found += find_sample_problems(
                exact[i, :n_i],  # type: ignore[index]
                None if cols["time"] is None else padded_t[i, :n_i],  # type: ignore[index]
                min_samples=self.min_samples,
            )
            for p in found:
                row = p.row
                if row is None:
                    at = a + min(p.sample or 0, e - a - 1)
                    file_row = file_rows + at if isinstance(file_rows, int) else file_rows[at]
                    row = int(file_row) + _ROW0
                problems.append(
                    dataclasses.replace(
                        p, index=int(i), trajectory_id=str(ids[i]), source=unit.path, row=row
                    )
                )
        valid = np.ones(b, dtype=bool)
        valid[np.asarray([p.index for p in problems], dtype=np.int64)] = False

        return TrajectoryBatch(
            padded_positions=padded,
            padded_timestamps=padded_t,
            lengths=lengths,
            ids=ids,
            labels=values_of["label"],
            groups=values_of["subject"],
            valid=valid,
            problems=problems,
            coord_names=list(cols["coords"]),
            source=unit.path,
        )
