"""Model fitting and scoring of the recognition experiment: the feature x classifier pairs and
the peers on raw trajectories, each fitted on the unwarped training rows of one seed x split
and scored (metrics, costs, confusions) on every test set; and the final models, refitted on
every usable trajectory, handed to the run's logger.
"""

from __future__ import annotations

import inspect
import logging
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from aldmp_torch._specs import build
from aldmp_torch.recognition.experiment_results import ORIGINAL, TABLE_METRICS, result_key
from aldmp_torch.runlog import RunLogger

log = logging.getLogger(__name__)

#: Warnings expected when a class has only a few training trajectories (small train ratios):
#: scikit-learn's "could be a regression" hint and the reduced grid-search folds. Other
#: warnings of the fits are collected and reported once per run (``fit_warnings.csv``).
_SMALL_CLASS_WARNINGS = (
    "The number of unique classes is greater than 50% of the number of samples",
    "SafeGridSearchCV: the smallest class has",
)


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
    split_cfg: Mapping[str, Any] | None = None,
) -> None:
    """Trained models, refitted on every usable trajectory (opt out: model_logging: false).

    Feature models are logged as feature transformer + classifier, recognizers on raw
    trajectories (peers) as :class:`~aldmp_torch.recognition.recognizer_model.RecognizerModel`;
    both are refitted as in the evaluation (the inner folds grouped by subject where the split
    protocol is by subject). A recognizer the model file cannot hold (a component without a
    registered writer) is named in the run's tag ``aldmp.model_not_logged.<name>`` with the
    reason, and the run goes on.
    """
    if not cfg.get("model_logging", True):
        return
    from aldmp_torch.errors import ConfigError
    from aldmp_torch.recognition.recognizer_model import RecognizerModel
    from aldmp_torch.recognition.trajectory_classifier import TrajectoryClassifier

    units = (getattr(ts, "metadata", None) or {}).get("units")
    groups = None if ts.groups is None else np.asarray(ts.groups)[used]
    split_cfg = dict(split_cfg or {})
    for i, model in enumerate(models):
        name = f"{model.feature}-{model.classifier}"
        log.info(
            "model %d of %d: refitting %s on all %d trajectories and logging it ...",
            i + 1,
            len(models),
            name,
            len(used),
        )
        estimator = model.make(seed)
        if model.is_peer:
            estimator.fit(ts.subset(used), labels)  # the set's groups reach its inner folds
            fitted = RecognizerModel.from_fitted(
                estimator, n_dims=int(ts.dim), coord_names=list(ts.coord_names), units=units
            )
        else:
            kwargs = _fit_kwargs(estimator, split_cfg, groups)
            estimator.fit(X[model.feature, ORIGINAL][used], labels, **kwargs)
            fitted = TrajectoryClassifier.from_fitted(
                build(features[model.feature], where=f"features.{model.feature}"),
                estimator,
                n_dims=int(ts.dim),
                coord_names=list(ts.coord_names),
                units=units,
            )
        try:
            logger.log_model(fitted, name, tags={"aldmp.dataset_fingerprint": ts.fingerprint()})
        except ConfigError as exc:  # said in the run rather than skipped silently
            if not model.is_peer:
                raise
            log.warning("model %s is not logged: %s", name, exc)
            logger.set_tags({f"aldmp.model_not_logged.{model.classifier}": str(exc)})
