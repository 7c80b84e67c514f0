"""The action-recognition experiment of Sec. 6 as one plain function.

:func:`run` takes a plain (already resolved) configuration dict and a
:class:`~aldmp_torch.runlog.RunLogger` and returns the final metrics. It knows nothing about
Hydra or MLflow; :mod:`aldmp_torch.cli` composes the configuration and opens the MLflow run.

Protocol (Sec. 6.1 / 6.2):

1. Load the data set (``cfg["dataset"]["loader"]``, a ``_target_`` spec returning a
   ``TrajectorySet``) and build the time-warped copies configured under ``cfg["warp"]``.
2. Compute every feature type (``cfg["features"]``: name -> transformer spec) once on the
   original and on each warped set; trajectories that fail any of them are left out of every
   split (listed in ``skipped.csv``) so that all methods see the same trajectories.
3. For each seed and split (``cfg["split"]``: stratified train ratios, or subjects held out),
   fit every feature x classifier pair (``cfg["classifier"]``) and every peer on raw
   trajectories (``cfg["peers"]``) on the *unwarped* training set only, and evaluate on the
   original test set and on each warped copy of the same test trajectories.
4. Log every result as soon as it exists under :func:`result_key` names, keep the growing
   result tables as artifacts, and at the end log means and spreads over seeds, confusion
   matrices, and print a short table.

Metric names
------------
``<metric>/<feature>/<classifier>/<split>/s<seed>`` on the original test set and
``<metric>_<testset>/<feature>/<classifier>/<split>/s<seed>`` on a warped one (``testset`` is
``warped`` or ``warped<strength>``), e.g. ``accuracy/aldmp/linear_svm/r0.2/s0`` and
``accuracy_warped/aldmp/linear_svm/r0.2/s0``. ``<split>`` is ``r<ratio>`` for the ratio protocol
and the protocol's name otherwise. Peers use the feature name ``raw``. Means and standard
deviations over seeds end in ``/mean`` and ``/std`` instead of ``/s<seed>``;
:func:`parse_result_key` reads any of them back.
"""

from __future__ import annotations

import copy
import inspect
import json
import logging
import math
import re
import time
import warnings
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from aldmp_torch._specs import build, import_target, is_spec
from aldmp_torch.errors import ConfigError, DataError
from aldmp_torch.runlog import NullLogger, RunLogger

log = logging.getLogger(__name__)

__all__ = [
    "run",
    "check_config",
    "build",
    "load_dataset",
    "check_data",
    "make_test_sets",
    "compute_features",
    "make_splits",
    "result_key",
    "parse_result_key",
    "summarize",
    "format_table",
    "clear_cache",
    "RAW_FEATURE",
    "ORIGINAL",
    "RESAMPLED",
]

#: Feature name under which peers (methods on raw trajectories) are reported.
RAW_FEATURE = "raw"
#: Name of the unwarped test set.
ORIGINAL = "original"
#: Name of the unwarped test set resampled like the warped ones (``warp.reference``).
RESAMPLED = "resampled"
#: Metrics kept in the result tables (``classification_metrics`` also gives per-class recall).
TABLE_METRICS = ("accuracy", "balanced_accuracy", "macro_f1")
#: Cost columns of the result tables (seconds): the fit, one trajectory's share of a batch
#: prediction (features included) and one ``predict`` call on a single trajectory.
COST_COLUMNS = ("fit_time", "time_per_trajectory", "latency_single")

_PROTOCOLS = ("ratio", "subjects", "cross_subject")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_KEY = re.compile(
    r"^(?P<metric>[^/]+?)(?:_(?P<testset>warped[^/]*|resampled))?/(?P<feature>[^/]+)/(?P<classifier>[^/]+)"
    r"/(?P<split>[^/]+)/(?P<which>s-?\d+|mean|std)$"
)
_CACHE_SIZE = 32
#: Warnings expected when a class has only a few training trajectories (small train ratios):
#: scikit-learn's "could be a regression" hint and the reduced grid-search folds. Other
#: warnings of the fits are collected and reported once per run (``fit_warnings.csv``).
_SMALL_CLASS_WARNINGS = (
    "The number of unique classes is greater than 50% of the number of samples",
    "SafeGridSearchCV: the smallest class has",
)
_DATA_CACHE: OrderedDict[str, Any] = OrderedDict()
_FEATURE_CACHE: OrderedDict[str, tuple[np.ndarray, float]] = OrderedDict()


# --------------------------------------------------------------------------------------------
# configuration helpers (pure)
# --------------------------------------------------------------------------------------------


def _spec_key(*parts: Any) -> str:
    return json.dumps(parts, sort_keys=True, default=str)


def _mapping(cfg: Mapping[str, Any], key: str) -> dict[str, Any]:
    value = cfg.get(key)
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(f"{key} must be a mapping name -> settings, got {value!r}")
    return dict(value)


def _check_name(name: str, group: str) -> None:
    if not _NAME.match(str(name)) or "_warped" in str(name):
        raise ConfigError(
            f"{group} name {name!r} must start with a letter or digit and contain only letters, "
            "digits, '_', '-', '.' (and not '_warped'); it becomes part of metric names"
        )


def _split_settings(cfg: Mapping[str, Any]) -> dict[str, Any]:
    split = dict(cfg.get("split") or {})
    split.setdefault("protocol", "ratio")
    split.setdefault("seeds", [int(cfg.get("seed", 0))])
    if split["protocol"] == "ratio":
        split.setdefault("ratios", [0.2])
    return split


