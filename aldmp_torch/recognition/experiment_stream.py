"""The recognition experiment on a streamed data set: features extracted batch by batch.

A data set whose ``dataset.loader`` builds a
:class:`~aldmp_torch.datasets.streaming.ParquetTrajectorySource` (``configs/dataset/parquet_stream.yaml``)
is never held in memory: :func:`stream_features` reads it once in batches of whole trajectories
and, for every batch, computes every feature type on the batch and on each time-warped copy of
the batch (the warps of ``cfg["warp"]`` are applied to the batch's trajectories: the paper's
warps are deterministic and the random ones are seeded per trajectory id, so a batch-wise warp
is the warp of the whole set). What the experiment then keeps is a :class:`StreamedSet`: ids,
labels, groups and lengths of the trajectories, and the feature matrices; memory is bounded by
the feature matrices and one batch, not by the samples.

What needs the samples is refused with a clear error: recognizers on raw trajectories
(``peers``: DTW, MiniRocket, the CNN fit the samples themselves) and ``latency`` (a single call
on one raw trajectory). Feature types must learn nothing from the data (the AL-DMP, DMP and
B-spline features: their ``fit`` only records the dimension); a transformer that learns from the
training data (e.g. ``ArcLengthResampler`` choosing joints) is refused. Use the in-memory
``dataset=csv`` (``load_long``, the same rules: ``datasets/streaming.py``) for those.

Public names are re-exported by :mod:`aldmp_torch.recognition.experiment`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aldmp_torch._specs import build
from aldmp_torch.errors import ConfigError, DataError
from aldmp_torch.recognition.experiment_results import ORIGINAL
from aldmp_torch.recognition.experiment_warps import _warp_specs

log = logging.getLogger(__name__)

__all__ = ["StreamedSet", "is_streamed", "open_source", "check_streamed", "stream_features"]

_SOURCE = "aldmp_torch.datasets.streaming.ParquetTrajectorySource"


def is_streamed(dataset_cfg: Mapping[str, Any]) -> bool:
    """Whether ``dataset.loader`` reads the data set in batches (a ParquetTrajectorySource)."""
    loader = dataset_cfg.get("loader") or {}
    return isinstance(loader, Mapping) and loader.get("_target_") == _SOURCE


def open_source(dataset_cfg: Mapping[str, Any]) -> Any:
    """The :class:`~aldmp_torch.datasets.streaming.ParquetTrajectorySource` of the config.

    Planning reads the id column of every file (the layout); the samples are not read.
    """
    spec = dict(dataset_cfg["loader"])
    spec.pop("on_error", None)
    if not spec.get("path"):
        raise ConfigError(
            "dataset.loader.path: give the long-format Parquet file or folder to stream, e.g. "
            "aldmp-run dataset=parquet_stream dataset.loader.path=/data/trajectories.parquet"
        )
    return build(spec, where="dataset.loader")


@dataclass
class StreamedSet:
    """What the experiment keeps of a streamed data set: no samples, one entry a trajectory.

    Stands in for the TrajectorySet where the experiment needs ids, labels, groups, lengths,
    the dimension and a fingerprint; ``subset`` (the samples) is refused.
    """

    ids: np.ndarray
    labels: np.ndarray
    groups: np.ndarray | None
    lengths: np.ndarray
    coord_names: list[str]
    name: str
    digest: str
    metadata: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    @property
    def dim(self) -> int:
        return len(self.coord_names)

    def fingerprint(self) -> str:
        """SHA-256 (hex) of the streamed content: positions and timestamps of every trajectory
        in file order, ids, lengths, labels, groups and coordinate names."""
        return self.digest

    def subset(self, index: Any) -> Any:
        raise ConfigError(
            "this step needs the samples of the trajectories, which a streamed data set does "
            "not keep (peers and latency fit or time raw trajectories); use the in-memory "
            "dataset=csv with dataset.loader.path=... for them"
        )


def check_streamable(cfg: Mapping[str, Any], features: Mapping[str, Any]) -> None:
    """Refuse what a streamed data set cannot do (before anything is read)."""
    if cfg.get("peers"):
        raise ConfigError(
            f"peers {sorted(cfg['peers'])} fit raw trajectories, which a streamed data set does "
            "not keep: use peers=[] with dataset=parquet_stream, or the in-memory dataset=csv "
            "(dataset.loader.path=...) for the peers"
        )
    if cfg.get("latency", False):
        raise ConfigError(
            "latency=true times a call on one raw trajectory, which a streamed data set does not "
            "keep: use latency=false with dataset=parquet_stream"
        )
    for name, spec in features.items():
        transformer = build(spec, where=f"features.{name}")
        if not hasattr(transformer, "extract"):
            raise ConfigError(
                f"features.{name}: {type(transformer).__name__} learns from the data it is "
                "fitted on, so it cannot be computed batch by batch; a streamed data set takes "
                "the feature types that learn nothing (aldmp, dmp, bspline)"
            )


def check_streamed(cfg: Mapping[str, Any]) -> None:
    """What ``check_data`` does for a streamed data set: the refusals of
    :func:`check_streamable` and the source's planning (files, layout, columns)."""
    check_streamable(cfg, dict(cfg.get("features") or {}))
    open_source(cfg["dataset"])


