"""Ensembles of views: soft voting or stacking of several classifiers on the same trajectories.

Each *view* is a classifier that takes raw trajectories (typically a Pipeline of an
:class:`~aldmp_torch.features.views.ArcLengthResampler` picking some joints and a time-series
classifier, or AL-DMP features and an SVM). :class:`ViewEnsembleClassifier` combines their class
scores:

- ``voting="soft"``: every view's scores of a trajectory are min-max normalised to [0, 1] over the
  classes (so views with differently scaled scores weigh alike) and summed (optionally weighted);
  the class with the largest sum wins.
- ``voting="stack"``: a multinomial logistic regression learns the combination from out-of-fold
  scores of the views on the training data.

Out-of-fold scores (``cv`` folds of the training data, grouped by subject when groups are known,
so that no subject is in a fold's training and test part at once) also choose the subset of views
(``select="cv"``: the subset with the best out-of-fold accuracy, the smaller one on ties) and
calibrate the probabilities (``calibrate=True``: one temperature of the softmax of the summed
scores, fitted by log loss). Predictions always come from the views refitted on all training
data; calibration only adds scores.
"""

from __future__ import annotations

import itertools
import time
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import GroupKFold, StratifiedKFold
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted

from aldmp_torch.errors import ConfigError, DataError
from aldmp_torch.features.views import ArcLengthResampler, pack_trajectories

__all__ = [
    "ViewEnsembleClassifier",
    "inner_folds",
    "normalized_scores",
    "take",
    "trajectory_groups",
]

_VOTING = ("soft", "stack")
_SELECT = ("all", "cv")
_MAX_SELECT_VIEWS = 8


def take(X: Any, index: np.ndarray) -> Any:
    """Rows ``index`` of any trajectory input (TrajectorySet, (n, T, d) array or list)."""
    index = np.asarray(index, dtype=np.int64)
    if hasattr(X, "subset") and hasattr(X, "positions"):
        return X.subset(index)
    if isinstance(X, np.ndarray) or hasattr(X, "detach"):
        return X[index]
    return [X[int(i)] for i in index]


def _n_rows(X: Any) -> int:
    return len(X) if not isinstance(X, np.ndarray) else int(X.shape[0])


def trajectory_groups(X: Any, groups: Any = None) -> np.ndarray | None:
    """The groups (subjects) of the trajectories: ``groups`` if given, else a set's own groups."""
    if groups is None and hasattr(X, "groups") and hasattr(X, "positions"):
        groups = X.groups
    if groups is None:
        return None
    groups = np.asarray(groups)
    if groups.shape != (_n_rows(X),):
        raise DataError(f"groups must hold one value a trajectory, got shape {groups.shape}")
    return groups