def check_config(cfg: Mapping[str, Any]) -> None:
    """Check a recognition configuration before anything is loaded.

    Raises
    ------
    ConfigError
        The first problem found, naming the key and the allowed values.
    """
    if not isinstance(cfg, Mapping):
        raise ConfigError(f"the configuration must be a mapping, got {type(cfg).__name__}")
    task = cfg.get("task", "recognition")
    if task != "recognition":
        raise ConfigError(f"task={task!r}: this experiment runs task=recognition")
    dataset = cfg.get("dataset")
    if not isinstance(dataset, Mapping) or not is_spec(dataset.get("loader")):
        raise ConfigError(
            "dataset.loader must be a mapping with a '_target_' (a function returning a "
            "TrajectorySet); pick a data set with dataset=<name> (see configs/dataset/)"
        )
    import_target(dataset["loader"]["_target_"], "dataset.loader")

    features = _mapping(cfg, "features")
    peers = _mapping(cfg, "peers")
    classifiers = _mapping(cfg, "classifier")
    if not features and not peers:
        raise ConfigError(
            "no feature type selected: set features=[aldmp,dmp,bspline] (configs/features/) "
            "or at least one peer (peers=[dtw_1nn])"
        )
    for name, spec in features.items():
        _check_name(name, "feature")
        if name == RAW_FEATURE:
            raise ConfigError(f"feature name {RAW_FEATURE!r} is reserved for the peers")
        if not is_spec(spec):
            raise ConfigError(
                f"features.{name} must have a '_target_' (a transformer class such as "
                "aldmp_torch.features.ALDMPFeatures), got "
                f"{spec!r}; see configs/features/"
            )
        import_target(spec["_target_"], f"features.{name}")
    if features and not classifiers:
        raise ConfigError(
            "no classifier selected: set classifier=[linear_svm] (configs/classifier/: "
            "linear_svm, rbf_svm, logreg_torch, mlp_torch)"
        )
    from aldmp_torch.recognition.classifiers import CLASSIFIER_KINDS

    for name, spec in classifiers.items():
        _check_name(name, "classifier")
        if is_spec(spec):  # any scikit-learn-compatible classifier by _target_
            import_target(spec["_target_"], f"classifier.{name}")
            continue
        if not isinstance(spec, Mapping) or spec.get("kind") not in CLASSIFIER_KINDS:
            kind = spec.get("kind") if isinstance(spec, Mapping) else spec
            raise ConfigError(
                f"classifier.{name}.kind={kind!r} is not a classifier kind; allowed: "
                f"{', '.join(CLASSIFIER_KINDS)}, or a _target_ (a scikit-learn classifier class)"
            )
    for name, spec in peers.items():
        _check_name(name, "peer")
        if not is_spec(spec):
            raise ConfigError(f"peers.{name} must have a '_target_' (see configs/peers/)")
        import_target(spec["_target_"], f"peers.{name}")

    split = _split_settings(cfg)
    if split["protocol"] not in _PROTOCOLS:
        raise ConfigError(
            f"split.protocol={split['protocol']!r} is unknown; allowed: {', '.join(_PROTOCOLS)}"
        )
    seeds = split["seeds"]
    if (
        not isinstance(seeds, Sequence)
        or isinstance(seeds, str)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
    ):
        raise ConfigError(f"split.seeds must be a non-empty list of integers, got {seeds!r}")
    if split["protocol"] == "ratio":
        ratios = split["ratios"]
        if isinstance(ratios, int | float):
            ratios = [ratios]
        if not isinstance(ratios, Sequence) or isinstance(ratios, str) or not ratios:
            raise ConfigError(f"split.ratios must be a non-empty list, got {ratios!r}")
        for ratio in ratios:
            if (
                isinstance(ratio, bool)
                or not isinstance(ratio, int | float)
                or not 0.0 < float(ratio) < 1.0
            ):
                raise ConfigError(
                    f"split.ratios: {ratio!r} is not a train ratio in (0, 1) (exclusive); use "
                    "e.g. split.ratios=[0.1,0.2,0.3,0.4,0.5]"
                )
    _warp_specs(cfg)  # validates the warp section
    for name, spec in features.items():
        _dry_fit_features(name, spec)
    for name, spec in classifiers.items():
        _dry_fit_classifier(name, spec)


def _check_param_types(estimator: Any, spec: Mapping[str, Any], where: str) -> None:
    """A number, flag or word given where the estimator's default is of another kind."""
    import inspect

    defaults = {k: p.default for k, p in inspect.signature(type(estimator)).parameters.items()}
    for key, value in spec.items():
        default = defaults.get(key, inspect.Parameter.empty)
        if isinstance(default, bool):
            wrong, kind = not isinstance(value, bool), "true or false"
        elif isinstance(default, int | float):
            wrong = isinstance(value, bool) or not isinstance(value, int | float)
            kind = "a number"
        else:
            continue
        if wrong:
            raise ConfigError(f"{where}.{key}={value!r} is not {kind} (default {default!r})")