def _batch_set(batch: Any, rows: np.ndarray) -> Any:
    """The trajectories ``rows`` of a batch as a TrajectorySet (for the warp functions)."""
    from aldmp_torch.datasets import TrajectorySet

    lengths = batch.lengths[rows]
    positions = [batch.padded_positions[i, :n] for i, n in zip(rows, lengths, strict=True)]
    times = batch.padded_timestamps
    return TrajectorySet(
        positions=positions,
        timestamps=None
        if times is None
        else [times[i, :n] for i, n in zip(rows, lengths, strict=True)],
        labels=None if batch.labels is None else list(batch.labels[rows]),
        groups=None if batch.groups is None else list(batch.groups[rows]),
        ids=[str(t) for t in batch.ids[rows]],
        coord_names=batch.coord_names,
    )


def stream_features(
    cfg: Mapping[str, Any], features: Mapping[str, Any], show: bool = True
) -> tuple[StreamedSet, dict[str, tuple[Any, np.ndarray]], dict, dict[str, float], dict]:
    """Read the streamed data set once; features of every feature type and test set.

    Returns
    -------
    ts : StreamedSet
        The valid trajectories (data problems are the loader's ``on_error``: ``"raise"`` lists
        them in a DataError, ``"skip"`` leaves them out with one warning).
    test_sets : dict of str -> (StreamedSet, rows)
        The original set and each warp's copy (``rows`` = every trajectory; one a warp could
        not warp has a NaN feature row there).
    X : dict of (feature, test set) -> ndarray, shape (n, n_features)
    per_trajectory : dict of str -> float
        Seconds of one trajectory's features (original set), by feature type.
    seconds : dict of (feature, test set) -> float
        Extraction seconds of each feature matrix.
    """
    from tqdm.auto import tqdm

    from aldmp_torch.datasets.streaming import apply_policy

    dataset_cfg = cfg["dataset"]
    check_streamable(cfg, features)
    on_error = str(dict(dataset_cfg["loader"]).get("on_error", "raise"))
    source = open_source(dataset_cfg)
    warps = _warp_specs(cfg)
    names = [ORIGINAL] + [w.name for w in warps]
    transformers = {}
    for name, spec in features.items():
        line = np.stack([np.zeros(len(source.coord_names)), np.ones(len(source.coord_names))])
        transformer = build(spec, where=f"features.{name}")
        if hasattr(transformer, "progress"):
            transformer.set_params(progress=False)
        transformers[name] = transformer.fit(line[None])  # learns nothing but the dimension
    blocks: dict[tuple[str, str], list[np.ndarray]] = {(f, t): [] for f in features for t in names}
    seconds: dict[tuple[str, str], float] = dict.fromkeys(blocks, 0.0)
    ids, labels, groups, lengths, problems = [], [], [], [], []
    h = hashlib.sha256(f"aldmp_torch.StreamedSet|{json.dumps(source.coord_names)}|".encode())
    warmed = False
    bar = tqdm(total=source.n_rows, unit="rows", desc="stream", disable=not show, leave=False)
    for batch in source:
        bar.update(int(batch.lengths.sum()))
        problems += batch.problems
        if not batch.valid.any():
            continue
        good = batch if batch.valid.all() else batch.select(batch.valid)
        if not warmed:  # one-off costs (numba loading its kernels) stay out of the timing
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for transformer in transformers.values():
                    transformer.extract(good.select(np.arange(len(good)) < 2))
            warmed = True
        mask = np.arange(good.padded_positions.shape[1])[None, :] < good.lengths[:, None]
        h.update(np.ascontiguousarray(good.padded_positions[mask]).tobytes())
        if good.padded_timestamps is not None:
            h.update(np.ascontiguousarray(good.padded_timestamps[mask]).tobytes())
        ids.append(good.ids)
        lengths.append(good.lengths)
        labels.append(good.labels)
        groups.append(good.groups)
        for name, transformer in transformers.items():
            start = time.perf_counter()
            values, _, _ = transformer.extract(good)
            seconds[name, ORIGINAL] += time.perf_counter() - start
            blocks[name, ORIGINAL].append(values)
        if warps:
            small = _batch_set(good, np.arange(len(good)))
            position = {str(t): i for i, t in enumerate(good.ids)}
        for warp in warps:
            warped = build(warp.spec, small, where=f"warp.{warp.name}", **warp.extra)
            rows = np.array([position[str(t)] for t in warped.ids], dtype=np.int64)
            for name, transformer in transformers.items():
                start = time.perf_counter()
                values = np.full((len(good), len(transformer.get_feature_names_out())), np.nan)
                if len(warped):
                    values[rows] = transformer.extract(warped)[0]
                seconds[name, warp.name] += time.perf_counter() - start
                blocks[name, warp.name].append(values)
    bar.close()
    n_good = int(sum(len(i) for i in ids))
    dataset = str(dataset_cfg.get("name") or Path(str(source.path)).stem)
    skipped = apply_policy(
        dataset, list(source.file_problems) + problems, on_error, n_good=n_good, stacklevel=3
    )
    ids_all = np.concatenate(ids).astype(str)
    labels_all = None if labels[0] is None else np.concatenate(labels)
    if labels_all is None:
        raise DataError(
            f"data set {dataset!r} has no labels; recognition needs one class label per trajectory"
        )
    groups_all = None if groups[0] is None else np.concatenate(groups)
    lengths_all = np.concatenate(lengths)
    h.update(json.dumps(ids_all.tolist()).encode())
    h.update(lengths_all.astype(np.int64).tobytes())
    for values in (labels_all, groups_all):
        h.update(json.dumps(None if values is None else [str(v) for v in values]).encode())
    ts = StreamedSet(
        ids=ids_all,
        labels=labels_all,
        groups=groups_all,
        lengths=lengths_all,
        coord_names=source.coord_names,
        name=dataset,
        digest=h.hexdigest(),
        metadata={"skipped": skipped, "source": str(source.path), "streamed": True},
    )
    X = {key: np.concatenate(parts) for key, parts in blocks.items()}
    rows = np.arange(len(ts))
    test_sets = {name: (ts, rows) for name in names}
    per_trajectory = {f: seconds[f, ORIGINAL] / max(len(ts), 1) for f in features}
    log.info("streamed %d trajectories (%d left out) from %s", len(ts), len(skipped), source.path)
    return ts, test_sets, X, per_trajectory, seconds
