"""A ragged set of timed trajectories with labels, groups, queries and stable ids.

:class:`TrajectorySet` is the container every loader returns and every feature transformer
accepts. It holds ``n`` trajectories of possibly different lengths ``T_i`` in one common
dimension ``d``:

- ``positions[i]``: array, shape ``(T_i, d)``,
- ``timestamps[i]``: array, shape ``(T_i,)`` (uniform ``0, 1, 2, ...`` when not given),
- ``labels`` / ``groups``: array, shape ``(n,)`` of ints, floats, bools or strings (optional),
- ``queries``: array, shape ``(n, m)`` (optional; the query point of skill learning, Sec. 5),
- ``ids``: array of unique strings, shape ``(n,)``,
- ``coord_names`` (``d`` names), ``metadata`` (a free JSON-serializable dict) and ``name``.

On disk it is stored in one long format (one row per sample, see ``docs/data_format.md``) that
round-trips exactly: :meth:`TrajectorySet.to_parquet` / :meth:`TrajectorySet.from_parquet`.

The container checks only structure at construction (dimensions, lengths, unique ids). Sample
values (NaN runs, non-increasing time, single-sample trajectories) are checked by
:meth:`TrajectorySet.validate`, by the loaders and by the primitives, which then apply the
caller's ``on_error`` policy.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from aldmp_torch.errors import DataError, TrajectoryProblem

__all__ = [
    "TrajectorySet",
    "concat",
    "find_sample_problems",
    "repair_gaps",
    "FORMAT_VERSION",
    "RESERVED_COLUMNS",
]

#: Version of the on-disk long format written by :meth:`TrajectorySet.to_parquet`.
FORMAT_VERSION = 1
#: Key of the JSON document in the Parquet schema metadata.
_SCHEMA_KEY = b"aldmp_torch"
#: Column names that cannot be coordinate names in the long format.
RESERVED_COLUMNS = ("trajectory_id", "t", "label", "subject")
_QUERY_PREFIX = "q"


# --------------------------------------------------------------------------------------------
# pure helpers
# --------------------------------------------------------------------------------------------


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Start and stop (exclusive) of each run of True in a 1-D boolean mask."""
    if mask.size == 0 or not mask.any():
        return []
    padded = np.concatenate(([False], mask, [False])).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _span(a: int, b: int) -> str:
    return f"sample {a}" if b - a == 1 else f"samples {a}-{b - 1} ({b - a} samples)"


def find_sample_problems(
    positions: np.ndarray,
    timestamps: np.ndarray,
    *,
    min_samples: int = 2,
    check_finite: bool = True,
) -> list[tuple[int | None, str]]:
    """Find what is wrong with the samples of one trajectory.

    Parameters
    ----------
    positions : array, shape (T, d)
    timestamps : array, shape (T,)
    min_samples : int
        Fewer samples than this is a problem (a single sample has no path and no duration).
    check_finite : bool
        Report runs of non-finite positions (NaN/Inf).

    Returns
    -------
    problems : list of (sample, reason)
        ``sample`` is the 0-based sample where the problem starts (None for the whole
        trajectory); one entry per run of consecutive bad samples, in sample order.
    """
    positions = np.asarray(positions)
    timestamps = np.asarray(timestamps)
    found: list[tuple[int | None, str]] = []
    n = positions.shape[0]
    if n < min_samples:
        found.append((None, f"only {n} sample(s), at least {min_samples} are needed"))
    if check_finite and positions.ndim == 2 and positions.shape[1] > 0:
        bad = ~np.isfinite(positions).all(axis=1)
    else:
        bad = np.zeros(n, dtype=bool)
    for a, b in _runs(bad):
        found.append((a, f"non-finite positions (NaN/Inf) in {_span(a, b)}; interpolate or drop"))
    bad_t = ~np.isfinite(timestamps)
    for a, b in _runs(bad_t):
        found.append((a, f"non-finite timestamps in {_span(a, b)}"))
    if n >= 2:
        with np.errstate(invalid="ignore"):
            dt = np.diff(timestamps)
        ok = np.isfinite(dt)
        for a, b in _runs(ok & (dt == 0)):
            found.append(
                (
                    a + 1,
                    f"duplicate timestamp t={timestamps[a]:g} in {_span(a + 1, b + 1)}: "
                    "time must increase strictly",
                )
            )
        for a, b in _runs(ok & (dt < 0)):
            found.append(
                (
                    a + 1,
                    f"decreasing timestamps in {_span(a + 1, b + 1)} (t={timestamps[a]:g} -> "
                    f"{timestamps[a + 1]:g}): time must increase strictly; sort the samples",
                )
            )
    found.sort(key=lambda p: -1 if p[0] is None else p[0])
    return found


GAP_MODES = ("problem", "trim", "interpolate")