def _dry_fit_features(name: str, spec: Mapping[str, Any]) -> None:
    """Build the transformer and fit it on two small trajectories: its parameters are checked
    before any data is loaded or any run is created."""
    from aldmp_torch.recognition.classifiers import resolve_device

    where = f"features.{name}"
    transformer = build(spec, where=where)
    _check_param_types(transformer, spec, where)
    params = transformer.get_params() if hasattr(transformer, "get_params") else {}
    if "device" in params:
        try:
            resolve_device(params["device"])
        except ConfigError as exc:
            raise ConfigError(f"{where}.{exc}") from None
    if not hasattr(transformer, "fit"):
        return
    line = np.linspace(0.0, 1.0, 12)
    dummy = np.stack([np.stack([line, line**2], -1), np.stack([line, np.sin(line)], -1)])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            transformer.fit(dummy)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: invalid parameter value ({exc})") from None


def _dry_fit_classifier(name: str, spec: Mapping[str, Any]) -> None:
    """Build the classifier and fit it on a small separable problem (two classes of three):
    every parameter and grid value is checked by the classifier itself, before any run."""
    from sklearn.model_selection import ParameterGrid

    where = f"classifier.{name}"
    rng = np.random.default_rng(0)
    X = np.concatenate([rng.normal(0, 0.1, (3, 3)), rng.normal(1, 0.1, (3, 3))])
    y = np.array([0, 0, 0, 1, 1, 1])
    try:
        _classifier_factory(spec)(0)  # unknown parameters, bad grid keys
        params = dict(spec.get("params") or {})
        max_iter = params.get("max_iter")
        if isinstance(max_iter, int) and not isinstance(max_iter, bool) and max_iter > 2:
            params["max_iter"] = 2  # a valid iteration count: checking needs no convergence
        # the grid search would score a bad grid value as NaN and go on: fit each one alone
        points = list(ParameterGrid(dict(spec["grid"]))) if spec.get("grid") else []
        for point in [{}, *points[:50]]:
            if point:
                where = f"classifier.{name}.grid point {point}"
            alone = {**dict(spec), "grid": None, "params": {**params, **point}}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                _classifier_factory(alone)(0).fit(X, y)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: invalid parameter value ({str(exc).strip()})") from None


# --------------------------------------------------------------------------------------------
# data, warps, features, splits
# --------------------------------------------------------------------------------------------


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


@dataclass
class _WarpSpec:
    name: str
    spec: dict[str, Any]
    strength: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def _warp_specs(cfg: Mapping[str, Any]) -> list[_WarpSpec]:
    warp = cfg.get("warp") or {}
    if not isinstance(warp, Mapping):
        raise ConfigError(f"warp must be a mapping (see configs/warp/), got {warp!r}")
    out: list[_WarpSpec] = []
    for name, spec in dict(warp.get("tests") or {}).items():
        if not str(name).startswith("warped"):
            raise ConfigError(f"warp.tests.{name}: test set names must start with 'warped'")
        _check_name(name, "warp test set")
        if not is_spec(spec):
            raise ConfigError(f"warp.tests.{name} must have a '_target_' (a warp function)")
        out.append(_WarpSpec(str(name), dict(spec)))
    reference = warp.get("reference")
    if reference:
        if not is_spec(reference):
            raise ConfigError(
                "warp.reference must have a '_target_' (a warp function, e.g. "
                "aldmp_torch.datasets.warps.warp_set with warp: resample)"
            )
        out.append(_WarpSpec(RESAMPLED, dict(reference)))
    sweep = warp.get("sweep")
    if sweep:
        if not is_spec(sweep):
            raise ConfigError("warp.sweep must have a '_target_' (a warp function)")
        sweep = dict(sweep)
        strengths = sweep.pop("strengths", None)
        param = sweep.pop("strength_param", "strength")
        if not isinstance(strengths, Sequence) or isinstance(strengths, str) or not strengths:
            raise ConfigError(f"warp.sweep.strengths must be a non-empty list, got {strengths!r}")
        for s in strengths:
            if isinstance(s, bool) or not isinstance(s, int | float) or s < 0:
                raise ConfigError(f"warp.sweep.strengths: {s!r} is not a strength >= 0")
            out.append(_WarpSpec(f"warped{float(s):g}", sweep, float(s), {param: s}))
    names = [w.name for w in out]
    if len(set(names)) != len(names):
        raise ConfigError(f"warp: duplicate test set names {names}")
    return out


def make_test_sets(ts: Any, cfg: Mapping[str, Any]) -> dict[str, tuple[Any, np.ndarray]]:
    """The original set and each configured time-warped copy of it, by test-set name.

    Every warp function takes the TrajectorySet first and returns one with the same
    trajectories (ids, labels) at a different timing; the whole set is warped once and the
    test indices of every split are taken from it. A warp may leave out trajectories it cannot
    warp (``on_error="skip"``); they are matched back by id.

    Returns
    -------
    dict of str -> (TrajectorySet, rows)
        ``rows[j]`` is the index in ``ts`` of trajectory ``j`` of the warped set.
    """
    sets: dict[str, tuple[Any, np.ndarray]] = {ORIGINAL: (ts, np.arange(len(ts)))}
    position = {str(tid): i for i, tid in enumerate(ts.ids)}
    for warp in _warp_specs(cfg):
        key = _spec_key(ts.fingerprint(), warp.spec, warp.extra)
        if key in _DATA_CACHE:
            sets[warp.name] = _DATA_CACHE[key]
            continue
        start = time.perf_counter()
        log.info("warping the test set %r (%d trajectories) ...", warp.name, len(ts))
        warped = build(warp.spec, ts, where=f"warp.{warp.name}", **warp.extra)
        log.info("warped %r in %.1f s", warp.name, time.perf_counter() - start)
        try:
            rows = np.array([position[str(tid)] for tid in warped.ids], dtype=np.int64)
        except KeyError as exc:
            raise DataError(
                f"warp {warp.name}: returned trajectory id {exc.args[0]!r}, which is not in the "
                "data set; a warp must keep the ids"
            ) from None
        sets[warp.name] = _remember(_DATA_CACHE, key, (warped, rows))
    return sets


