"""The on-disk form of a :class:`~aldmp_torch.datasets.TrajectorySet`: long-format Parquet.

One row per sample (``docs/data_format.md``); the set's name, coordinate names, dtypes, value
kinds, ``dt`` and metadata travel as one JSON document in the Parquet schema metadata (key
``aldmp_torch``), so that :func:`read_parquet` gives back an equal set. In memory the
problems a loader skipped (``metadata["skipped"]``) are :class:`~aldmp_torch.errors.TrajectoryProblem`
objects; only this module turns them into JSON records and back.

This module takes the container as an argument and imports neither it nor any loader, so the
container does not depend on the readers (files in the long format written by other tools are read by
:func:`aldmp_torch.datasets.load_long`).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from aldmp_torch.datasets._values import group_rows, kind_dtype, value_kind
from aldmp_torch.errors import DataError, TrajectoryProblem
from aldmp_torch.problems import Problem

__all__ = [
    "long_columns",
    "write_parquet",
    "read_parquet",
    "unreadable",
    "FORMAT_VERSION",
    "RESERVED_COLUMNS",
    "SCHEMA_KEY",
    "QUERY_PREFIX",
]

#: Version of the on-disk long format (2: the ``t`` column may be absent, with ``dt`` in the
#: schema document).
FORMAT_VERSION = 2
#: Column names that cannot be coordinate names in the long format.
RESERVED_COLUMNS = ("trajectory_id", "t", "label", "subject")

#: Key of the JSON document in the Parquet schema metadata.
SCHEMA_KEY = b"aldmp_torch"
#: Prefix of the query columns ``q0, q1, ...``.
QUERY_PREFIX = "q"
_PROBLEM_TAG = "__trajectory_problem__"


def _to_json(value: Any) -> Any:
    """Metadata with :class:`TrajectoryProblem` objects as tagged JSON records."""
    if isinstance(value, TrajectoryProblem):
        record = dataclasses.asdict(value)
        record["code"] = None if value.code is None else int(value.code)
        return {_PROBLEM_TAG: record}
    if isinstance(value, dict):
        return {k: _to_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_to_json(v) for v in value]
    return value


def _from_json(value: Any) -> Any:
    """Inverse of :func:`_to_json`."""
    if isinstance(value, dict):
        if set(value) == {_PROBLEM_TAG}:
            fields = dict(value[_PROBLEM_TAG])
            if fields.get("code") is not None:
                fields["code"] = Problem(fields["code"])
            return TrajectoryProblem(**fields)
        return {k: _from_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_from_json(v) for v in value]
    return value


def _schema_document(ts: Any) -> dict:
    doc = {
        "format": "aldmp_torch.long",
        "version": FORMAT_VERSION,
        "name": ts.name,
        "n_trajectories": len(ts),
        "coord_names": ts.coord_names,
        "positions_dtype": ts.dtype.str,
        "has_timestamps": ts.has_timestamps,
        "dt": ts.dt,
        "timestamps_dtype": (
            ts.timestamps[0].dtype if ts.has_timestamps and len(ts) else np.dtype("f8")
        ).str,
        "label_kind": value_kind(ts.labels),
        "group_kind": value_kind(ts.groups),
        "query_dim": None if ts.queries is None else int(ts.queries.shape[1]),
        "queries_dtype": None if ts.queries is None else ts.queries.dtype.str,
        "metadata": _to_json(ts.metadata),
    }
    try:
        json.dumps(doc, allow_nan=True)
    except (TypeError, ValueError) as exc:
        raise DataError(
            f"metadata of {ts.name!r} is not JSON-serializable ({exc}); store plain "
            "dicts, lists, strings, numbers, bools and None"
        ) from exc
    return doc


def long_columns(ts: Any) -> dict[str, np.ndarray]:
    """Columns of the long format of ``ts``, one row per sample (``t`` only with timestamps)."""
    clash = set(ts.coord_names) & set(RESERVED_COLUMNS)
    q_dim = 0 if ts.queries is None else ts.queries.shape[1]
    q_names = [f"{QUERY_PREFIX}{j}" for j in range(q_dim)]
    clash |= set(ts.coord_names) & set(q_names)
    if clash:
        raise DataError(
            f"coordinate names {sorted(clash)} collide with reserved long-format columns "
            f"{list(RESERVED_COLUMNS) + q_names}; rename them with replace(coord_names=...)"
        )
    lengths = ts.lengths
    rep = np.repeat(np.arange(len(ts)), lengths)
    cols: dict[str, np.ndarray] = {"trajectory_id": ts.ids[rep]}
    if ts.has_timestamps:
        tdtype = ts.timestamps[0].dtype if len(ts) else np.dtype(np.float64)
        cols["t"] = np.concatenate(ts.timestamps) if len(ts) else np.zeros(0, tdtype)
    flat = np.concatenate(ts.positions, axis=0) if len(ts) else np.zeros((0, ts.dim))
    for j, c in enumerate(ts.coord_names):
        cols[c] = np.ascontiguousarray(flat[:, j])
    if ts.labels is not None:
        cols["label"] = ts.labels[rep]
    if ts.groups is not None:
        cols["subject"] = ts.groups[rep]
    for j, qn in enumerate(q_names):
        cols[qn] = ts.queries[rep, j]
    return cols


def write_parquet(ts: Any, path: str | Path) -> Path:
    """Write ``ts`` to ``path`` (see :meth:`TrajectorySet.to_parquet`)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    doc = _schema_document(ts)
    arrays = {}
    for key, arr in long_columns(ts).items():
        if arr.dtype.kind == "U":
            arrays[key] = pa.array(arr.tolist(), type=pa.string())
        else:
            arrays[key] = pa.array(arr)
    table = pa.table(arrays)
    table = table.replace_schema_metadata({SCHEMA_KEY: json.dumps(doc).encode()})
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path)
    return path