def repair_gaps(
    positions: np.ndarray,
    timestamps: np.ndarray,
    missing: np.ndarray,
    mode: str = "interpolate",
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, list[tuple[int, str]]]:
    """Handle missing samples (lost tracking, occluded markers) of one trajectory.

    Parameters
    ----------
    positions : array, shape (T, d)
    timestamps : array, shape (T,)
    missing : bool array, shape (T,)
        Samples whose positions are not valid.
    mode : {"problem", "trim", "interpolate"}
        ``"problem"``: every run of missing samples is a problem; ``"trim"``: leading and
        trailing runs are cut off, inner runs are problems; ``"interpolate"``: leading and
        trailing runs are cut off, inner runs are filled by linear interpolation in time.

    Returns
    -------
    positions : array, shape (T', d)
    timestamps : array, shape (T',)
    kept : int array, shape (T',)
        Original sample index of each returned sample.
    n_interpolated : int
        Number of filled samples.
    problems : list of (sample, reason)
        When there are problems, the trajectory is returned unchanged (nothing cut or filled),
        so that the sample indices refer to it.
    """
    if mode not in GAP_MODES:
        raise DataError(f"gap mode must be one of {GAP_MODES}, got {mode!r}")
    missing = np.asarray(missing, dtype=bool)
    n = missing.shape[0]
    runs = _runs(missing)
    problems: list[tuple[int, str]] = []
    if missing.all():
        return positions, timestamps, np.arange(n), 0, [(None, "no valid sample in the trajectory")]
    if mode == "problem":
        for a, b in runs:
            problems.append((a, f"missing data (lost tracking) in {_span(a, b)}"))
        return positions, timestamps, np.arange(n), 0, problems
    valid = np.flatnonzero(~missing)
    lo, hi = int(valid[0]), int(valid[-1]) + 1
    pos = positions[lo:hi].copy()
    tim = timestamps[lo:hi]
    inner = missing[lo:hi]
    n_filled = 0
    if inner.any():
        if mode == "trim":
            for a, b in _runs(inner):
                problems.append(
                    (
                        a + lo,
                        f"missing data (lost tracking) in {_span(a + lo, b + lo)} inside the "
                        "trajectory; pass the loader's interpolate option to fill such gaps",
                    )
                )
            return positions, timestamps, np.arange(n), 0, problems
        else:
            good = ~inner
            for j in range(pos.shape[1]):
                pos[inner, j] = np.interp(tim[inner], tim[good], pos[good, j])
            n_filled = int(inner.sum())
    return pos, tim, np.arange(lo, hi), n_filled, problems


def _normalize_values(values: Any, n: int, what: str) -> np.ndarray | None:
    """Labels or groups as an array of one kind: int64, float64, bool or str."""
    if values is None:
        return None
    if isinstance(values, torch.Tensor):
        values = values.detach().cpu().numpy()
    if isinstance(values, str) or not hasattr(values, "__len__"):
        raise DataError(f"{what} must be a sequence of length {n}, got {type(values).__name__}")
    if isinstance(values, np.ndarray):
        arr = values
    else:  # inspect python sequences item by item: np.asarray([1, "b"]) would give strings
        arr = np.empty(len(values), dtype=object)
        arr[:] = list(values)
    if arr.dtype == object:
        items = list(arr.ravel())
        if all(isinstance(v, str) for v in items):
            arr = np.asarray(items, dtype=str) if items else np.asarray([], dtype=str)
        elif all(isinstance(v, bool | np.bool_) for v in items):
            arr = np.asarray(items, dtype=bool)
        elif all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in items):
            arr = np.asarray(items, dtype=np.int64)
        elif all(isinstance(v, int | float | np.integer | np.floating) for v in items):
            arr = np.asarray(items, dtype=np.float64)
        else:
            kinds = sorted({type(v).__name__ for v in items})
            raise DataError(
                f"{what} mix types {kinds}; use one type (all ints, all floats or all strings)"
            )
    if arr.ndim != 1 or arr.shape[0] != n:
        raise DataError(f"{what} must have shape ({n},), got {arr.shape}")
    kind = arr.dtype.kind
    if kind in "iu":
        return arr.astype(np.int64, copy=False)
    if kind == "f":
        return arr.astype(np.float64, copy=False)
    if kind == "b":
        return arr
    if kind in "US":
        return arr.astype(str, copy=False)
    raise DataError(f"{what} of dtype {arr.dtype} are not supported (use ints, floats or strings)")


def _as_float_array(x: Any) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    arr = np.asarray(x)
    if arr.dtype.kind not in "f":
        arr = arr.astype(np.float64)
    return arr


def _value_kind(arr: np.ndarray | None) -> str | None:
    if arr is None:
        return None
    return {"i": "int", "f": "float", "b": "bool", "U": "str"}[arr.dtype.kind]


def _kind_dtype(kind: str) -> Any:
    return {"int": np.int64, "float": np.float64, "bool": bool, "str": str}[kind]