def compute_features(spec: Mapping[str, Any], ts: Any, *, where: str = "features") -> tuple:
    """Features of every trajectory of ``ts`` for one transformer spec (cached in memory).

    Returns
    -------
    X : ndarray, shape (n, n_features)
        Rows of trajectories the transformer could not encode are NaN.
    seconds : float
        Extraction time (of the first computation when cached).
    cached : bool
    """
    key = _spec_key(ts.fingerprint(), spec)
    if key in _FEATURE_CACHE:
        _FEATURE_CACHE.move_to_end(key)
        X, seconds = _FEATURE_CACHE[key]
        return X, seconds, True
    transformer = build(spec, where=where)
    _warm_up(transformer, ts)
    start = time.perf_counter()
    X = np.asarray(transformer.fit_transform(ts), dtype=np.float64)
    seconds = time.perf_counter() - start
    if X.ndim != 2 or X.shape[0] != len(ts):
        raise DataError(
            f"{where}: transformer returned shape {X.shape} for {len(ts)} trajectories; expected "
            "(n, n_features)"
        )
    _remember(_FEATURE_CACHE, key, (X, seconds))
    return X, seconds, False


def _warm_up(transformer: Any, ts: Any) -> None:
    """Run a copy of ``transformer`` on two trajectories of ``ts``, so that one-off costs
    (numba compiling or loading its cached kernels, lazy imports) stay out of the timed
    extraction. Whatever goes wrong here is left to the timed call, which reports it."""
    from sklearn.base import clone

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            clone(transformer).fit_transform(ts.subset(np.arange(min(2, len(ts)))))
    except Exception:  # the real extraction right after raises it properly
        log.debug("warm-up of %s failed; timing includes one-off costs", type(transformer))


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


# --------------------------------------------------------------------------------------------
# result names and tables (pure)
# --------------------------------------------------------------------------------------------


def result_key(
    metric: str, feature: str, classifier: str, split: str, seed: int | str, testset: str = ORIGINAL
) -> str:
    """Metric name of one result (see the module docstring); ``seed`` may be "mean" / "std"."""
    which = seed if isinstance(seed, str) else f"s{int(seed)}"
    head = metric if testset == ORIGINAL else f"{metric}_{testset}"
    return f"{head}/{feature}/{classifier}/{split}/{which}"


def parse_result_key(key: str) -> dict[str, Any] | None:
    """Inverse of :func:`result_key`; None for other metric names.

    Returns
    -------
    dict or None
        ``metric, testset, feature, classifier, split, ratio (float or NaN), strength (float or
        NaN; 0 for the original, NaN for an unnamed warp), seed (int or None), stat
        ("value", "mean" or "std")``.
    """
    match = _KEY.match(key)
    if match is None:
        return None
    parts = match.groupdict()
    testset = parts["testset"] or ORIGINAL
    split = parts["split"]
    ratio = float("nan")
    if split.startswith("r"):
        try:
            ratio = float(split[1:])
        except ValueError:
            pass
    strength = 0.0 if testset == ORIGINAL else float("nan")
    if testset.startswith("warped") and len(testset) > len("warped"):
        try:
            strength = float(testset[len("warped") :])
        except ValueError:
            pass
    which = parts["which"]
    per_seed = which not in ("mean", "std")
    return {
        "metric": parts["metric"],
        "testset": testset,
        "feature": parts["feature"],
        "classifier": parts["classifier"],
        "split": split,
        "ratio": ratio,
        "strength": strength,
        "seed": int(which[1:]) if per_seed else None,
        "stat": "value" if per_seed else which,
    }


def summarize(results: pd.DataFrame, metrics: Sequence[str] = TABLE_METRICS) -> pd.DataFrame:
    """Mean and standard deviation over seeds.

    Parameters
    ----------
    results : DataFrame
        One row per (seed, split, feature, classifier, testset) with the metric columns.

    Returns
    -------
    DataFrame
        One row per (feature, classifier, split, testset): ``n_seeds``, ``<metric>_mean``,
        ``<metric>_std`` (0 for a single seed) for each metric present, and the mean of the
        cost columns present (``fit_time``, ``time_per_trajectory``, ``latency_single``).
    """
    keys = ["feature", "classifier", "split", "testset"]
    present = [m for m in metrics if m in results.columns]
    if results.empty:
        return pd.DataFrame(columns=[*keys, "n_seeds"])
    grouped = results.groupby(keys, sort=False, dropna=False)
    out = grouped.size().rename("n_seeds").to_frame()
    for metric in present:
        out[f"{metric}_mean"] = grouped[metric].mean()
        out[f"{metric}_std"] = grouped[metric].std(ddof=0).fillna(0.0)
    for cost in COST_COLUMNS:
        if cost in results.columns:
            out[cost] = grouped[cost].mean()
    return out.reset_index()


def _cell(mean: float, std: float, n: int) -> str:
    if not np.isfinite(mean):
        return "-"
    return f"{100 * mean:5.1f}" + (f" ± {100 * std:4.1f}" if n > 1 else "")


