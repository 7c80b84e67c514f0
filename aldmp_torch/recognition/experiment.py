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

Its jobs live in modules of their own, whose public names this module re-exports:
:mod:`~aldmp_torch.recognition.experiment_config` (:func:`check_config`),
:mod:`~aldmp_torch.recognition.experiment_data` (data set, caches, splits),
:mod:`~aldmp_torch.recognition.experiment_warps` (the warped test sets),
:mod:`~aldmp_torch.recognition.experiment_features` (cached, timed features),
:mod:`~aldmp_torch.recognition.experiment_models` (fitting and scoring) and
:mod:`~aldmp_torch.recognition.experiment_results` (metric names, in its docstring, and tables).
This module holds :func:`run` and the steps of it that log.
"""

from __future__ import annotations

import copy
import logging
import math
import re
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from aldmp_torch._specs import build
from aldmp_torch.recognition.experiment_config import _mapping, check_config
from aldmp_torch.recognition.experiment_data import (
    _check_class_counts,
    _dataset_params,
    _split_settings,
    clear_cache,
    load_dataset,
    make_splits,
)
from aldmp_torch.recognition.experiment_data import check_data as _check_loaded_data
from aldmp_torch.recognition.experiment_features import compute_features
from aldmp_torch.recognition.experiment_models import (
    _classifier_factory,
    _Evaluation,
    _fit_and_evaluate,
    _log_models,
    _Model,
    _peer_factory,
)
from aldmp_torch.recognition.experiment_results import (
    COST_COLUMNS,
    ORIGINAL,
    RAW_FEATURE,
    RESAMPLED,
    TABLE_METRICS,
    format_table,
    parse_result_key,
    result_key,
    summarize,
)
from aldmp_torch.recognition.experiment_stream import check_streamed, is_streamed, stream_features
from aldmp_torch.recognition.experiment_warps import make_test_sets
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
    "TABLE_METRICS",
    "COST_COLUMNS",
]


def check_data(cfg: Mapping[str, Any]) -> None:
    """Refuse data errors before a tracked run is created.

    An in-memory data set is loaded and its class counts checked
    (:func:`~aldmp_torch.recognition.experiment_data.check_data`); a streamed one is planned
    (its layout and columns) and what needs the samples refused
    (:func:`~aldmp_torch.recognition.experiment_stream.check_streamed`), its samples are read in
    :func:`run`.
    """
    if is_streamed(cfg["dataset"]):
        check_streamed(cfg)
    else:
        _check_loaded_data(cfg)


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
    streamed = is_streamed(cfg["dataset"])
    if streamed:  # features batch by batch: the samples are never held (experiment_stream)
        log.info("streaming the data set %s ...", cfg["dataset"].get("name", ""))
        ts, test_sets, X, feature_seconds, stream_seconds = stream_features(cfg, features, show)
    else:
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
    if streamed:
        logger.log_metrics(
            {
                f"time/features{'' if t == ORIGINAL else f'_{t}'}/{f}": s
                for (f, t), s in stream_seconds.items()
            }
        )
    else:
        test_sets = make_test_sets(ts, cfg)
        logger.log_metrics({"time/load_and_warp": time.perf_counter() - t0})

        # 2. features, once per feature type and test set ------------------------------------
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
    _log_models(cfg, models, features, X, ts, used, labels, seeds[0], logger, split_cfg)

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
