"""Classifiers for feature vectors: the :func:`make_classifier` factory.

The feature vectors of Sec. 6 (forcing-term weights of AL-DMPs, DMPs or B-spline control points,
``(n, d*N)``) are classified by one-vs-one SVMs with linear or Gaussian kernels in the paper.
:func:`make_classifier` builds any of the configured kinds: the SVMs, the torch classifiers of
:mod:`~aldmp_torch.recognition.torch_classifiers`, wrapped in the tiny-class-safe grid search and
calibration of :mod:`~aldmp_torch.recognition.model_selection` when asked for. The names of those
modules are re-exported here.

Standardisation
---------------
SVMs are built behind a :class:`~sklearn.preprocessing.StandardScaler` in a
:class:`~sklearn.pipeline.Pipeline` (``scale=True`` in :func:`make_classifier`). The torch
classifiers standardise inside (``standardize=True``, the default).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from aldmp_torch.errors import ConfigError
from aldmp_torch.recognition.model_selection import SafeCalibratedClassifierCV, SafeGridSearchCV
from aldmp_torch.recognition.torch_classifiers import (
    TorchLogisticRegression,
    TorchMLPClassifier,
    glorot_init,
    mlp_logits,
    penalized_cross_entropy,
    resolve_device,
    resolve_dtype,
    torch_threads,
)

__all__ = [
    "CLASSIFIER_KINDS",
    "TorchLogisticRegression",
    "TorchMLPClassifier",
    "SafeGridSearchCV",
    "SafeCalibratedClassifierCV",
    "glorot_init",
    "make_classifier",
    "mlp_logits",
    "penalized_cross_entropy",
    "resolve_device",
    "resolve_dtype",
    "torch_threads",
]

#: The ``kind`` values understood by :func:`make_classifier`.
CLASSIFIER_KINDS: tuple[str, ...] = ("linear_svm", "rbf_svm", "logreg_torch", "mlp_torch")


# --------------------------------------------------------------------------------------------
# factory
# --------------------------------------------------------------------------------------------


def _target_classifier(target: str, scale: bool, random_state):
    """``Pipeline([scaler], ("clf", <target>()))`` for any scikit-learn-compatible classifier."""
    from sklearn.base import is_classifier

    from aldmp_torch._specs import import_target

    cls = import_target(target, "classifier")
    try:
        est = cls()
    except TypeError as exc:
        raise ConfigError(
            f"classifier _target_={target!r} cannot be built without arguments ({exc})"
        ) from None
    if not (is_classifier(est) and hasattr(est, "get_params") and hasattr(est, "predict")):
        raise ConfigError(
            f"classifier _target_={target!r} is not a scikit-learn classifier (it needs fit, "
            "predict, get_params/set_params and the classifier tag)"
        )
    if "random_state" in est.get_params(deep=False):
        est.set_params(random_state=random_state)
    steps = [("scaler", StandardScaler())] if scale else []
    return Pipeline([*steps, ("clf", est)]), "clf"


def _base_classifier(kind: str, scale: bool, random_state, with_proba: bool):
    if "." in str(kind):
        return _target_classifier(str(kind), scale, random_state)
    if kind in ("linear_svm", "rbf_svm"):
        kernel = (
            {"kernel": "linear"} if kind == "linear_svm" else {"kernel": "rbf", "gamma": "scale"}
        )
        svc = SVC(**kernel, decision_function_shape="ovr" if with_proba else "ovo")
        steps = [("scaler", StandardScaler())] if scale else []
        return Pipeline([*steps, ("svc", svc)]), "svc"
    if kind == "logreg_torch":
        return TorchLogisticRegression(standardize=scale, random_state=random_state), None
    if kind == "mlp_torch":
        return TorchMLPClassifier(standardize=scale, random_state=random_state), None
    raise ConfigError(
        f"unknown classifier kind {kind!r}; allowed kinds: {', '.join(CLASSIFIER_KINDS)}"
    )


def _prefixed(params: Mapping[str, Any], step: str | None, allowed: set[str], kind: str):
    out = {}
    for key, value in params.items():
        full = f"{step}__{key}" if step is not None and "__" not in key else key
        if full not in allowed:
            prefix = f"{step}__" if step is not None else ""
            names = sorted(k.removeprefix(prefix) for k in allowed if k.startswith(prefix))
            raise ConfigError(
                f"classifier kind {kind!r} has no parameter {key!r}; allowed: {', '.join(names)}"
            )
        out[full] = value
    return out


def make_classifier(
    kind: str,
    *,
    grid: Mapping[str, Sequence[Any]] | None = None,
    with_proba: bool = False,
    cv: int = 5,
    scale: bool = True,
    random_state: int | None = 0,
    n_jobs: int | None = None,
    **params: Any,
):
    """Build a classifier for feature vectors from a configuration.

    Parameters
    ----------
    kind : {"linear_svm", "rbf_svm", "logreg_torch", "mlp_torch"} or dotted class path
        A dotted path (a config's ``_target_``, e.g. ``"sklearn.linear_model.SGDClassifier"``)
        builds that scikit-learn-compatible classifier, behind a StandardScaler when ``scale``
        (``random_state`` is passed on when it has one; ``params`` and ``grid`` keys are its
        parameters; ``with_proba`` calibrates it). ``"linear_svm"``: ``SVC(kernel="linear")``; ``"rbf_svm"``: ``SVC(kernel="rbf",
        gamma="scale")`` (Gaussian kernel), both behind a StandardScaler. SVC trains one-vs-one
        classifiers natively (the paper's multiclass SVMs); it is built with
        ``decision_function_shape="ovo"`` (pairwise scores) unless ``with_proba`` needs one
        score per class ("ovr"); the predicted classes are the same. ``"logreg_torch"`` and
        ``"mlp_torch"``: :class:`TorchLogisticRegression` and :class:`TorchMLPClassifier`
        (standardising inside).
    grid : dict of str -> list, optional
        Hyperparameter grid searched by :class:`SafeGridSearchCV` with stratified folds on the
        training data only (keys as in ``params``, e.g. ``{"C": [0.1, 1, 10]}``).
    with_proba : bool, default=False
        SVMs only: wrap in :class:`SafeCalibratedClassifierCV` for ``predict_proba`` (the torch
        classifiers have it natively). With a grid, the grid search runs inside each
        calibration fold.
    cv : int, default=5
        Folds for the grid and the calibration (reduced to the smallest class count).
    scale : bool, default=True
        Standardise the features (scaler step for SVMs, ``standardize`` for torch models).
    random_state : int or None, default=0
        Seeds the torch models and the fold shuffling.
    n_jobs : int or None
        Parallel jobs of the grid search and calibration.
    **params
        Parameters of the final estimator (``C``, ``gamma``, ``max_iter``, ``hidden_layer_sizes``,
        ``device``, ...).

    Returns
    -------
    scikit-learn classifier (unfitted)

    Raises
    ------
    ConfigError
        Unknown kind (the message lists the allowed ones) or a parameter the kind does not have.
    """
    base, step = _base_classifier(kind, scale, random_state, with_proba)
    allowed = set(base.get_params(deep=True)) if step else set(base.get_params(deep=False))
    base.set_params(**_prefixed(params, step, allowed, kind))
    model = base
    if grid:
        param_grid = _prefixed({k: list(v) for k, v in dict(grid).items()}, step, allowed, kind)
        model = SafeGridSearchCV(model, param_grid, cv=cv, random_state=random_state, n_jobs=n_jobs)
    if with_proba and step is not None:
        model = SafeCalibratedClassifierCV(model, cv=cv, random_state=random_state, n_jobs=n_jobs)
    return model