def inner_folds(
    y: np.ndarray, groups: np.ndarray | None, cv: int, random_state: int | None = 0
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Folds of the training data for inner model selection.

    Grouped by subject (:class:`~sklearn.model_selection.GroupKFold`, ``min(cv, n_groups)``
    folds) when ``groups`` has at least 2 distinct values, so that a setting is judged on
    subjects it was not fitted on, as the test subjects of a cross-subject protocol are.
    Otherwise stratified folds (``min(cv, smallest class count)``). Empty when neither gives 2
    folds.
    """
    if groups is not None:
        n_groups = np.unique(groups).shape[0]
        if n_groups >= 2:
            return list(GroupKFold(min(cv, n_groups)).split(np.zeros(len(y)), y, groups))
    _, counts = np.unique(y, return_counts=True)
    n_splits = min(cv, int(counts.min()) if counts.size else 0)
    if n_splits < 2:
        return []
    folds = StratifiedKFold(n_splits, shuffle=True, random_state=random_state)
    return list(folds.split(np.zeros(len(y)), y))


def normalized_scores(estimator: Any, X: Any, classes: np.ndarray) -> np.ndarray:
    """Class scores of a fitted classifier, min-max normalised per trajectory, shape (n, C).

    Uses ``decision_function`` (one score a class) or else ``predict_proba``; columns follow
    ``classes`` (classes the estimator never saw score 0).
    """
    if hasattr(estimator, "decision_function"):
        raw = np.asarray(estimator.decision_function(X), dtype=np.float64)
    elif hasattr(estimator, "predict_proba"):
        raw = np.asarray(estimator.predict_proba(X), dtype=np.float64)
    else:
        raise ConfigError(
            f"{type(estimator).__name__} has neither decision_function nor predict_proba; an "
            "ensemble view must score every class"
        )
    own = np.asarray(estimator.classes_)
    if raw.ndim == 1:
        raw = np.stack([-raw, raw], axis=1)
    if raw.shape[1] != own.shape[0]:
        raise ConfigError(
            f"{type(estimator).__name__} gives {raw.shape[1]} scores for {own.shape[0]} classes; "
            "build it with one score a class (decision_function_shape='ovr' for an SVC)"
        )
    lo = raw.min(axis=1, keepdims=True)
    span = raw.max(axis=1, keepdims=True) - lo
    norm = (raw - lo) / np.where(span > 0, span, 1.0)
    out = np.zeros((raw.shape[0], classes.shape[0]))
    out[:, np.searchsorted(classes, own)] = norm
    return out


def _starts_with_resampler(estimator: Any) -> bool:
    steps = getattr(estimator, "steps", None)
    return bool(steps) and isinstance(steps[0][1], ArcLengthResampler)


def _softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(axis=1, keepdims=True)
    p = np.exp(z)
    return p / p.sum(axis=1, keepdims=True)


def _fit_temperature(scores: np.ndarray, y_index: np.ndarray) -> float:
    def loss(log_t: float) -> float:
        p = _softmax(scores / np.exp(log_t))
        return float(-np.log(np.clip(p[np.arange(len(y_index)), y_index], 1e-300, None)).mean())

    res = minimize_scalar(loss, bounds=(-8.0, 4.0), method="bounded")
    return float(np.exp(res.x))


class ViewEnsembleClassifier(ClassifierMixin, BaseEstimator):
    """Soft voting or stacking of several views of the same trajectories.

    Parameters
    ----------
    views : list of (str, estimator)
        Named classifiers taking what ``fit``/``predict`` get (raw trajectories), each with
        ``decision_function`` or ``predict_proba``.
    voting : {"soft", "stack"}, default="soft"
        Sum of min-max normalised scores, or a logistic regression on out-of-fold scores.
    select : {"all", "cv"}, default="all"
        Use every view, or the subset with the best out-of-fold accuracy (soft voting; at most 8
        views).
    weights : sequence of float or None, default=None
        Soft voting weights of the views (None: equal).
    cost_tolerance : float, default=0.0
        ``select="cv"``: among the subsets whose out-of-fold accuracy is within this much of the
        best (a fraction, 0.01 = one point), take the one with the smallest measured prediction
        time (the views' out-of-fold prediction seconds summed).
    calibrate : bool, default=True
        Fit a softmax temperature on out-of-fold scores for ``predict_proba`` (soft voting).
        Without it (or without folds) ``predict_proba`` is the softmax of the summed scores
        times 10, uncalibrated, and ``calibrated_`` is False.
    cv : int, default=5
        Inner folds (grouped by subject when groups are known, see :func:`inner_folds`).
    random_state : int or None, default=0
        Seeds the views that have a ``random_state`` and the stratified folds.

    Attributes
    ----------
    classes_ : ndarray
    estimators_ : dict of str -> fitted estimator
        The selected views refitted on all training data.
    selected_ : list of str
    view_cost_ : dict of str -> float
        Seconds per trajectory of each view's out-of-fold predictions (empty without folds).
    oof_accuracy_ : dict of str -> float
        Out-of-fold accuracy of each view and of the selected combination (``"ensemble"``);
        empty without folds.
    temperature_ : float
    calibrated_ : bool
    meta_ : LogisticRegression or None
    fit_time_, predict_time_ : float
        Seconds of the last fit / prediction.
    """

    def __init__(
        self,
        views: Sequence[tuple[str, Any]],
        voting: str = "soft",
        select: str = "all",
        weights: Sequence[float] | None = None,
        cost_tolerance: float = 0.0,
        calibrate: bool = True,
        cv: int = 5,
        random_state: int | None = 0,
    ):
        self.views = views
        self.voting = voting
        self.select = select
        self.weights = weights
        self.cost_tolerance = cost_tolerance
        self.calibrate = calibrate
        self.cv = cv
        self.random_state = random_state

    # ---------------------------------------------------------------------------------------
    def _check(self) -> list[tuple[str, Any]]:
        if self.voting not in _VOTING:
            raise ConfigError(f"voting must be one of {_VOTING}, got {self.voting!r}")
        if self.select not in _SELECT:
            raise ConfigError(f"select must be one of {_SELECT}, got {self.select!r}")
        views = list(self.views or [])
        if not views:
            raise ConfigError("an ensemble needs at least one view")
        names = [n for n, _ in views]
        if len(set(names)) != len(names):
            raise ConfigError(f"view names must be unique, got {names}")
        if self.weights is not None and len(self.weights) != len(views):
            raise ConfigError(f"weights must have one value a view ({len(views)})")
        if self.select == "cv" and len(views) > _MAX_SELECT_VIEWS:
            raise ConfigError(f"select='cv' tries every subset: at most {_MAX_SELECT_VIEWS} views")
        return views

    def _new(self, estimator: Any) -> Any:
        model = clone(estimator)
        if self.random_state is not None:
            seeded = {
                k: self.random_state
                for k in model.get_params(deep=True)
                if k == "random_state" or k.endswith("__random_state")
            }
            if seeded:
                model.set_params(**seeded)
        return model

    def _weights(self) -> dict[str, float]:
        names = [n for n, _ in self.views]
        w = [1.0] * len(names) if self.weights is None else [float(v) for v in self.weights]
        return dict(zip(names, w, strict=True))

    def _combine(self, scores: dict[str, np.ndarray], names: Sequence[str]) -> np.ndarray:
        w = self._weights()
        return sum(w[n] * scores[n] for n in names)

    def fit(self, X, y, groups=None) -> ViewEnsembleClassifier:
        """Fit the views (and the selection, calibration or stacker on out-of-fold scores).

        Parameters
        ----------
        X : TrajectorySet, list of (T_i, d) arrays, or array (n, T, d)
        y : array-like, shape (n,)
        groups : array-like, shape (n,), optional
            Subject of each trajectory for the inner folds (default: a TrajectorySet's groups).
        """
        start = time.perf_counter()
        views = self._check()
        y = np.asarray(y)
        if y.ndim != 1 or y.shape[0] != _n_rows(X):
            raise DataError(
                f"y must hold one label a trajectory: {_n_rows(X)} trajectories, y of shape "
                f"{y.shape}"
            )
        check_classification_targets(y)
        self.classes_, y_index = np.unique(y, return_inverse=True)
        if self.classes_.shape[0] < 2:
            raise DataError("an ensemble needs trajectories of at least 2 classes")
        g = trajectory_groups(X, groups)
        need_oof = self.select == "cv" or self.voting == "stack" or self.calibrate
        folds = inner_folds(y, g, int(self.cv), self.random_state) if need_oof else []
        names = [n for n, _ in views]
        oof = {n: np.zeros((len(y), self.classes_.shape[0])) for n in names}
        seconds = dict.fromkeys(names, 0.0)
        for train, test in folds:
            Xtr, Xte = take(X, train), take(X, test)
            for name, est in views:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)
                    model = self._new(est).fit(Xtr, y[train])
                tic = time.perf_counter()
                oof[name][test] = normalized_scores(model, Xte, self.classes_)
                seconds[name] += time.perf_counter() - tic
        self.view_cost_ = {n: seconds[n] / len(y) for n in names} if folds else {}
        self.oof_accuracy_ = {}
        selected = names
        if folds:
            for n in names:
                self.oof_accuracy_[n] = float((oof[n].argmax(1) == y_index).mean())
            if self.select == "cv" and self.voting == "soft":
                tried = []
                for k in range(1, len(names) + 1):
                    for subset in itertools.combinations(names, k):
                        acc = float((self._combine(oof, subset).argmax(1) == y_index).mean())
                        cost = sum(self.view_cost_[n] for n in subset)
                        tried.append((acc, -cost, list(subset)))
                best = max(acc for acc, _, _ in tried)
                tolerance = float(self.cost_tolerance)
                if not 0.0 <= tolerance < 1.0:
                    raise ConfigError(f"cost_tolerance must be in [0, 1), got {tolerance}")
                near = [t for t in tried if t[0] >= best - tolerance - 1e-12]
                # cheapest within the tolerance (the most accurate of equally cheap ones)
                selected = max(near, key=lambda t: (t[1], t[0]) if tolerance > 0 else t[:2])[2]
        self.selected_ = list(selected)
        self.meta_ = None
        self.temperature_ = 0.1
        self.calibrated_ = False
        if folds and self.voting == "stack":
            stacked = np.concatenate([oof[n] for n in selected], axis=1)
            self.meta_ = LogisticRegression(C=1.0, max_iter=2000).fit(stacked, y_index)
            self.calibrated_ = True
            self.oof_accuracy_["ensemble"] = float((self.meta_.predict(stacked) == y_index).mean())
        elif folds:
            combined = self._combine(oof, selected)
            self.oof_accuracy_["ensemble"] = float((combined.argmax(1) == y_index).mean())
            if self.calibrate:
                self.temperature_ = _fit_temperature(combined, y_index)
                self.calibrated_ = True
        elif self.voting == "stack":
            raise DataError(
                "voting='stack' needs out-of-fold scores, but the training data allow no inner "
                "folds (a class with a single trajectory and no groups)"
            )
        self.estimators_ = {}
        byname = dict(views)
        for name in selected:
            self.estimators_[name] = self._new(byname[name]).fit(X, y)
        self.n_features_in_ = getattr(self.estimators_[selected[0]], "n_features_in_", None)
        self.fit_time_ = time.perf_counter() - start
        return self

    def view_scores(self, X) -> dict[str, np.ndarray]:
        """Normalised class scores of every selected view, name -> (n, n_classes).

        Views that start with an :class:`~aldmp_torch.features.views.ArcLengthResampler` get
        the trajectories converted, stored one after another and checked once for all of them
        (:func:`~aldmp_torch.features.views.pack_trajectories`); the others get ``X``.
        """
        check_is_fitted(self, "estimators_")
        takes_packed = {n: _starts_with_resampler(m) for n, m in self.estimators_.items()}
        packed = pack_trajectories(X) if sum(takes_packed.values()) > 1 else None
        return {
            n: normalized_scores(
                m, packed if packed is not None and takes_packed[n] else X, self.classes_
            )
            for n, m in self.estimators_.items()
        }

    def decision_function(self, X) -> np.ndarray:
        """Combined class scores, shape (n, n_classes) (summed or the stacker's log-odds)."""
        start = time.perf_counter()
        scores = self.view_scores(X)
        if self.meta_ is not None:
            out = self.meta_.decision_function(
                np.concatenate([scores[n] for n in self.selected_], axis=1)
            )
        else:
            out = self._combine(scores, self.selected_)
        self.predict_time_ = time.perf_counter() - start
        return out

    def _proba(self, scores: np.ndarray) -> np.ndarray:
        if self.meta_ is not None:
            return _softmax(scores)
        return _softmax(scores / self.temperature_)

    def predict_proba(self, X) -> np.ndarray:
        """Class probabilities, shape (n, n_classes) (calibrated when ``calibrated_``)."""
        return self._proba(self.decision_function(X))

    def predict_with_proba(self, X) -> tuple[np.ndarray, np.ndarray]:
        """``predict(X)`` and ``predict_proba(X)`` from one pass over the views (half the cost
        of calling both; the same values)."""
        scores = self.decision_function(X)
        return self.classes_[np.argmax(scores, axis=1)], self._proba(scores)

    def predict(self, X) -> np.ndarray:
        """Predicted classes, shape (n,)."""
        return self.classes_[np.argmax(self.decision_function(X), axis=1)]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.two_d_array = False
        tags.input_tags.three_d_array = True
        return tags
