"""Model selection on training data only, safe for tiny classes: grid search and calibration.

:class:`SafeGridSearchCV` and :class:`SafeCalibratedClassifierCV` stay usable when some classes
have only a few training samples. Their inner folds are grouped by subject when ``fit`` gets
``groups`` (see :func:`~aldmp_torch.recognition.ensemble.inner_folds`), so that in subject
protocols a setting is judged on subjects it was not fitted on.
"""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.calibration import CalibratedClassifierCV
from sklearn.model_selection import GridSearchCV, GroupKFold, StratifiedKFold
from sklearn.utils.metaestimators import available_if
from sklearn.utils.validation import check_is_fitted

from aldmp_torch.errors import ConfigError
from aldmp_torch.recognition.torch_classifiers import _positive_int

__all__ = ["SafeCalibratedClassifierCV", "SafeGridSearchCV"]

# meta-estimators that survive tiny classes
# --------------------------------------------------------------------------------------------


def _min_class_count(y) -> int:
    _, counts = np.unique(np.asarray(y), return_counts=True)
    return int(counts.min()) if counts.size else 0


def _group_kwargs(estimator: Any, groups: Any) -> dict[str, Any]:
    """``{"groups": groups}`` when ``estimator.fit`` takes groups (an inner grid search), else
    ``{}``: the subjects then reach every fit inside a meta-estimator, not only its own folds."""
    if groups is None:
        return {}
    try:
        accepts = "groups" in inspect.signature(estimator.fit).parameters
    except (TypeError, ValueError):
        accepts = False
    return {"groups": np.asarray(groups)} if accepts else {}


def _delegate_has(method: str) -> Callable[[Any], bool]:
    def check(self) -> bool:
        fitted = getattr(self, "estimator_", None)
        return hasattr(fitted if fitted is not None else self.estimator, method)

    return check


class _DelegatingClassifier(ClassifierMixin, BaseEstimator):
    """Prediction methods forwarded to the fitted ``estimator_``."""

    def predict(self, X) -> np.ndarray:
        """Predicted classes, shape (n,)."""
        check_is_fitted(self, "estimator_")
        return self.estimator_.predict(X)

    @available_if(_delegate_has("predict_proba"))
    def predict_proba(self, X) -> np.ndarray:
        """Class probabilities, shape (n, n_classes)."""
        check_is_fitted(self, "estimator_")
        return self.estimator_.predict_proba(X)

    @available_if(_delegate_has("decision_function"))
    def decision_function(self, X) -> np.ndarray:
        """Class scores of the fitted estimator."""
        check_is_fitted(self, "estimator_")
        return self.estimator_.decision_function(X)

    @property
    def n_features_in_(self) -> int:
        check_is_fitted(self, "estimator_")
        return self.estimator_.n_features_in_

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        inner = self.estimator.__sklearn_tags__()
        tags.input_tags = inner.input_tags
        return tags