def unreadable(path: str | Path, exc: BaseException) -> DataError:
    """The error for a Parquet file pyarrow cannot read (it raises several types), worded once
    for every reader; pyarrow's text can span lines, the message is one line."""
    reason = " ".join(str(exc).split())
    return DataError(f"cannot read Parquet file {path}: {reason}")


def read_parquet(cls: type, path: str | Path) -> Any:
    """Read a file written by :func:`write_parquet` into a ``cls`` (the container class)."""
    import pyarrow.parquet as pq

    path = Path(path)
    try:
        table = pq.read_table(path)
    except Exception as exc:  # pyarrow raises several types for unreadable files
        raise unreadable(path, exc) from exc
    meta = table.schema.metadata or {}
    if SCHEMA_KEY not in meta:
        raise DataError(
            f"{path} was not written by TrajectorySet.to_parquet (no aldmp_torch schema "
            "document); read long-format files of other tools with "
            "aldmp_torch.datasets.load_long(path), which also checks their values"
        )
    doc = json.loads(meta[SCHEMA_KEY].decode())
    if doc.get("version", 0) > FORMAT_VERSION:
        raise DataError(
            f"{path} was written by format version {doc['version']}; this aldmp_torch reads "
            f"up to {FORMAT_VERSION}: upgrade aldmp_torch"
        )
    has_time = doc.get("has_timestamps", True)
    coord_names = list(doc["coord_names"])
    needed = ["trajectory_id", *(["t"] if has_time else []), *coord_names]
    missing = [c for c in needed if c not in table.column_names]
    if missing:
        raise DataError(f"{path}: missing columns {missing}")

    def col(name: str) -> np.ndarray:
        return table.column(name).to_numpy()

    ids_flat = np.asarray(table.column("trajectory_id").to_pylist(), dtype=str)
    uniq, rows = group_rows(ids_flat)
    pdt = np.dtype(doc["positions_dtype"])
    flat = (
        np.stack([col(c).astype(pdt, copy=False) for c in coord_names], axis=1)
        if coord_names
        else np.zeros((len(ids_flat), 0), pdt)
    )
    timestamps = None
    if has_time:
        t_flat = col("t").astype(np.dtype(doc["timestamps_dtype"]), copy=False)
        timestamps = [t_flat[r] for r in rows]
    first = np.asarray([r[0] for r in rows], dtype=np.int64)

    def per_traj(column: str, kind: str | None) -> np.ndarray | None:
        if kind is None:
            return None
        if kind == "str":
            values = table.column(column).to_pylist()
            return np.asarray([values[i] for i in first], dtype=str)
        return col(column)[first].astype(kind_dtype(kind))

    queries = None
    if doc.get("query_dim") is not None:
        qdt = np.dtype(doc["queries_dtype"])
        q_flat = np.stack(
            [col(f"{QUERY_PREFIX}{j}") for j in range(doc["query_dim"])], axis=1
        ).astype(qdt)
        queries = q_flat[first].reshape(len(first), doc["query_dim"])
    out = cls(
        positions=[flat[r] for r in rows],
        timestamps=timestamps,
        labels=per_traj("label", doc.get("label_kind")),
        groups=per_traj("subject", doc.get("group_kind")),
        queries=queries,
        ids=uniq,
        coord_names=coord_names,
        metadata=_from_json(doc.get("metadata") or {}),
        name=doc.get("name", ""),
        dt=None if has_time else doc.get("dt"),
    )
    if len(out) == 0:
        for attr, kind in (("labels", doc.get("label_kind")), ("groups", doc.get("group_kind"))):
            if kind is not None:
                setattr(out, attr, np.zeros(0, dtype=kind_dtype(kind)))
    return out