def _group_rows(ids: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Rows of each id, ids in order of first appearance, rows in file order.

    Returns
    -------
    unique_ids : array, shape (n,)
    rows : list of n int arrays
    """
    uniq, first, inverse = np.unique(ids, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    sample_group = rank[inverse.ravel()]
    sorted_rows = np.argsort(sample_group, kind="stable")
    counts = np.bincount(sample_group, minlength=order.size)
    splits = np.split(sorted_rows, np.cumsum(counts)[:-1]) if order.size else []
    return uniq[order], splits


# --------------------------------------------------------------------------------------------
# container
# --------------------------------------------------------------------------------------------


class TrajectorySet:
    """Ragged trajectories with timestamps, optional labels, groups, queries and stable ids.

    Parameters
    ----------
    positions : sequence of array-like, each shape (T_i, d)
        One array per trajectory (numpy arrays or torch tensors; 1-D arrays are read as
        ``(T_i, 1)``). A 3-D array ``(n, T, d)`` is read as ``n`` trajectories of length ``T``.
        All are stored in one common floating dtype (float32 stays float32; integers become
        float64). Every trajectory needs at least one sample.
    timestamps : sequence of array-like, each shape (T_i,), optional
        Sample times. ``None`` gives ``0, 1, 2, ...`` (float64).
    labels : array-like, shape (n,), optional
        Class of each trajectory: ints (stored int64), floats, bools or strings.
    groups : array-like, shape (n,), optional
        Group of each trajectory (subject, participant, recording session), same kinds.
    queries : array-like, shape (n, m) or (n,), optional
        Query point of each trajectory (for skill learning, e.g. the goal position).
    ids : sequence of str, shape (n,), optional
        Unique stable id of each trajectory; ``None`` gives ``"0", "1", ...``.
    coord_names : sequence of str, shape (d,), optional
        Name of each dimension; ``None`` gives ``"x0", "x1", ...``.
    metadata : dict, optional
        Free, JSON-serializable information (sampling rate, units, source, skipped items).
    name : str
        Name of the data set.

    Raises
    ------
    DataError
        Inconsistent dimensions, timestamps of the wrong length, empty trajectories, duplicate
        ids or coordinate names, labels/groups/queries of the wrong length.
    """

    def __init__(
        self,
        positions: Sequence[Any] | np.ndarray,
        timestamps: Sequence[Any] | np.ndarray | None = None,
        labels: Any = None,
        groups: Any = None,
        queries: Any = None,
        ids: Sequence[str] | np.ndarray | None = None,
        coord_names: Sequence[str] | None = None,
        metadata: dict | None = None,
        name: str = "",
    ) -> None:
        if isinstance(positions, np.ndarray | torch.Tensor) and positions.ndim == 3:
            positions = list(positions)
        pos = [_as_float_array(p) for p in positions]
        pos = [p.reshape(-1, 1) if p.ndim == 1 else p for p in pos]
        n = len(pos)
        for i, p in enumerate(pos):
            if p.ndim != 2:
                raise DataError(f"trajectory {i}: positions must have shape (T, d), got {p.shape}")
            if p.shape[0] == 0:
                raise DataError(f"trajectory {i}: has no samples; drop it before building the set")
        if coord_names is not None:
            coord_names = [str(c) for c in coord_names]
        dims = {p.shape[1] for p in pos}
        if coord_names is not None:
            dims.add(len(coord_names))
        if len(dims) > 1:
            detail = ", ".join(f"{i}: d={p.shape[1]}" for i, p in enumerate(pos[:10]))
            raise DataError(
                f"trajectories have different dimensions {sorted(dims)} "
                f"(coord_names: {None if coord_names is None else len(coord_names)}; {detail})"
            )
        d = dims.pop() if dims else 0
        if coord_names is None:
            coord_names = [f"x{j}" for j in range(d)]
        if len(set(coord_names)) != len(coord_names):
            raise DataError(f"coord_names must be unique, got {coord_names}")
        dtype = np.result_type(*{p.dtype for p in pos}) if pos else np.dtype(np.float64)
        self.positions: list[np.ndarray] = [np.ascontiguousarray(p, dtype=dtype) for p in pos]

        if timestamps is None:
            self.timestamps: list[np.ndarray] = [
                np.arange(p.shape[0], dtype=np.float64) for p in self.positions
            ]
        else:
            if isinstance(timestamps, np.ndarray | torch.Tensor) and timestamps.ndim == 2:
                timestamps = list(timestamps)
            ts = [_as_float_array(t).reshape(-1) for t in timestamps]
            if len(ts) != n:
                raise DataError(f"got {n} trajectories but {len(ts)} timestamp arrays")
            for i, (p, t) in enumerate(zip(self.positions, ts, strict=True)):
                if t.shape[0] != p.shape[0]:
                    raise DataError(
                        f"trajectory {i}: {p.shape[0]} positions but {t.shape[0]} timestamps"
                    )
            tdtype = np.result_type(*{t.dtype for t in ts}) if ts else np.dtype(np.float64)
            self.timestamps = [np.ascontiguousarray(t, dtype=tdtype) for t in ts]

        self.labels: np.ndarray | None = _normalize_values(labels, n, "labels")
        self.groups: np.ndarray | None = _normalize_values(groups, n, "groups")

        if queries is not None:
            q = _as_float_array(queries)
            if q.ndim == 1:
                q = q.reshape(-1, 1)
            if q.ndim != 2 or q.shape[0] != n:
                raise DataError(f"queries must have shape ({n}, m), got {q.shape}")
            queries = np.ascontiguousarray(q)
        self.queries: np.ndarray | None = queries

        if ids is None:
            id_arr = np.asarray([str(i) for i in range(n)], dtype=str)
        else:
            id_arr = np.asarray([str(i) for i in ids], dtype=str)
            if id_arr.shape != (n,):
                raise DataError(f"ids must have shape ({n},), got {id_arr.shape}")
            uniq, counts = np.unique(id_arr, return_counts=True)
            if (counts > 1).any():
                dup = uniq[counts > 1][:5].tolist()
                raise DataError(f"trajectory ids must be unique; repeated: {dup}")
        if n == 0:
            id_arr = np.asarray([], dtype=str)
        self.ids: np.ndarray = id_arr
        self.coord_names: list[str] = list(coord_names)
        self.metadata: dict = dict(metadata) if metadata is not None else {}
        self.name: str = str(name)

    # ---------------------------------------------------------------- basic properties

    def __len__(self) -> int:
        return len(self.positions)

    @property
    def dim(self) -> int:
        """Number of dimensions ``d``."""
        return len(self.coord_names)

    @property
    def dtype(self) -> np.dtype:
        """Common dtype of the positions."""
        return self.positions[0].dtype if self.positions else np.dtype(np.float64)

    @property
    def lengths(self) -> np.ndarray:
        """Number of samples of each trajectory, int64 array, shape (n,)."""
        return np.asarray([p.shape[0] for p in self.positions], dtype=np.int64)

    @property
    def classes(self) -> np.ndarray | None:
        """Sorted unique labels (None when unlabeled)."""
        return None if self.labels is None else np.unique(self.labels)

    def __iter__(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        return iter(zip(self.positions, self.timestamps, strict=True))

    def __repr__(self) -> str:
        lengths = self.lengths
        span = f"{lengths.min()}-{lengths.max()}" if len(self) else "-"
        ncls = "-" if self.labels is None else len(self.classes)
        return (
            f"TrajectorySet(name={self.name!r}, n={len(self)}, d={self.dim}, "
            f"lengths={span}, classes={ncls}, groups={self.groups is not None}, "
            f"queries={None if self.queries is None else self.queries.shape[1]})"
        )

    def summary(self) -> dict:
        """Counts for reports: n, d, classes, trajectories per class, length range, duration."""
        lengths = self.lengths
        durations = [float(t[-1] - t[0]) for t in self.timestamps]
        out: dict[str, Any] = {
            "name": self.name,
            "n_trajectories": len(self),
            "dim": self.dim,
            "coord_names": list(self.coord_names),
            "min_length": int(lengths.min()) if len(self) else 0,
            "max_length": int(lengths.max()) if len(self) else 0,
            "min_duration": min(durations) if durations else 0.0,
            "max_duration": max(durations) if durations else 0.0,
        }
        if self.labels is not None:
            cls, counts = np.unique(self.labels, return_counts=True)
            out["n_classes"] = len(cls)
            out["per_class"] = {str(c): int(k) for c, k in zip(cls, counts, strict=True)}
        if self.groups is not None:
            out["n_groups"] = len(np.unique(self.groups))
        if self.queries is not None:
            out["query_dim"] = int(self.queries.shape[1])
        return out

    # ---------------------------------------------------------------- indexing

    def _index(self, index: Any) -> np.ndarray:
        n = len(self)
        if isinstance(index, slice):
            return np.arange(n)[index]
        if isinstance(index, torch.Tensor):
            index = index.detach().cpu().numpy()
        idx = np.asarray(index)
        if idx.dtype == bool:
            if idx.shape != (n,):
                raise DataError(f"boolean mask must have shape ({n},), got {idx.shape}")
            return np.flatnonzero(idx)
        if idx.size == 0:
            return np.zeros(0, dtype=np.int64)
        if idx.dtype.kind not in "iu":
            raise DataError(f"index must be ints, a boolean mask or a slice, got {idx.dtype}")
        idx = idx.reshape(-1).astype(np.int64)
        if ((idx < -n) | (idx >= n)).any():
            raise IndexError(f"index out of range for a set of {n} trajectories")
        return np.where(idx < 0, idx + n, idx)

    def subset(self, index: Any) -> TrajectorySet:
        """The trajectories at ``index`` (int array, boolean mask of shape (n,), or slice).

        Labels, groups, queries and ids follow; metadata and name are kept. Repeated indices
        are not allowed (ids must stay unique).
        """
        idx = self._index(index)
        return TrajectorySet(
            positions=[self.positions[i] for i in idx],
            timestamps=[self.timestamps[i] for i in idx],
            labels=None if self.labels is None else self.labels[idx],
            groups=None if self.groups is None else self.groups[idx],
            queries=None if self.queries is None else self.queries[idx],
            ids=self.ids[idx],
            coord_names=self.coord_names,
            metadata=self.metadata,
            name=self.name,
        )._keep_value_dtypes(self)

    def _keep_value_dtypes(self, like: TrajectorySet) -> TrajectorySet:
        # an empty subset loses the kind of labels/groups and the dtype of timestamps
        if len(self) == 0:
            for attr in ("labels", "groups"):
                src = getattr(like, attr)
                if src is not None:
                    setattr(self, attr, src[:0].copy())
        return self

    def __getitem__(self, index: Any) -> tuple[np.ndarray, np.ndarray] | TrajectorySet:
        """``ts[i]`` -> ``(positions_i, timestamps_i)``; arrays, masks, slices -> subset."""
        if isinstance(index, int | np.integer):
            i = int(index)
            if not -len(self) <= i < len(self):
                raise IndexError(f"index {i} out of range for a set of {len(self)} trajectories")
            return self.positions[i], self.timestamps[i]
        return self.subset(index)

    def index_of(self, trajectory_id: str) -> int:
        """Position of the trajectory with this id."""
        hits = np.flatnonzero(self.ids == str(trajectory_id))
        if hits.size == 0:
            raise KeyError(f"no trajectory with id {trajectory_id!r} in {self.name!r}")
        return int(hits[0])

    def stratified_split(
        self, train_fraction: float = 0.5, seed: int | None = 0
    ) -> tuple[TrajectorySet, TrajectorySet]:
        """Random train/test split that keeps the class proportions.

        Each class with ``n_c`` trajectories contributes ``round(train_fraction * n_c)`` to
        the train set, but at least one, and at most ``n_c - 1`` when ``n_c >= 2`` (so every
        class with two or more members also appears in the test set). Unlabeled sets are split
        as one class. Both parts keep the original order.

        Parameters
        ----------
        train_fraction : float in (0, 1)
        seed : int or None
            Seed of ``numpy.random.default_rng``; the same seed gives the same split.

        Returns
        -------
        train, test : TrajectorySet
        """
        train_idx, test_idx = self.stratified_split_indices(train_fraction, seed)
        return self.subset(train_idx), self.subset(test_idx)

    def stratified_split_indices(
        self, train_fraction: float = 0.5, seed: int | None = 0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Indices of :meth:`stratified_split`: ``(train_idx, test_idx)``, each sorted."""
        if not 0.0 < float(train_fraction) < 1.0:
            raise DataError(f"train_fraction must lie in (0, 1), got {train_fraction}")
        rng = np.random.default_rng(seed)
        labels = self.labels if self.labels is not None else np.zeros(len(self), dtype=np.int64)
        train: list[np.ndarray] = []
        for c in np.unique(labels):
            members = np.flatnonzero(labels == c)
            n_c = members.size
            k = int(round(train_fraction * n_c))
            k = max(1, min(k, n_c - 1)) if n_c >= 2 else 1
            train.append(rng.permutation(members)[:k])
        train_idx = np.sort(np.concatenate(train)) if train else np.zeros(0, dtype=np.int64)
        test_mask = np.ones(len(self), dtype=bool)
        test_mask[train_idx] = False
        return train_idx, np.flatnonzero(test_mask)

    # ---------------------------------------------------------------- conversion

    def to_padded(
        self, dtype: torch.dtype = torch.float64, device: torch.device | str | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Padded batch in the core's shape contract.

        Padding repeats the last sample (positions and timestamps); samples ``k >= lengths[b]``
        are padding.

        Returns
        -------
        positions : Tensor, shape (B, K, d), ``dtype``, ``device``
        timestamps : Tensor, shape (B, K), ``dtype``, ``device``
        lengths : LongTensor, shape (B,)
        """
        lengths = self.lengths
        n, d = len(self), self.dim
        k_max = int(lengths.max()) if n else 0
        if n == 0:
            return (
                torch.zeros((0, 0, d), dtype=dtype, device=device),
                torch.zeros((0, 0), dtype=dtype, device=device),
                torch.zeros((0,), dtype=torch.long, device=device),
            )
        offsets = np.concatenate(([0], np.cumsum(lengths)[:-1]))
        take = offsets[:, None] + np.minimum(np.arange(k_max)[None, :], lengths[:, None] - 1)
        flat_p = np.concatenate(self.positions, axis=0)
        flat_t = np.concatenate(self.timestamps, axis=0)
        pos = torch.from_numpy(flat_p[take]).to(dtype=dtype, device=device)
        tim = torch.from_numpy(flat_t[take]).to(dtype=dtype, device=device)
        lens = torch.from_numpy(lengths).to(device=device)
        return pos, tim, lens

    @classmethod
    def from_padded(
        cls,
        positions: torch.Tensor | np.ndarray,
        timestamps: torch.Tensor | np.ndarray | None = None,
        lengths: torch.Tensor | np.ndarray | Sequence[int] | None = None,
        **kwargs: Any,
    ) -> TrajectorySet:
        """Build a set from the padded form ``(B, K, d)`` + ``(B, K)`` + ``lengths (B,)``.

        ``kwargs`` go to the constructor (labels, ids, ...).
        """
        pos = _as_float_array(positions)
        if pos.ndim != 3:
            raise DataError(f"padded positions must have shape (B, K, d), got {pos.shape}")
        b, k = pos.shape[:2]
        if lengths is None:
            lens = np.full(b, k, dtype=np.int64)
        else:
            if isinstance(lengths, torch.Tensor):
                lengths = lengths.detach().cpu().numpy()
            lens = np.asarray(lengths, dtype=np.int64).reshape(-1)
        tim = None if timestamps is None else _as_float_array(timestamps)
        return cls(
            positions=[pos[i, : lens[i]] for i in range(b)],
            timestamps=None if tim is None else [tim[i, : lens[i]] for i in range(b)],
            **kwargs,
        )

    def replace(self, **changes: Any) -> TrajectorySet:
        """A copy with some fields replaced (``positions``, ``timestamps``, ``labels``, ...).

        Positions may be given padded, as a tensor or array ``(B, K, d)`` together with
        ``lengths``; timestamps then as ``(B, K)``. When positions change length and no
        timestamps are given, an error is raised (old timestamps would not fit).
        """
        lengths = changes.pop("lengths", None)
        allowed = {
            "positions",
            "timestamps",
            "labels",
            "groups",
            "queries",
            "ids",
            "coord_names",
            "metadata",
            "name",
        }
        unknown = set(changes) - allowed
        if unknown:
            raise DataError(f"replace() got unknown fields {sorted(unknown)}; allowed: {allowed}")
        positions = changes.get("positions", self.positions)
        timestamps = changes.get("timestamps")
        if lengths is not None or (
            isinstance(positions, np.ndarray | torch.Tensor) and positions.ndim == 3
        ):
            pos = _as_float_array(positions)
            lens = (
                np.full(pos.shape[0], pos.shape[1], dtype=np.int64)
                if lengths is None
                else np.asarray(
                    lengths.detach().cpu().numpy()
                    if isinstance(lengths, torch.Tensor)
                    else lengths,
                    dtype=np.int64,
                ).reshape(-1)
            )
            positions = [pos[i, : lens[i]] for i in range(pos.shape[0])]
            if timestamps is not None and not isinstance(timestamps, list):
                tim = _as_float_array(timestamps)
                if tim.ndim == 2:
                    timestamps = [tim[i, : lens[i]] for i in range(tim.shape[0])]
        if timestamps is None:
            if "positions" in changes:
                new_len = [np.asarray(p).shape[0] if np.ndim(p) else 0 for p in positions]
                if len(new_len) != len(self) or any(
                    a != b for a, b in zip(new_len, self.lengths, strict=True)
                ):
                    raise DataError(
                        "replace(positions=...) changes trajectory lengths; pass timestamps too"
                    )
            timestamps = self.timestamps
        out = TrajectorySet(
            positions=positions,
            timestamps=timestamps,
            labels=changes.get("labels", self.labels),
            groups=changes.get("groups", self.groups),
            queries=changes.get("queries", self.queries),
            ids=changes.get("ids", self.ids),
            coord_names=changes.get("coord_names", self.coord_names),
            metadata=changes.get("metadata", self.metadata),
            name=changes.get("name", self.name),
        )
        return out._keep_value_dtypes(self)

    @classmethod
    def concat(
        cls,
        sets: Sequence[TrajectorySet],
        *,
        name: str | None = None,
        prefix_ids: bool = False,
        metadata: dict | None = None,
    ) -> TrajectorySet:
        """Join sets one after another (see :func:`concat`)."""
        return concat(sets, name=name, prefix_ids=prefix_ids, metadata=metadata)

    # ---------------------------------------------------------------- checks

    def validate(self, *, min_samples: int = 2) -> list[TrajectoryProblem]:
        """Find NaN/Inf runs, duplicate or decreasing timestamps and too-short trajectories.

        Returns
        -------
        problems : list of TrajectoryProblem
            One per run of bad samples, naming index, id and first bad sample. Empty when all
            trajectories are fine.
        """
        out: list[TrajectoryProblem] = []
        for i, (p, t) in enumerate(self):
            for sample, reason in find_sample_problems(p, t, min_samples=min_samples):
                out.append(
                    TrajectoryProblem(
                        index=i, reason=reason, sample=sample, trajectory_id=str(self.ids[i])
                    )
                )
        return out

    def equals(self, other: TrajectorySet) -> bool:
        """Exact equality of everything: values, dtypes, order, ids, labels, metadata, name."""

        def same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
            if a is None or b is None:
                return a is None and b is None
            return (
                a.dtype.kind == b.dtype.kind
                and (a.dtype == b.dtype or a.dtype.kind == "U")
                and a.shape == b.shape
                and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
            )

        if not isinstance(other, TrajectorySet) or len(self) != len(other):
            return False
        return (
            self.name == other.name
            and self.coord_names == other.coord_names
            and self.metadata == other.metadata
            and same(self.ids, other.ids)
            and same(self.labels, other.labels)
            and same(self.groups, other.groups)
            and same(self.queries, other.queries)
            and all(same(a, b) for a, b in zip(self.positions, other.positions, strict=True))
            and all(same(a, b) for a, b in zip(self.timestamps, other.timestamps, strict=True))
        )

    def fingerprint(self) -> str:
        """SHA-256 (hex) of the content: positions, timestamps (values and dtypes), ids,
        labels, groups, queries and coordinate names. Name and metadata are not included."""
        h = hashlib.sha256()

        def add_bytes(tag: str, arr: np.ndarray) -> None:
            arr = np.ascontiguousarray(arr)
            h.update(f"{tag}:{arr.dtype.str}:{arr.shape}|".encode())
            h.update(arr.tobytes())

        def add_values(tag: str, arr: np.ndarray | None) -> None:
            if arr is None:
                h.update(f"{tag}:none|".encode())
            elif arr.dtype.kind == "U":
                h.update(f"{tag}:str|".encode())
                h.update(json.dumps(arr.tolist()).encode())
            else:
                add_bytes(tag, arr)

        h.update(f"aldmp_torch.TrajectorySet:v{FORMAT_VERSION}|".encode())
        h.update(json.dumps(self.coord_names).encode())
        add_bytes("lengths", self.lengths)
        if len(self):
            add_bytes("positions", np.concatenate(self.positions, axis=0))
            add_bytes("timestamps", np.concatenate(self.timestamps))
        add_values("ids", self.ids)
        add_values("labels", self.labels)
        add_values("groups", self.groups)
        if self.queries is None:
            h.update(b"queries:none|")
        else:
            add_bytes("queries", self.queries)
        return h.hexdigest()

    # ---------------------------------------------------------------- storage

    def _schema_document(self) -> dict:
        doc = {
            "format": "aldmp_torch.long",
            "version": FORMAT_VERSION,
            "name": self.name,
            "n_trajectories": len(self),
            "coord_names": self.coord_names,
            "positions_dtype": self.dtype.str,
            "timestamps_dtype": (
                self.timestamps[0].dtype if self.timestamps else np.dtype("f8")
            ).str,
            "label_kind": _value_kind(self.labels),
            "group_kind": _value_kind(self.groups),
            "query_dim": None if self.queries is None else int(self.queries.shape[1]),
            "queries_dtype": None if self.queries is None else self.queries.dtype.str,
            "metadata": self.metadata,
        }
        try:
            json.dumps(doc, allow_nan=True)
        except (TypeError, ValueError) as exc:
            raise DataError(
                f"metadata of {self.name!r} is not JSON-serializable ({exc}); store plain "
                "dicts, lists, strings, numbers, bools and None"
            ) from exc
        return doc

    def to_long_columns(self) -> dict[str, np.ndarray]:
        """Columns of the long format, one row per sample (see ``docs/data_format.md``)."""
        clash = set(self.coord_names) & set(RESERVED_COLUMNS)
        q_dim = 0 if self.queries is None else self.queries.shape[1]
        q_names = [f"{_QUERY_PREFIX}{j}" for j in range(q_dim)]
        clash |= set(self.coord_names) & set(q_names)
        if clash:
            raise DataError(
                f"coordinate names {sorted(clash)} collide with reserved long-format columns "
                f"{list(RESERVED_COLUMNS) + q_names}; rename them with replace(coord_names=...)"
            )
        lengths = self.lengths
        rep = np.repeat(np.arange(len(self)), lengths)
        cols: dict[str, np.ndarray] = {"trajectory_id": self.ids[rep]}
        tdtype = self.timestamps[0].dtype if len(self) else np.dtype(np.float64)
        cols["t"] = np.concatenate(self.timestamps) if len(self) else np.zeros(0, tdtype)
        flat = np.concatenate(self.positions, axis=0) if len(self) else np.zeros((0, self.dim))
        for j, c in enumerate(self.coord_names):
            cols[c] = np.ascontiguousarray(flat[:, j])
        if self.labels is not None:
            cols["label"] = self.labels[rep]
        if self.groups is not None:
            cols["subject"] = self.groups[rep]
        for j, qn in enumerate(q_names):
            cols[qn] = self.queries[rep, j]
        return cols

    def to_parquet(self, path: str | Path) -> Path:
        """Write the long format (one row per sample) to a Parquet file.

        Columns: ``trajectory_id`` (string), ``t``, one column per coordinate name, ``label``
        and ``subject`` (when present), ``q0, q1, ...`` (queries, repeated on every row of a
        trajectory). Name, coordinate names, dtypes, value kinds and ``metadata`` are stored
        as JSON in the Parquet schema metadata (key ``aldmp_torch``). Reading it back with
        :meth:`from_parquet` gives an equal set (:meth:`equals`).
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        path = Path(path)
        doc = self._schema_document()
        cols = self.to_long_columns()
        arrays = {}
        for key, arr in cols.items():
            if arr.dtype.kind == "U":
                arrays[key] = pa.array(arr.tolist(), type=pa.string())
            else:
                arrays[key] = pa.array(arr)
        table = pa.table(arrays)
        table = table.replace_schema_metadata({_SCHEMA_KEY: json.dumps(doc).encode()})
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, path)
        return path

    @classmethod
    def from_parquet(cls, path: str | Path) -> TrajectorySet:
        """Read a file written by :meth:`to_parquet`.

        Files in the long format without the ``aldmp_torch`` schema document (written by other
        tools) are read with :func:`aldmp_torch.datasets.generic.load_long`, which also checks
        the sample values.
        """
        import pyarrow.parquet as pq

        path = Path(path)
        try:
            table = pq.read_table(path)
        except Exception as exc:  # pyarrow raises several types for unreadable files
            raise DataError(f"cannot read Parquet file {path}: {exc}") from exc
        meta = table.schema.metadata or {}
        if _SCHEMA_KEY not in meta:
            from aldmp_torch.datasets.generic import load_long

            return load_long(path)
        doc = json.loads(meta[_SCHEMA_KEY].decode())
        if doc.get("version", 0) > FORMAT_VERSION:
            raise DataError(
                f"{path} was written by format version {doc['version']}; this aldmp_torch reads "
                f"up to {FORMAT_VERSION}: upgrade aldmp_torch"
            )
        coord_names = list(doc["coord_names"])
        missing = [c for c in ["trajectory_id", "t", *coord_names] if c not in table.column_names]
        if missing:
            raise DataError(f"{path}: missing columns {missing}")

        def col(name: str) -> np.ndarray:
            return table.column(name).to_numpy()

        ids_flat = np.asarray(table.column("trajectory_id").to_pylist(), dtype=str)
        uniq, rows = _group_rows(ids_flat)
        pdt = np.dtype(doc["positions_dtype"])
        tdt = np.dtype(doc["timestamps_dtype"])
        flat = (
            np.stack([col(c).astype(pdt, copy=False) for c in coord_names], axis=1)
            if coord_names
            else np.zeros((len(ids_flat), 0), pdt)
        )
        t_flat = col("t").astype(tdt, copy=False)
        first = np.asarray([r[0] for r in rows], dtype=np.int64)

        def per_traj(column: str, kind: str | None) -> np.ndarray | None:
            if kind is None:
                return None
            if kind == "str":
                values = table.column(column).to_pylist()
                return np.asarray([values[i] for i in first], dtype=str)
            return col(column)[first].astype(_kind_dtype(kind))

        queries = None
        if doc.get("query_dim") is not None:
            qdt = np.dtype(doc["queries_dtype"])
            q_flat = np.stack(
                [col(f"{_QUERY_PREFIX}{j}") for j in range(doc["query_dim"])], axis=1
            ).astype(qdt)
            queries = q_flat[first].reshape(len(first), doc["query_dim"])
        out = cls(
            positions=[flat[r] for r in rows],
            timestamps=[t_flat[r] for r in rows],
            labels=per_traj("label", doc.get("label_kind")),
            groups=per_traj("subject", doc.get("group_kind")),
            queries=queries,
            ids=uniq,
            coord_names=coord_names,
            metadata=doc.get("metadata") or {},
            name=doc.get("name", ""),
        )
        if len(out) == 0:
            for attr, kind in (
                ("labels", doc.get("label_kind")),
                ("groups", doc.get("group_kind")),
            ):
                if kind is not None:
                    setattr(out, attr, np.zeros(0, dtype=_kind_dtype(kind)))
        return out


def concat(
    sets: Sequence[TrajectorySet],
    *,
    name: str | None = None,
    prefix_ids: bool = False,
    metadata: dict | None = None,
) -> TrajectorySet:
    """Join trajectory sets one after another.

    Parameters
    ----------
    sets : sequence of TrajectorySet
        Same coordinate names; labels (and groups, queries) present in all or in none, of one
        kind.
    name : str, optional
        Name of the result (default: the names joined by ``"+"``).
    prefix_ids : bool
        Prefix every id with ``"<set name>/"`` (needed when ids repeat across sets).
    metadata : dict, optional
        Metadata of the result (default: the first set's metadata if all are equal, else
        ``{"parts": [{"name": ..., "metadata": ...}, ...]}``).
    """
    sets = list(sets)
    if not sets:
        raise DataError("concat() needs at least one TrajectorySet")
    names = sets[0].coord_names
    for s in sets[1:]:
        if s.coord_names != names:
            raise DataError(
                f"cannot concatenate sets with coordinates {names} and {s.coord_names} ({s.name!r})"
            )
    for attr in ("labels", "groups", "queries"):
        present = [getattr(s, attr) is not None for s in sets]
        if any(present) and not all(present):
            raise DataError(
                f"cannot concatenate: {attr} are present in some sets and not in others"
            )
    for attr in ("labels", "groups"):
        kinds = {_value_kind(getattr(s, attr)) for s in sets if len(s)}
        if len(kinds) > 1:
            raise DataError(
                f"cannot concatenate {attr} of different kinds {sorted(map(str, kinds))}"
            )
    if sets[0].queries is not None and len({s.queries.shape[1] for s in sets}) > 1:
        raise DataError("cannot concatenate queries of different dimensions")

    def join(attr: str) -> np.ndarray | None:
        parts = [getattr(s, attr) for s in sets]
        return None if parts[0] is None else np.concatenate(parts)

    if prefix_ids:
        ids = np.concatenate([np.char.add(f"{s.name}/", s.ids.astype(str)) for s in sets])
    else:
        ids = np.concatenate([s.ids for s in sets])
    uniq, counts = np.unique(ids, return_counts=True)
    if (counts > 1).any():
        raise DataError(
            f"trajectory ids repeat across the sets ({uniq[counts > 1][:5].tolist()}); "
            "pass prefix_ids=True (with distinct set names)"
        )
    if metadata is None:
        if all(s.metadata == sets[0].metadata for s in sets):
            metadata = dict(sets[0].metadata)
        else:
            metadata = {"parts": [{"name": s.name, "metadata": s.metadata} for s in sets]}
    out = TrajectorySet(
        positions=[p for s in sets for p in s.positions],
        timestamps=[t for s in sets for t in s.timestamps],
        labels=join("labels"),
        groups=join("groups"),
        queries=join("queries"),
        ids=ids,
        coord_names=names,
        metadata=metadata,
        name=name if name is not None else "+".join(s.name for s in sets),
    )
    return out._keep_value_dtypes(sets[0])
