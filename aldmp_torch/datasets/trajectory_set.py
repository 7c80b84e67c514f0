"""A ragged set of timed trajectories with labels, groups, queries and stable ids.

:class:`TrajectorySet` is the container every loader returns and every feature transformer
accepts. It holds ``n`` trajectories of possibly different lengths ``T_i`` in one common
dimension ``d``:

- ``positions[i]``: array, shape ``(T_i, d)``,
- ``timestamps[i]``: array, shape ``(T_i,)``, or ``timestamps is None`` for uniformly sampled
  data (then ``dt``, the sampling step, may be known, or left to the consumer: the feature
  transformers use their own ``dt``),
- ``labels`` / ``groups``: array, shape ``(n,)`` of ints, floats, bools or strings (optional),
- ``queries``: array, shape ``(n, m)`` (optional; the query point of skill learning, Sec. 5),
- ``ids``: array of unique strings, shape ``(n,)``,
- ``coord_names`` (``d`` names), ``metadata`` (a free JSON-serializable dict) and ``name``.

On disk it is stored in one long format (one row per sample, see ``docs/data_format.md``) that
round-trips exactly: :meth:`TrajectorySet.to_parquet` / :meth:`TrajectorySet.from_parquet`.

It indexes the way scikit-learn expects (``ts[index_array]`` is a subset, ``len(ts)`` and
``ts.shape[0]`` are the number of trajectories), so ``cross_val_score`` and ``GridSearchCV`` take
it as ``X``; :func:`collate` turns a list of its items into a padded torch batch (DataLoader).

The container checks only structure at construction (dimensions, lengths, unique ids). Sample
values (NaN runs, non-increasing time, single-sample trajectories) are checked by
:meth:`TrajectorySet.validate`, by the loaders and by the primitives, which then apply the
caller's ``on_error`` policy.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from aldmp_torch.datasets._parquet import (
    FORMAT_VERSION,
    RESERVED_COLUMNS,
    long_columns,
    read_parquet,
    write_parquet,
)
from aldmp_torch.datasets._samples import GAP_MODES, find_sample_problems, repair_gaps
from aldmp_torch.datasets._values import as_float_array, normalize_values, value_kind
from aldmp_torch.errors import DataError, TrajectoryProblem

__all__ = [
    "TrajectorySet",
    "concat",
    "find_sample_problems",
    "repair_gaps",
    "GAP_MODES",
    "FORMAT_VERSION",
    "RESERVED_COLUMNS",
]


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
        Sample times. ``None``: the trajectories are uniformly sampled and have no timestamps
        (``ts.timestamps is None``); nothing is invented: consumers use ``dt``.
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
    dt : float, optional
        Sampling step of a set without timestamps (e.g. ``1 / frame rate``); ``None``: unknown,
        the consumer's step applies (the feature transformers' ``dt``). Not allowed together
        with ``timestamps``.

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
        dt: float | None = None,
    ) -> None:
        if isinstance(positions, np.ndarray | torch.Tensor) and positions.ndim == 3:
            positions = list(positions)
        pos = [as_float_array(p, f"positions of trajectory {i}") for i, p in enumerate(positions)]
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

        self.timestamps: list[np.ndarray] | None = None
        self.dt: float | None = None
        if timestamps is None:
            if dt is not None:
                if not (isinstance(dt, int | float | np.number) and np.isfinite(dt) and dt > 0):
                    raise DataError(f"dt must be a positive finite number, got {dt!r}")
                self.dt = float(dt)
        elif dt is not None:
            raise DataError(
                "pass timestamps or dt, not both (dt is the sampling step of a set without "
                "timestamps)"
            )
        else:
            if isinstance(timestamps, np.ndarray | torch.Tensor) and timestamps.ndim == 2:
                timestamps = list(timestamps)
            ts = [as_float_array(t, "timestamps").reshape(-1) for t in timestamps]
            if len(ts) != n:
                raise DataError(f"got {n} trajectories but {len(ts)} timestamp arrays")
            for i, (p, t) in enumerate(zip(self.positions, ts, strict=True)):
                if t.shape[0] != p.shape[0]:
                    raise DataError(
                        f"trajectory {i}: {p.shape[0]} positions but {t.shape[0]} timestamps"
                    )
            tdtype = np.result_type(*{t.dtype for t in ts}) if ts else np.dtype(np.float64)
            self.timestamps = [np.ascontiguousarray(t, dtype=tdtype) for t in ts]

        self.labels: np.ndarray | None = normalize_values(labels, n, "labels")
        self.groups: np.ndarray | None = normalize_values(groups, n, "groups")

        if queries is not None:
            q = as_float_array(queries, "queries")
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
    def has_timestamps(self) -> bool:
        """Whether the trajectories carry timestamps (False: uniformly sampled, step ``dt``)."""
        return self.timestamps is not None

    @property
    def shape(self) -> tuple[int]:
        """``(n,)``: one row per trajectory, as scikit-learn counts and indexes samples."""
        return (len(self),)

    def sample_times(self, dt: float | None = None) -> list[np.ndarray]:
        """Time of every sample: the timestamps, or ``k * step`` for a set without them.

        ``step`` is the set's :attr:`dt`, else ``dt`` given here.

        Raises
        ------
        DataError
            A set without timestamps and without ``dt``, and no ``dt`` given.
        """
        if self.timestamps is not None:
            return list(self.timestamps)
        step = self.dt if self.dt is not None else dt
        if step is None:
            raise DataError(
                f"{self.name or 'the set'} has no timestamps and no dt; pass dt (the sampling "
                "step) to sample_times(), or build the set with dt=..."
            )
        return [np.arange(p.shape[0], dtype=np.float64) * step for p in self.positions]

    def _times_of(self, index: np.ndarray) -> list[np.ndarray] | None:
        return None if self.timestamps is None else [self.timestamps[i] for i in index]

    @property
    def lengths(self) -> np.ndarray:
        """Number of samples of each trajectory, int64 array, shape (n,)."""
        return np.asarray([p.shape[0] for p in self.positions], dtype=np.int64)

    @property
    def classes(self) -> np.ndarray | None:
        """Sorted unique labels (None when unlabeled)."""
        return None if self.labels is None else np.unique(self.labels)

    def __iter__(self) -> Iterator[tuple[np.ndarray, np.ndarray | None]]:
        """``(positions_i, timestamps_i)`` pairs (``timestamps_i`` None without timestamps)."""
        times = self.timestamps if self.timestamps is not None else [None] * len(self)
        return iter(zip(self.positions, times, strict=True))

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
        if self.timestamps is not None:
            durations = [float(t[-1] - t[0]) for t in self.timestamps]
        elif self.dt is not None:
            durations = [float((n - 1) * self.dt) for n in lengths]
        else:
            durations = []  # uniformly sampled with an unknown step: no duration
        out: dict[str, Any] = {
            "name": self.name,
            "n_trajectories": len(self),
            "dim": self.dim,
            "coord_names": list(self.coord_names),
            "min_length": int(lengths.min()) if len(self) else 0,
            "max_length": int(lengths.max()) if len(self) else 0,
            "min_duration": min(durations) if durations else None,
            "max_duration": max(durations) if durations else None,
            "has_timestamps": self.has_timestamps,
            "dt": self.dt,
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
            timestamps=self._times_of(idx),
            labels=None if self.labels is None else self.labels[idx],
            groups=None if self.groups is None else self.groups[idx],
            queries=None if self.queries is None else self.queries[idx],
            ids=self.ids[idx],
            coord_names=self.coord_names,
            metadata=self.metadata,
            name=self.name,
            dt=self.dt,
        )._keep_value_dtypes(self)

    def _keep_value_dtypes(self, like: TrajectorySet) -> TrajectorySet:
        # an empty subset loses the kind of labels/groups and the dtype of timestamps
        if len(self) == 0:
            for attr in ("labels", "groups"):
                src = getattr(like, attr)
                if src is not None:
                    setattr(self, attr, src[:0].copy())
        return self

    def __getitem__(self, index: Any) -> tuple[np.ndarray, np.ndarray | None] | TrajectorySet:
        """``ts[i]`` -> ``(positions_i, timestamps_i)``; arrays, masks, slices -> subset.

        ``ts[index, ...]`` (how scikit-learn indexes arrays) is ``ts[index]``.
        """
        if isinstance(index, tuple) and len(index) == 2 and index[1] is Ellipsis:
            index = index[0]
        if isinstance(index, int | np.integer):
            i = int(index)
            if not -len(self) <= i < len(self):
                raise IndexError(f"index {i} out of range for a set of {len(self)} trajectories")
            return self.positions[i], None if self.timestamps is None else self.timestamps[i]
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
        self,
        dtype: torch.dtype = torch.float64,
        device: torch.device | str | None = None,
        time_dtype: torch.dtype | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Padded batch in the core's shape contract.

        ``time_dtype`` (default ``dtype``) is the timestamps' dtype: the fits take float64 clock
        times beside float32 positions.

        Padding repeats the last sample (positions and timestamps); samples ``k >= lengths[b]``
        are padding.

        Returns
        -------
        positions : Tensor, shape (B, K, d), ``dtype``, ``device``
        timestamps : Tensor, shape (B, K), ``time_dtype``, ``device``, or None
            None for a set without timestamps and without ``dt`` (the consumer's step applies);
            ``k * dt`` for a set with ``dt``.
        lengths : LongTensor, shape (B,)
        """
        lengths = self.lengths
        n, d = len(self), self.dim
        k_max = int(lengths.max()) if n else 0
        times = None if self.timestamps is None and self.dt is None else self.sample_times()
        time_dtype = dtype if time_dtype is None else time_dtype
        if n == 0:
            return (
                torch.zeros((0, 0, d), dtype=dtype, device=device),
                None if times is None else torch.zeros((0, 0), dtype=time_dtype, device=device),
                torch.zeros((0,), dtype=torch.long, device=device),
            )
        offsets = np.concatenate(([0], np.cumsum(lengths)[:-1]))
        take = offsets[:, None] + np.minimum(np.arange(k_max)[None, :], lengths[:, None] - 1)
        flat_p = np.concatenate(self.positions, axis=0)
        pos = torch.from_numpy(flat_p[take]).to(dtype=dtype, device=device)
        tim = None
        if times is not None:
            flat_t = np.concatenate(times, axis=0)
            tim = torch.from_numpy(flat_t[take]).to(dtype=time_dtype, device=device)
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
        pos = as_float_array(positions, "positions")
        if pos.ndim != 3:
            raise DataError(f"padded positions must have shape (B, K, d), got {pos.shape}")
        b, k = pos.shape[:2]
        if lengths is None:
            lens = np.full(b, k, dtype=np.int64)
        else:
            if isinstance(lengths, torch.Tensor):
                lengths = lengths.detach().cpu().numpy()
            lens = np.asarray(lengths, dtype=np.int64).reshape(-1)
        tim = None if timestamps is None else as_float_array(timestamps, "timestamps")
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
            "dt",
        }
        unknown = set(changes) - allowed
        if unknown:
            raise DataError(f"replace() got unknown fields {sorted(unknown)}; allowed: {allowed}")
        positions = changes.get("positions", self.positions)
        timestamps = changes.get("timestamps")
        if lengths is not None or (
            isinstance(positions, np.ndarray | torch.Tensor) and positions.ndim == 3
        ):
            pos = as_float_array(positions, "positions")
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
                tim = as_float_array(timestamps, "timestamps")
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
        dt = changes.get("dt", self.dt if timestamps is None else None)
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
            dt=dt,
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
            for problem in find_sample_problems(p, t, min_samples=min_samples):
                out.append(dataclasses.replace(problem, index=i, trajectory_id=str(self.ids[i])))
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
            and self.dt == other.dt
            and self.has_timestamps == other.has_timestamps
            and all(same(a, b) for a, b in zip(self.positions, other.positions, strict=True))
            and (
                self.timestamps is None
                or all(same(a, b) for a, b in zip(self.timestamps, other.timestamps, strict=True))
            )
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
            if self.timestamps is not None:
                add_bytes("timestamps", np.concatenate(self.timestamps))
            else:
                h.update(f"timestamps:none:dt={self.dt!r}|".encode())
        add_values("ids", self.ids)
        add_values("labels", self.labels)
        add_values("groups", self.groups)
        if self.queries is None:
            h.update(b"queries:none|")
        else:
            add_bytes("queries", self.queries)
        return h.hexdigest()

    # ---------------------------------------------------------------- storage

    def to_long_columns(self) -> dict[str, np.ndarray]:
        """Columns of the long format, one row per sample (see ``docs/data_format.md``)."""
        return long_columns(self)

    def to_parquet(self, path: str | Path) -> Path:
        """Write the long format (one row per sample) to a Parquet file.

        Columns: ``trajectory_id`` (string), ``t`` (absent for a set without timestamps), one
        column per coordinate name, ``label`` and ``subject`` (when present), ``q0, q1, ...``
        (queries, repeated on every row of a trajectory). Name, coordinate names, dtypes, value
        kinds, ``dt`` and ``metadata`` are stored as JSON in the Parquet schema metadata (key
        ``aldmp_torch``). Reading it back with :meth:`from_parquet` gives an equal set
        (:meth:`equals`).
        """
        return write_parquet(self, path)

    @classmethod
    def from_parquet(cls, path: str | Path) -> TrajectorySet:
        """Read a file written by :meth:`to_parquet`.

        Files in the long format written by other tools (without the ``aldmp_torch`` schema
        document) are refused with a pointer to :func:`aldmp_torch.datasets.load_long`, which
        reads them and checks their sample values.
        """
        return read_parquet(cls, path)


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
        kinds = {value_kind(getattr(s, attr)) for s in sets if len(s)}
        if len(kinds) > 1:
            raise DataError(
                f"cannot concatenate {attr} of different kinds {sorted(map(str, kinds))}"
            )
    if sets[0].queries is not None and len({s.queries.shape[1] for s in sets}) > 1:
        raise DataError("cannot concatenate queries of different dimensions")
    timing = {(s.has_timestamps, s.dt) for s in sets}
    if len(timing) > 1:
        raise DataError(
            "cannot concatenate sets with timestamps and sets without (or with different dt): "
            f"{sorted((s.name, s.has_timestamps, s.dt) for s in sets)}"
        )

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
        timestamps=None if not sets[0].has_timestamps else [t for s in sets for t in s.timestamps],
        labels=join("labels"),
        groups=join("groups"),
        queries=join("queries"),
        ids=ids,
        coord_names=names,
        metadata=metadata,
        name=name if name is not None else "+".join(s.name for s in sets),
        dt=sets[0].dt,
    )
    return out._keep_value_dtypes(sets[0])