class SafeGridSearchCV(_DelegatingClassifier):
    """Grid search with stratified folds on the training data only, safe for tiny classes.

    The number of folds is ``min(cv, smallest class count)``; when that is below 2 (a class
    with a single training sample) the grid is skipped with a warning and ``estimator`` is fitted
    with its own parameters.

    Parameters
    ----------
    estimator : classifier
    param_grid : dict or list of dict
        As for :class:`~sklearn.model_selection.GridSearchCV`.
    cv : int, default=5
        Folds asked for.
    scoring : str or callable, default="accuracy"
    random_state : int or None, default=0
        Shuffles the folds.
    n_jobs : int or None

    Attributes
    ----------
    estimator_ : classifier
        Refitted on all training data with ``best_params_``.
    best_params_ : dict
        Empty when the grid was skipped.
    best_score_ : float
        NaN when the grid was skipped.
    n_splits_ : int
        Folds used (0 when skipped).
    cv_results_ : dict or None
    classes_ : ndarray
    """

    def __init__(
        self, estimator, param_grid, cv: int = 5, scoring="accuracy", random_state=0, n_jobs=None
    ):
        self.estimator = estimator
        self.param_grid = param_grid
        self.cv = cv
        self.scoring = scoring
        self.random_state = random_state
        self.n_jobs = n_jobs

    def fit(self, X, y, groups=None) -> SafeGridSearchCV:
        """Search the grid on (X, y) and refit the best model on all of it.

        ``groups`` (one subject a row): the folds are grouped by subject (GroupKFold with
        ``min(cv, n_subjects)`` folds), for protocols whose test subjects are unseen.
        """
        cv = _positive_int(self.cv, "cv")
        if groups is not None and np.unique(np.asarray(groups)).shape[0] >= 2:
            n_groups = np.unique(np.asarray(groups)).shape[0]
            folds = list(
                GroupKFold(min(cv, n_groups)).split(np.zeros(len(y)), y, np.asarray(groups))
            )
            self._search(X, y, folds)
            self.n_splits_ = len(folds)
            self.grouped_ = True
            self.classes_ = self.estimator_.classes_
            return self
        self.grouped_ = False
        n_splits = min(cv, _min_class_count(y))
        if n_splits < 2:
            warnings.warn(
                "SafeGridSearchCV: a class has a single training sample, so no stratified "
                "cross-validation is possible; skipping the grid search and fitting the "
                "estimator with its own parameters",
                UserWarning,
                stacklevel=2,
            )
            self.estimator_ = clone(self.estimator).fit(X, y)
            self.best_params_, self.best_score_ = {}, float("nan")
            self.n_splits_, self.cv_results_ = 0, None
        else:
            if n_splits < cv:
                warnings.warn(
                    f"SafeGridSearchCV: the smallest class has {n_splits} training samples, "
                    f"using {n_splits} folds instead of {cv}",
                    UserWarning,
                    stacklevel=2,
                )
            folds = StratifiedKFold(n_splits, shuffle=True, random_state=self.random_state)
            self._search(X, y, folds)
            self.n_splits_ = n_splits
        self.classes_ = self.estimator_.classes_
        return self

    def _search(self, X, y, folds) -> None:
        search = GridSearchCV(
            clone(self.estimator),
            self.param_grid,
            cv=folds,
            scoring=self.scoring,
            n_jobs=self.n_jobs,
            refit=True,
        )
        search.fit(X, y)
        self.estimator_ = search.best_estimator_
        self.best_params_, self.best_score_ = search.best_params_, float(search.best_score_)
        self.cv_results_ = search.cv_results_