def format_table(summary: pd.DataFrame, metric: str = "accuracy") -> str:
    """A short text table: one row per feature x classifier x split, one column per test set,
    ``mean ± std`` of ``metric`` in percent."""
    if summary.empty or f"{metric}_mean" not in summary.columns:
        return "(no results)"
    testsets = list(dict.fromkeys(summary["testset"]))
    rows = []
    for (feature, classifier, split), part in summary.groupby(
        ["feature", "classifier", "split"], sort=False
    ):
        row = {"feature": feature, "classifier": classifier, "split": split}
        for _, r in part.iterrows():
            row[r["testset"]] = _cell(r[f"{metric}_mean"], r[f"{metric}_std"], int(r["n_seeds"]))
        rows.append(row)
    table = pd.DataFrame(rows, columns=["feature", "classifier", "split", *testsets]).fillna("-")
    header = f"{metric} (%), mean ± std over seeds"
    return header + "\n" + table.to_string(index=False)


# --------------------------------------------------------------------------------------------
# the experiment
# --------------------------------------------------------------------------------------------


@dataclass
class _Model:
    feature: str
    classifier: str
    make: Callable[[int], Any]
    is_peer: bool


def _classifier_factory(spec: Mapping[str, Any]) -> Callable[[int], Any]:
    from aldmp_torch.recognition.classifiers import make_classifier

    spec = dict(spec)
    params = dict(spec.get("params") or {})
    options = {k: spec[k] for k in ("grid", "cv", "scale", "with_proba", "n_jobs") if k in spec}

    def make(seed: int) -> Any:
        kind = spec["_target_"] if "_target_" in spec else spec["kind"]
        return make_classifier(kind, random_state=seed, **options, **params)

    make(0)  # fail early on unknown parameters
    return make


def _peer_factory(name: str, spec: Mapping[str, Any]) -> Callable[[int], Any]:
    spec = dict(spec)

    def make(seed: int) -> Any:
        model = build(spec, where=f"peers.{name}")
        if "random_state" in model.get_params() and "random_state" not in spec:
            model.set_params(random_state=seed)
        return model

    make(0)
    return make


def _dataset_params(cfg: Mapping[str, Any], ts: Any) -> dict[str, Any]:
    classes, counts = np.unique(ts.labels, return_counts=True)
    lengths = np.array([len(p) for p in ts.positions])
    return {
        "dataset.fingerprint": ts.fingerprint(),
        "dataset.n_trajectories": len(ts),
        "dataset.n_classes": int(classes.shape[0]),
        "dataset.dim": int(ts.positions[0].shape[1]) if len(ts) else 0,
        "dataset.min_class_size": int(counts.min()),
        "dataset.length_min": int(lengths.min()),
        "dataset.length_median": float(np.median(lengths)),
        "dataset.length_max": int(lengths.max()),
        "dataset.loaded_name": ts.name or str(cfg["dataset"].get("name", "")),
    }


def _log_confusions(
    logger: RunLogger,
    confusions: dict[tuple[str, str, str, str], np.ndarray],
    classes: np.ndarray,
    last_split: str,
) -> None:
    from aldmp_torch.recognition.metrics import plot_confusion_matrix

    for (feature, classifier, split, testset), matrix in confusions.items():
        if split != last_split or re.match(r"^warped\d", testset):
            continue  # figures for the last split and the named test sets; the CSV has all
        title = f"{feature} / {classifier} / {split} / {testset} (summed over seeds)"
        figure = plot_confusion_matrix(matrix, classes, title)
        logger.log_figure(figure, f"confusion/{feature}_{classifier}_{split}_{testset}.png")


def _compute_all_features(
    features: Mapping[str, Any],
    test_sets: Mapping[str, tuple[Any, np.ndarray]],
    ts: Any,
    logger: RunLogger,
    show: bool,
) -> tuple[dict[tuple[str, str], np.ndarray], dict[str, float]]:
    """Features of every (feature type, test set), rows in the order of ``ts`` (NaN: missing).

    Returns the features and, per feature type, the seconds of one trajectory's extraction
    (median over the test sets computed here, so that one-off compilation does not count).
    """
    X: dict[tuple[str, str], np.ndarray] = {}
    per_set: dict[str, list[float]] = {}
    jobs = [(f, t) for f in features for t in test_sets]
    log.info("features: %s on %s", ", ".join(features), ", ".join(test_sets))
    for feature, testset in tqdm(jobs, desc="features", disable=not show, leave=False):
        tset, set_rows = test_sets[testset]
        values, seconds, cached = compute_features(
            features[feature], tset, where=f"features.{feature}"
        )
        log.debug("features %s of %s: %.2f s%s", feature, testset, seconds, " (cached)" * cached)
        full = np.full((len(ts), values.shape[1]), np.nan)
        full[set_rows] = values
        X[feature, testset] = full
        suffix = "" if testset == ORIGINAL else f"_{testset}"
        if not cached:
            per_set.setdefault(feature, []).append(seconds / max(len(tset), 1))
        logger.log_metrics(
            {
                f"time/features{suffix}/{feature}": seconds,
                f"time/features_per_trajectory{suffix}/{feature}": seconds / max(len(tset), 1),
            }
        )
        if cached:
            logger.set_tags({f"aldmp.features_cached.{feature}": "true"})
    # the median over the test sets: the first set also pays one-off compilation (numba)
    per_trajectory = {f: float(np.median(v)) for f, v in per_set.items()}
    return X, per_trajectory


