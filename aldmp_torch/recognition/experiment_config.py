"""Configuration checks of the recognition experiment: :func:`check_config` refuses a bad
configuration before any data is loaded or any run is created, fitting every transformer and
classifier (and each grid value) on a tiny problem so that they check their own parameters.

Public names are re-exported by :mod:`aldmp_torch.recognition.experiment`.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from aldmp_torch._specs import build, import_target, is_spec
from aldmp_torch.errors import ConfigError
from aldmp_torch.recognition.experiment_data import _split_settings
from aldmp_torch.recognition.experiment_models import _classifier_factory
from aldmp_torch.recognition.experiment_results import RAW_FEATURE, _check_name
from aldmp_torch.recognition.experiment_warps import _warp_specs

__all__ = [
    "check_config",
]

_PROTOCOLS = ("ratio", "subjects", "cross_subject")


def _mapping(cfg: Mapping[str, Any], key: str) -> dict[str, Any]:
    value = cfg.get(key)
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(f"{key} must be a mapping name -> settings, got {value!r}")
    return dict(value)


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
