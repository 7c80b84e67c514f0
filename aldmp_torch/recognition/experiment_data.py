"""Data and splits of the recognition experiment: the data set (cached per loader spec in this
process), its checks, and the train/test indices of each seed and split.

The in-memory caches of loaded sets, warped copies and features live here;
:func:`clear_cache` empties them. Public names are re-exported by
:mod:`aldmp_torch.recognition.experiment`.
"""

from __future__ import annotations

import json
from collections import OrderedDict
from collections.abc import Mapping
from typing import Any

import numpy as np

from aldmp_torch._specs import build
from aldmp_torch.errors import ConfigError, DataError

__all__ = [
    "load_dataset",
    "check_data",
    "make_splits",
    "clear_cache",
]

_CACHE_SIZE = 32
_DATA_CACHE: OrderedDict[str, Any] = OrderedDict()
_FEATURE_CACHE: OrderedDict[str, tuple[np.ndarray, float]] = OrderedDict()


def _spec_key(*parts: Any) -> str:
    return json.dumps(parts, sort_keys=True, default=str)


def _remember(cache: OrderedDict, key: str, value: Any) -> Any:
    cache[key] = value
    cache.move_to_end(key)
    while len(cache) > _CACHE_SIZE:
        cache.popitem(last=False)
    return value


def clear_cache() -> None:
    """Forget the data sets and features kept in memory between runs of one process."""
    _DATA_CACHE.clear()
    _FEATURE_CACHE.clear()


def load_dataset(dataset_cfg: Mapping[str, Any]) -> Any:
    """Load the data set of ``dataset_cfg["loader"]`` (cached per loader spec in this process).

    Returns
    -------
    TrajectorySet
        With labels.

    Raises
    ------
    DataError
        The loader's errors (missing folder, bad files), or a data set without labels.
    """
    spec = dataset_cfg["loader"]
    key = _spec_key(spec)
    if key in _DATA_CACHE:
        _DATA_CACHE.move_to_end(key)
        return _DATA_CACHE[key]
    ts = build(spec, where="dataset.loader")
    if not hasattr(ts, "positions") or not hasattr(ts, "subset"):
        raise ConfigError(
            f"dataset.loader._target_={spec['_target_']!r} returned {type(ts).__name__}, not a "
            "TrajectorySet"
        )
    if ts.labels is None:
        raise DataError(
            f"data set {dataset_cfg.get('name', ts.name)!r} has no labels; recognition needs "
            "one class label per trajectory"
        )
    return _remember(_DATA_CACHE, key, ts)


def _split_settings(cfg: Mapping[str, Any]) -> dict[str, Any]:
    split = dict(cfg.get("split") or {})
    split.setdefault("protocol", "ratio")
    split.setdefault("seeds", [int(cfg.get("seed", 0))])
    if split["protocol"] == "ratio":
        split.setdefault("ratios", [0.2])
    return split


def check_data(cfg: Mapping[str, Any]) -> None:
    """Load the data set (kept in this process's cache for :func:`run`) and check that it can
    be split, so that a missing folder or too few trajectories is refused before a tracked run
    is created.

    Raises
    ------
    DataError, ConfigError
        The loader's errors; a class too small for the split.
    """
    ts = load_dataset(cfg["dataset"])
    _check_class_counts(np.asarray(ts.labels), _split_settings(cfg))


def _check_class_counts(labels: np.ndarray, split: Mapping[str, Any]) -> None:
    classes, counts = np.unique(labels, return_counts=True)
    if classes.shape[0] < 2:
        raise DataError(
            f"the data set has {classes.shape[0]} class(es) after loading; recognition needs at "
            "least 2"
        )
    if split.get("protocol", "ratio") == "ratio" and split.get("on_singleton", "raise") == "raise":
        single = classes[counts < 2]
        if single.size:
            raise DataError(
                f"{labels.shape[0]} trajectories for {classes.shape[0]} classes: class(es) "
                f"{single.tolist()!r} have fewer than 2 trajectories, so they cannot be in both "
                "the training and the test set; use a larger data set, drop those classes, or "
                "set split.on_singleton=train|drop"
            )


def make_splits(
    split: Mapping[str, Any], labels: np.ndarray, groups: np.ndarray | None, seed: int
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Train/test index arrays by split name (``r<ratio>`` or the protocol name) for one seed."""
    from aldmp_torch.recognition import splits as sp

    protocol = split.get("protocol", "ratio")
    if protocol == "ratio":
        ratios = split.get("ratios", [0.2])
        ratios = [ratios] if isinstance(ratios, int | float) else list(ratios)
        parts = sp.ratio_splits(
            labels, ratios, seed, on_singleton=split.get("on_singleton", "raise")
        )
        return {f"r{float(r):g}": idx for r, idx in parts.items()}
    if groups is None:
        raise DataError(
            f"split.protocol={protocol!r} needs the subject of each trajectory, but the data set "
            "has no groups; use split=ratio"
        )
    if protocol == "subjects":
        train, test = sp.leave_subjects_out(
            groups,
            labels,
            split.get("test_subjects"),
            n_test_subjects=int(split.get("n_test_subjects", 1)),
            seed=seed,
        )
        return {"subjects": (train, test)}
    train, test = sp.cross_subject_split(
        groups,
        labels,
        split.get("train_subjects", "odd"),
        split.get("test_subjects"),
    )
    return {"xsub": (train, test)}


def _dataset_params(cfg: Mapping[str, Any], ts: Any) -> dict[str, Any]:
    classes, counts = np.unique(ts.labels, return_counts=True)
    lengths = np.asarray(ts.lengths)
    return {
        "dataset.fingerprint": ts.fingerprint(),
        "dataset.n_trajectories": len(ts),
        "dataset.n_classes": int(classes.shape[0]),
        "dataset.dim": int(ts.dim) if len(ts) else 0,
        "dataset.min_class_size": int(counts.min()),
        "dataset.length_min": int(lengths.min()),
        "dataset.length_median": float(np.median(lengths)),
        "dataset.length_max": int(lengths.max()),
        "dataset.loaded_name": ts.name or str(cfg["dataset"].get("name", "")),
    }