def _usable_rows(
    ts: Any,
    test_sets: Mapping[str, tuple[Any, np.ndarray]],
    X: Mapping[tuple[str, str], np.ndarray],
    logger: RunLogger,
) -> np.ndarray:
    """Rows present in every test set and encoded by every feature type (others: skipped.csv)."""
    labels_all = np.asarray(ts.labels)
    valid = np.ones(len(ts), dtype=bool)
    for _, set_rows in test_sets.values():
        present = np.zeros(len(ts), dtype=bool)
        present[set_rows] = True
        valid &= present
    for (feature, testset), values in X.items():
        good = np.isfinite(values).all(axis=1)
        if not good.all():
            bad = np.flatnonzero(~good)
            logger.log_metrics({f"n_invalid/{feature}/{testset}": float(bad.size)})
        valid &= good
    skipped = np.flatnonzero(~valid)
    if skipped.size:
        logger.log_table(
            pd.DataFrame(
                {
                    "index": skipped,
                    "id": np.asarray(ts.ids)[skipped],
                    "label": labels_all[skipped],
                    "reason": [
                        ", ".join(
                            f"{f}/{t}" for (f, t), v in X.items() if not np.isfinite(v[i]).all()
                        )
                        for i in skipped
                    ],
                }
            ),
            "skipped.csv",
        )
        log.warning(
            "note: %d of %d trajectories could not be encoded by every feature type and are "
            "left out of every split (see skipped.csv)",
            skipped.size,
            len(ts),
        )
    logger.log_params({"dataset.n_used": int(valid.sum()), "dataset.n_skipped": int(skipped.size)})
    return np.flatnonzero(valid)


def _fit_kwargs(estimator: Any, split_cfg: Mapping[str, Any], groups: np.ndarray | None) -> dict:
    """``groups`` for the inner folds where the test subjects are unseen (subject protocols)."""
    if groups is None or split_cfg.get("protocol", "ratio") == "ratio":
        return {}
    try:
        accepts = "groups" in inspect.signature(estimator.fit).parameters
    except (TypeError, ValueError):
        accepts = False
    return {"groups": groups} if accepts else {}


def _single_call_latency(
    model: _Model,
    estimator: Any,
    feature_spec: Mapping[str, Any] | None,
    tset: Any,
    repeats: int = 5,
) -> float:
    """Median seconds of one ``predict`` call on one raw trajectory (features included)."""
    one = tset.subset(np.array([0]))
    transformer = None
    if not model.is_peer:
        transformer = build(feature_spec, where=f"features.{model.feature}").fit(one)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        if transformer is None:
            estimator.predict(one)
        else:
            estimator.predict(np.asarray(transformer.transform(one), dtype=np.float64))
        times.append(time.perf_counter() - start)
    return float(np.median(times))