class SafeCalibratedClassifierCV(_DelegatingClassifier):
    """Calibrated probabilities added to a classifier trained on all data, safe for tiny classes.

    Predictions (``predict``, ``decision_function``) always come from the estimator fitted on
    all training data; calibration only adds ``predict_proba``. The probabilities come from
    :class:`~sklearn.calibration.CalibratedClassifierCV` with ``ensemble=False`` (the
    replacement of SVC's deprecated ``probability=True``): out-of-fold decision scores of
    ``min(cv, smallest class count)`` folds (grouped by subject when ``fit`` gets ``groups``)
    fit the calibrator of that one full-data estimator. An ``estimator`` whose ``fit`` takes
    ``groups`` (a :class:`SafeGridSearchCV`) gets them too, in every fold and in the full-data
    fit, so that its inner folds are grouped by subject as well. When a class has a single training
    sample, calibration is impossible: ``predict_proba`` is the softmax of the decision function
    (uncalibrated scores), with a warning; ``calibrated_`` tells which happened.

    Parameters
    ----------
    estimator : classifier with decision_function or predict_proba
    method : {"sigmoid", "isotonic", "temperature"}, default="sigmoid"
    cv : int, default=5
    ensemble : False, default=False
        Kept for compatibility: only ``False`` is accepted (an ensemble of fold models would
        replace the full-data estimator's predictions).
    random_state : int or None, default=0
        Shuffles the folds.
    n_jobs : int or None

    Attributes
    ----------
    estimator_ : classifier
        The fitted CalibratedClassifierCV (ensemble=False), or the fitted estimator in the
        fallback.
    full_estimator_ : classifier
        The estimator fitted on all training data, which makes the predictions.
    calibrated_ : bool
    n_splits_ : int
    classes_ : ndarray
    """

    def __init__(
        self,
        estimator,
        method: str = "sigmoid",
        cv: int = 5,
        ensemble=False,
        random_state=0,
        n_jobs=None,
    ):
        self.estimator = estimator
        self.method = method
        self.cv = cv
        self.ensemble = ensemble
        self.random_state = random_state
        self.n_jobs = n_jobs

    def fit(self, X, y, groups=None) -> SafeCalibratedClassifierCV:
        """Fit on all of (X, y) and calibrate on out-of-fold scores."""
        cv = _positive_int(self.cv, "cv")
        if self.ensemble not in (False, "auto"):
            raise ConfigError(
                "SafeCalibratedClassifierCV(ensemble=True) would predict with an ensemble of fold "
                "models instead of the model trained on all data; only ensemble=False is allowed"
            )
        folds = None
        inner = _group_kwargs(self.estimator, groups)
        if groups is not None and np.unique(np.asarray(groups)).shape[0] >= 2:
            n_groups = np.unique(np.asarray(groups)).shape[0]
            folds = list(
                GroupKFold(min(cv, n_groups)).split(np.zeros(len(y)), y, np.asarray(groups))
            )
            n_splits = len(folds)
        else:
            n_splits = min(cv, _min_class_count(y))
        if n_splits < 2:
            warnings.warn(
                "SafeCalibratedClassifierCV: a class has a single training sample, so "
                "probabilities cannot be calibrated; predict_proba falls back to the softmax of "
                "the uncalibrated decision function",
                UserWarning,
                stacklevel=2,
            )
            self.estimator_ = clone(self.estimator).fit(X, y, **inner)
            self.full_estimator_ = self.estimator_
            self.calibrated_ = False
            self.n_splits_ = 0
        else:
            if folds is None:
                folds = StratifiedKFold(n_splits, shuffle=True, random_state=self.random_state)
            self.estimator_ = CalibratedClassifierCV(
                clone(self.estimator),
                method=self.method,
                cv=folds,
                ensemble=False,
                n_jobs=self.n_jobs,
            ).fit(X, y, **inner)  # the groups reach the inner grid search of every fold
            self.full_estimator_ = self.estimator_.calibrated_classifiers_[0].estimator
            self.calibrated_ = True
            self.n_splits_ = n_splits
        self.classes_ = self.estimator_.classes_
        return self

    def predict(self, X) -> np.ndarray:
        """Classes predicted by the estimator trained on all data, shape (n,)."""
        check_is_fitted(self, "estimator_")
        return self._full().predict(X)

    @available_if(lambda self: hasattr(self.estimator, "decision_function"))
    def decision_function(self, X) -> np.ndarray:
        """Decision scores of the estimator trained on all data."""
        check_is_fitted(self, "estimator_")
        return self._full().decision_function(X)

    def _full(self):
        full = getattr(self, "full_estimator_", None)
        if full is not None:
            return full
        if self.calibrated_:  # a model restored without the attribute
            return self.estimator_.calibrated_classifiers_[0].estimator
        return self.estimator_

    def predict_proba(self, X) -> np.ndarray:
        """Calibrated class probabilities (or the fallback's softmax), shape (n, n_classes)."""
        check_is_fitted(self, "estimator_")
        if self.calibrated_ or not hasattr(self.estimator_, "decision_function"):
            return self.estimator_.predict_proba(X)
        scores = np.asarray(self.estimator_.decision_function(X), dtype=np.float64)
        if scores.ndim == 1:
            scores = np.stack([-scores, scores], axis=1) / 2.0
        if scores.shape[1] != self.classes_.shape[0]:
            raise ConfigError(
                "the fallback probabilities need one decision score per class; build the SVC "
                "with decision_function_shape='ovr'"
            )
        scores = scores - scores.max(axis=1, keepdims=True)
        p = np.exp(scores)
        return p / p.sum(axis=1, keepdims=True)


# --------------------------------------------------------------------------------------------