@dataclass
class _Evaluation:
    """Everything one seed x split x model produces."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    confusion_rows: list[dict[str, Any]] = field(default_factory=list)
    confusions: dict[tuple[str, str, str, str], np.ndarray] = field(default_factory=dict)
    fit_warnings: dict[str, int] = field(default_factory=dict)
    selected_views: dict[str, str] = field(default_factory=dict)


def _fit_and_evaluate(
    model: _Model,
    seed: int,
    split_name: str,
    train: np.ndarray,
    test: np.ndarray,
    *,
    ts: Any,
    test_sets: Mapping[str, tuple[Any, np.ndarray]],
    X: Mapping[tuple[str, str], np.ndarray],
    feature_seconds: Mapping[str, float],
    feature_spec: Mapping[str, Any] | None,
    split_cfg: Mapping[str, Any],
    classes: np.ndarray,
    out: _Evaluation,
    latency: bool,
) -> dict[str, float]:
    """Fit one model on the unwarped training rows; evaluate it on every test set."""
    from aldmp_torch.recognition.metrics import classification_metrics, confusion_matrix

    labels_all = np.asarray(ts.labels)
    groups_all = None if ts.groups is None else np.asarray(ts.groups)
    estimator = model.make(seed)
    train_groups = None if groups_all is None else groups_all[train]
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if model.is_peer:
            estimator.fit(ts.subset(train), labels_all[train])
        else:
            kwargs = _fit_kwargs(estimator, split_cfg, train_groups)
            estimator.fit(X[model.feature, ORIGINAL][train], labels_all[train], **kwargs)
    fit_time = time.perf_counter() - start
    if hasattr(estimator, "selected_"):  # an ensemble: which views its inner folds chose
        out.selected_views[f"{model.classifier}/{split_name}/s{seed}"] = ",".join(
            estimator.selected_
        )
    for w in caught:  # reported once per run at the end, not once per fit
        text = f"{w.category.__name__}: {w.message}"
        if not any(m in text for m in _SMALL_CLASS_WARNINGS):
            out.fit_warnings[text] = out.fit_warnings.get(text, 0) + 1
    key_args = (model.feature, model.classifier, split_name, seed)
    logged = {result_key("time_fit", *key_args): fit_time}
    single = float("nan")
    if latency:
        single = _single_call_latency(model, estimator, feature_spec, test_sets[ORIGINAL][0])
        logged[result_key("latency_single", *key_args)] = single
    for testset, (tset, set_rows) in test_sets.items():
        start = time.perf_counter()
        if model.is_peer:
            where_in_set = np.empty(len(ts), dtype=np.int64)
            where_in_set[set_rows] = np.arange(set_rows.size)
            pred = estimator.predict(tset.subset(where_in_set[test]))
        else:
            pred = estimator.predict(X[model.feature, testset][test])
        predict_time = time.perf_counter() - start
        # cost of one trajectory in a batch: the features (computed once for the whole set)
        # plus the classifier's share of the batch prediction
        per_trajectory = predict_time / max(test.size, 1)
        if not model.is_peer:
            per_trajectory += feature_seconds.get(model.feature, 0.0)
        y_true = labels_all[test]
        scores = classification_metrics(y_true, pred, labels=classes)
        for name, value in scores.items():
            name = name.replace("/", ".")  # recall/<class> -> recall.<class>
            logged[result_key(name, *key_args, testset)] = value
        logged[result_key("time_predict", *key_args, testset)] = predict_time
        logged[result_key("time_per_trajectory", *key_args, testset)] = per_trajectory
        out.rows.append(
            {
                "seed": seed,
                "split": split_name,
                "feature": model.feature,
                "classifier": model.classifier,
                "testset": testset,
                "n_train": int(train.size),
                "n_test": int(test.size),
                **{m: scores[m] for m in TABLE_METRICS},
                "fit_time": fit_time,
                "predict_time": predict_time,
                "time_per_trajectory": per_trajectory,
                "latency_single": single if testset == ORIGINAL else float("nan"),
            }
        )
        matrix, _ = confusion_matrix(y_true, pred, labels=classes)
        ckey = (model.feature, model.classifier, split_name, testset)
        out.confusions[ckey] = out.confusions.get(ckey, 0) + matrix
        nz_true, nz_pred = np.nonzero(matrix)
        out.confusion_rows.extend(
            {
                "feature": model.feature,
                "classifier": model.classifier,
                "split": split_name,
                "seed": seed,
                "testset": testset,
                "true": classes[i],
                "predicted": classes[j],
                "count": int(matrix[i, j]),
            }
            for i, j in zip(nz_true, nz_pred, strict=True)
        )
    return logged


def _log_models(
    cfg: Mapping[str, Any],
    models: Sequence[_Model],
    features: Mapping[str, Any],
    X: Mapping[tuple[str, str], np.ndarray],
    ts: Any,
    used: np.ndarray,
    labels: np.ndarray,
    seed: int,
    logger: RunLogger,
) -> None:
    """Trained models, refitted on every usable trajectory (opt out: model_logging: false)."""
    if not cfg.get("model_logging", True):
        return
    from aldmp_torch.recognition.trajectory_classifier import TrajectoryClassifier

    units = (getattr(ts, "metadata", None) or {}).get("units")
    exported = [m for m in models if not m.is_peer]  # peers on raw data are not exported
    for model in models:
        if model.is_peer:  # said in the run rather than skipped silently
            logger.set_tags(
                {
                    f"aldmp.model_not_logged.{model.classifier}": (
                        "a recognizer on raw trajectories (DTW, MiniRocket, arc-length views): "
                        "the pickle-free model format stores feature transformers and feature "
                        "classifiers only"
                    )
                }
            )
    for i, model in enumerate(exported):
        log.info(
            "model %d of %d: refitting %s-%s on all %d trajectories and logging it ...",
            i + 1,
            len(exported),
            model.feature,
            model.classifier,
            len(used),
        )
        estimator = model.make(seed).fit(X[model.feature, ORIGINAL][used], labels)
        fitted = TrajectoryClassifier.from_fitted(
            build(features[model.feature], where=f"features.{model.feature}"),
            estimator,
            n_dims=int(ts.dim),
            coord_names=list(ts.coord_names),
            units=units,
        )
        logger.log_model(
            fitted,
            f"{model.feature}-{model.classifier}",
            tags={"aldmp.dataset_fingerprint": ts.fingerprint()},
        )


def _aggregate(results: pd.DataFrame, logger: RunLogger) -> tuple[pd.DataFrame, dict[str, float]]:
    """Means and spreads over seeds, logged as summary.csv and ``/mean``, ``/std`` metrics."""
    summary = summarize(results)
    logger.log_table(summary, "summary.csv")
    final: dict[str, float] = {}
    for _, r in summary.iterrows():
        for metric in TABLE_METRICS:
            for stat in ("mean", "std"):
                value = float(r[f"{metric}_{stat}"])
                key = result_key(
                    metric, r["feature"], r["classifier"], r["split"], stat, r["testset"]
                )
                final[key] = value
    logger.log_metrics(final)
    return summary, final


def run(cfg: Mapping[str, Any], logger: RunLogger | None = None) -> dict[str, float]:
    """Run the recognition experiment of a configuration and log every result.

    Parameters
    ----------
    cfg : mapping
        Plain, resolved configuration: ``dataset`` (``name``, ``loader``), ``features``
        (name -> transformer spec), ``classifier`` (name -> ``kind``, ``params``, ``grid``,
        ``cv``, ``scale``), ``peers`` (name -> estimator spec on raw trajectories, optional),
        ``split`` (``protocol``, ``ratios``, ``seeds``, ...), ``warp`` (``tests``: name ->
        warp spec; ``sweep``: warp spec with ``strengths``; ``reference``: warp spec of the
        ``resampled`` test set), ``progress`` (bool), ``print_table`` (bool), ``latency``
        (bool: measure the single-call latency of every model).
    logger : RunLogger, optional
        Where results go (default: a :class:`~aldmp_torch.runlog.NullLogger`).

    Returns
    -------
    dict of str -> float
        Mean and standard deviation over seeds of accuracy, balanced accuracy and macro-F1 for
        every feature x classifier x split x test set (:func:`result_key` names ending in
        ``/mean`` and ``/std``).

    Raises
    ------
    ConfigError
        Invalid configuration (checked before any data is loaded).
    DataError
        Missing or unusable data.
    """
    cfg = copy.deepcopy(dict(cfg))
    check_config(cfg)
    logger = logger if logger is not None else NullLogger()
    show = bool(cfg.get("progress", True))
    split_cfg = _split_settings(cfg)
    features = _mapping(cfg, "features")
    classifier_specs = _mapping(cfg, "classifier")
    peers = _mapping(cfg, "peers")

    # 1. data and warped copies ------------------------------------------------------------
    t0 = time.perf_counter()
    log.info("loading the data set %s ...", cfg["dataset"].get("name", ""))
    ts = load_dataset(cfg["dataset"])
    labels_all = np.asarray(ts.labels)
    log.info(
        "loaded %d trajectories, %d classes, %d dims in %.1f s",
        len(ts),
        np.unique(labels_all).size,
        ts.dim if len(ts) else 0,
        time.perf_counter() - t0,
    )
    _check_class_counts(labels_all, split_cfg)
    dataset_params = _dataset_params(cfg, ts)
    logger.log_params(dataset_params)
    logger.set_tags({"aldmp.dataset_fingerprint": ts.fingerprint()})
    logger.log_dataset(
        str(cfg["dataset"].get("name") or ts.name or "dataset"),
        ts.fingerprint(),
        source={"loader": cfg["dataset"].get("loader")},
        profile={k.split(".", 1)[1]: v for k, v in dataset_params.items()},
    )
    test_sets = make_test_sets(ts, cfg)
    logger.log_metrics({"time/load_and_warp": time.perf_counter() - t0})

    # 2. features, once per feature type and test set ----------------------------------------
    X, feature_seconds = _compute_all_features(features, test_sets, ts, logger, show)
    used = _usable_rows(ts, test_sets, X, logger)
    labels = labels_all[used]
    groups = None if ts.groups is None else np.asarray(ts.groups)[used]
    _check_class_counts(labels, split_cfg)
    classes = np.unique(labels)

    # 3. models ------------------------------------------------------------------------------
    models: list[_Model] = []
    for cname, spec in classifier_specs.items():
        make = _classifier_factory(spec)
        models.extend(_Model(f, cname, make, False) for f in features)
    for pname, spec in peers.items():
        models.append(_Model(RAW_FEATURE, pname, _peer_factory(pname, spec), True))

    # 4. seeds x splits x models ---------------------------------------------------------------
    seeds = [int(s) for s in split_cfg["seeds"]]
    out = _Evaluation()
    split_names: list[str] = []
    bar = None
    log.info(
        "fitting and evaluating %d models x %d seeds (%s)",
        len(models),
        len(seeds),
        ", ".join(f"{m.feature}/{m.classifier}" for m in models),
    )
    for seed in seeds:
        splits = make_splits(split_cfg, labels, groups, seed)
        if bar is None:
            bar = tqdm(
                total=len(seeds) * len(splits) * len(models),
                desc="fit+evaluate",
                disable=not show,
            )
        for split_name, (train_local, test_local) in splits.items():
            if split_name not in split_names:
                split_names.append(split_name)
            for model in models:
                bar.set_postfix_str(f"s{seed} {split_name} {model.feature}/{model.classifier}")
                logged = _fit_and_evaluate(
                    model,
                    seed,
                    split_name,
                    used[train_local],
                    used[test_local],
                    ts=ts,
                    test_sets=test_sets,
                    X=X,
                    feature_seconds=feature_seconds,
                    feature_spec=None if model.is_peer else features[model.feature],
                    split_cfg=split_cfg,
                    classes=classes,
                    out=out,
                    latency=bool(cfg.get("latency", False)),
                )
                logger.log_metrics(logged)
                bar.update()
            # the growing tables after every split: a run that dies keeps what it finished
            logger.log_table(pd.DataFrame(out.rows), "results.csv")
            logger.log_table(pd.DataFrame(out.confusion_rows), "confusion_matrices.csv")
    if bar is not None:
        bar.close()
    if out.fit_warnings:
        logger.log_table(
            pd.DataFrame(
                {"warning": list(out.fit_warnings), "fits": list(out.fit_warnings.values())}
            ),
            "fit_warnings.csv",
        )
        for text, count in out.fit_warnings.items():
            log.warning("warning (%d fits): %s", count, text)

    if out.selected_views:
        logger.set_tags({f"aldmp.selected_views.{k}": v for k, v in out.selected_views.items()})
    _log_models(cfg, models, features, X, ts, used, labels, seeds[0], logger)

    # 5. aggregates --------------------------------------------------------------------------
    summary, final = _aggregate(pd.DataFrame(out.rows), logger)
    if out.confusions:
        log.info("logging the confusion matrices ...")
        _log_confusions(logger, out.confusions, classes, split_names[-1])
    if cfg.get("print_table", True):
        name = cfg.get("name") or cfg["dataset"].get("name", "")
        print(f"\n[{name}] {len(used)} trajectories, {len(classes)} classes, seeds {seeds}")
        print(format_table(summary))
    return {k: v for k, v in final.items() if not (isinstance(v, float) and math.isnan(v))}
