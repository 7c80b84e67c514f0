"""A trained trajectory classifier: feature transformer + classifier, raw trajectories in.

:class:`TrajectoryClassifier` is the object that gets saved, logged to MLflow and exported. Its
input is raw trajectories (a :class:`~aldmp_torch.datasets.TrajectorySet`, a list of ``(T_i, d)``
arrays with optional timestamps, an ``(n, T, d)`` array, or a long-format DataFrame), its output
labels and one probability or decision score per class. The feature extraction (an
:class:`~aldmp_torch.features.ALDMPFeatures`, :class:`~aldmp_torch.features.DMPFeatures` or
:class:`~aldmp_torch.features.BSplineFeatures` with its exact parameters) travels inside it.

Scores
------
``score_kind_ == "proba"`` when the classifier has ``predict_proba`` (calibrated SVMs, the torch
classifiers): the scores are class probabilities. Otherwise (plain SVMs) they are decision values
in one column per class: ``[-s, s]`` for two classes, and for one-vs-one SVMs the votes plus a
bounded confidence that scikit-learn's ``decision_function_shape="ovr"`` gives (the class with
the highest score is the predicted one up to ties).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.utils.metaestimators import available_if
from sklearn.utils.validation import check_is_fitted

from aldmp_torch.errors import (
    ConfigError,
    DataError,
    InvalidTrajectoryError,
    ModelError,
    TrajectoryProblem,
    check_on_error,
)
from aldmp_torch.export.runtime import per_class_scores
from aldmp_torch.features import ALDMPFeatures
from aldmp_torch.features.registry import feature_type, feature_type_name, feature_types
from aldmp_torch.problems import Problem

__all__ = [
    "TrajectoryClassifier",
    "Prediction",
    "feature_spec",
    "build_features",
    "as_trajectory_input",
    "trajectories_from_long",
    "score_layout",
]


#: Columns of the long format (see :func:`trajectories_from_long`).
ID_COLUMN = "trajectory_id"
TIME_COLUMN = "t"
_NOT_FEATURE_PARAMS = ("progress", "chunk_size", "device", "on_error")


# --------------------------------------------------------------------------------------------
# feature specs
# --------------------------------------------------------------------------------------------


def _plain(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def feature_spec(transformer: Any) -> dict[str, Any]:
    """``{"class": name, "params": {...}}`` of a feature transformer (JSON-serializable).

    Raises
    ------
    ConfigError
        For a transformer that is not one of :data:`FEATURE_CLASSES`.
    """
    name = feature_type_name(transformer)
    if name is None:
        raise ConfigError(
            f"features must be a registered feature type ({sorted(feature_types())}, see "
            "aldmp_torch.features.registry) to be saved and exported, got "
            f"{type(transformer).__module__}.{type(transformer).__name__}"
        )
    params = {k: _plain(v) for k, v in transformer.get_params(deep=False).items()}
    return {"class": name, "params": params}


def build_features(spec: Mapping[str, Any], *, device: str | None = None) -> Any:
    """The feature transformer of a :func:`feature_spec` (unfitted).

    Raises
    ------
    ModelError
        Unknown class, or parameters this version of the package does not have (the model was
        saved by another version of ``aldmp_torch``).
    """
    name = spec.get("class")
    cls = feature_type(name) if isinstance(name, str) else None
    if cls is None:
        raise ModelError(
            f"the saved model uses feature class {name!r}, which this version of aldmp_torch "
            f"does not know (known: {sorted(feature_types())})"
        )
    params = dict(spec.get("params") or {})
    known = set(cls().get_params(deep=False))
    unknown = sorted(set(params) - known)
    if unknown:
        raise ModelError(
            f"the saved model's {name} parameters {unknown} do not exist in this version of "
            "aldmp_torch: its features would not be computed the same way; install the "
            "version recorded in the model (tag aldmp.package_version)"
        )
    if "extra" in params and params["extra"] is not None:
        params["extra"] = tuple(params["extra"])
    if device is not None:
        params["device"] = device
    return cls(**params)


def score_layout(classifier: Any, n_classes: int) -> tuple[str, str]:
    """(``"proba"`` or ``"decision"``, layout of ``decision_function``) of a fitted classifier."""
    if hasattr(classifier, "predict_proba"):
        return "proba", "per_class"
    if not hasattr(classifier, "decision_function"):
        raise ConfigError(
            f"{type(classifier).__name__} has neither predict_proba nor decision_function; a "
            "TrajectoryClassifier needs class scores"
        )
    if n_classes == 2:
        return "decision", "binary"
    shape = _svc_shape(classifier)
    return "decision", "pairwise" if shape == "ovo" else "per_class"


def _svc_shape(classifier: Any) -> str | None:
    """``decision_function_shape`` of the SVC inside a pipeline / wrapper, if any."""
    est = classifier
    for _ in range(10):
        if hasattr(est, "decision_function_shape"):
            return est.decision_function_shape
        if hasattr(est, "steps"):
            est = est.steps[-1][1]
        elif hasattr(est, "estimator_"):
            est = est.estimator_
        else:
            return None
    return None


# --------------------------------------------------------------------------------------------
# inputs
# --------------------------------------------------------------------------------------------


def _is_trajectory_set(x: Any) -> bool:
    return hasattr(x, "to_padded") and hasattr(x, "positions") and hasattr(x, "ids")


def _is_frame(x: Any) -> bool:
    return type(x).__name__ == "DataFrame" and hasattr(x, "columns")


def trajectories_from_long(
    frame: Any,
    coord_names: Sequence[str],
    *,
    id_column: str = ID_COLUMN,
    time_column: str = TIME_COLUMN,
    min_samples: int = 2,
) -> tuple[Any, list[TrajectoryProblem]]:
    """Trajectories of a long-format DataFrame (one row per sample), bad ones reported by id.

    :func:`aldmp_torch.datasets.load_long` reads the frame (the one long-format reader, with
    ``on_error="skip"``). The columns are ``trajectory_id`` (any type, used as a string), ``t``
    (optional: absent or all missing means uniform sampling: the set has no timestamps), the
    coordinate columns ``coord_names`` in this order, and optionally ``label`` / ``subject``
    (kept). Rows of one trajectory are taken in the frame's order.

    Returns
    -------
    TrajectorySet or None
        The good trajectories (None when none is left).
    problems : list of TrajectoryProblem
        Trajectories left out (bad cells, NaN positions, non-increasing time, too few samples,
        an id used by two blocks of rows), with their id and the 0-based row of the frame.

    Raises
    ------
    ModelError
        When a coordinate column of the model is missing from the frame.
    """
    from aldmp_torch.datasets import load_long

    columns = [str(c) for c in frame.columns]
    missing = [c for c in [id_column, *coord_names] if c not in columns]
    if missing:
        raise ModelError(
            f"the input has no column(s) {missing}; the model needs {id_column!r}, optionally "
            f"{time_column!r}, and the coordinates {list(coord_names)} (got {columns})"
        )
    has_time = time_column in columns and bool(frame[time_column].notna().any())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the skipped trajectories are returned instead
        try:
            ts = load_long(
                frame,
                coords=list(coord_names),
                id_column=id_column,
                time_column=time_column if has_time else None,
                query_columns=None,
                min_samples=min_samples,
                on_error="skip",
            )
        except DataError as exc:
            if exc.problems and "nothing left" in str(exc):
                return None, list(exc.problems)
            raise
    return ts, list(ts.metadata.get("skipped", []))


def as_trajectory_input(
    X: Any,
    timestamps: Sequence[Any] | None = None,
    ids: Sequence[str] | None = None,
    *,
    coord_names: Sequence[str] | None = None,
) -> tuple[Any, np.ndarray, list[TrajectoryProblem]]:
    """Normalise any accepted input to what the feature transformers take.

    Parameters
    ----------
    X : TrajectorySet, DataFrame (long format), sequence of (T_i, d) arrays or (n, T, d) array
    timestamps : sequence of (T_i,) arrays, optional
        Sample times of a list / array input (ignored for a TrajectorySet, which has its own).
        Without them the transformers take uniform samples with their step ``dt``.
    ids : sequence of str, optional
        Trajectory ids (default: the set's ids, or ``"0", "1", ...``).
    coord_names : sequence of str, optional
        Coordinate columns of a DataFrame input (required for it).

    Returns
    -------
    data : input for ``transformer.extract`` (None when nothing is left)
    ids : ndarray of str, the ids of ``data``'s trajectories
    problems : list of TrajectoryProblem
        Trajectories dropped while reading a DataFrame.
    """
    from aldmp_torch.datasets import TrajectorySet

    if _is_frame(X):
        if coord_names is None:
            raise ConfigError("a DataFrame input needs the coordinate column names")
        ts, problems = trajectories_from_long(X, coord_names)
        if ts is None:
            return None, np.asarray([], dtype=str), problems
        return ts, ts.ids, problems
    if _is_trajectory_set(X):
        return X, np.asarray(X.ids, dtype=str), []
    n = len(X)
    out_ids = np.asarray([str(i) for i in range(n)] if ids is None else [str(i) for i in ids])
    if out_ids.shape[0] != n:
        raise ConfigError(f"got {n} trajectories but {out_ids.shape[0]} ids")
    if timestamps is None:
        return X, out_ids, []
    positions = [np.asarray(p) for p in X]
    return (
        TrajectorySet(positions, timestamps=list(timestamps), ids=list(out_ids)),
        out_ids,
        [],
    )


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------


@dataclass
class Prediction:
    """Labels and per-class scores of trajectories, with the ones that could not be classified.

    Attributes
    ----------
    ids : ndarray of str, shape (n,)
    labels : ndarray of object, shape (n,)
        Predicted class, None where ``valid`` is False.
    scores : ndarray, shape (n, n_classes)
        Probabilities (``score_kind == "proba"``) or decision values, columns ``classes``; NaN
        rows for invalid trajectories.
    score_kind : {"proba", "decision"}
    classes : ndarray, shape (n_classes,)
    valid : ndarray of bool, shape (n,)
    problems : list of TrajectoryProblem
        One or more per invalid trajectory, with its id.
    """

    ids: np.ndarray
    labels: np.ndarray
    scores: np.ndarray
    score_kind: str
    classes: np.ndarray
    valid: np.ndarray
    problems: list[TrajectoryProblem] = field(default_factory=list)

    def to_frame(self) -> Any:
        """DataFrame: ``trajectory_id, label, valid, problem, <score_kind>.<class>...``."""
        import pandas as pd

        reasons: dict[str, list[str]] = {}
        for p in self.problems:
            reasons.setdefault(str(p.trajectory_id), []).append(p.reason)
        data: dict[str, Any] = {
            "trajectory_id": self.ids.astype(str),
            "label": self.labels,
            "valid": self.valid.astype(bool),
            "problem": ["; ".join(reasons.get(str(t), [])) for t in self.ids],
        }
        for j, c in enumerate(self.classes):
            data[f"{self.score_kind}.{c}"] = self.scores[:, j]
        return pd.DataFrame(data)


# --------------------------------------------------------------------------------------------
# the estimator
# --------------------------------------------------------------------------------------------


def _take(data: Any, rows: np.ndarray) -> Any:
    """The trajectories ``rows`` of any accepted input."""
    if _is_trajectory_set(data):
        return data.subset(rows)
    if isinstance(data, np.ndarray):
        return data[rows]
    return [data[int(i)] for i in rows]


def _has_proba(self: Any) -> bool:
    return getattr(self, "score_kind_", "proba") == "proba"


class TrajectoryClassifier(ClassifierMixin, BaseEstimator):
    """Feature transformer + classifier over raw trajectories (scikit-learn estimator).

    Parameters
    ----------
    features : ALDMPFeatures, DMPFeatures or BSplineFeatures, optional
        Feature transformer (cloned in ``fit``); default ``ALDMPFeatures()``.
    classifier : scikit-learn classifier, optional
        Classifier of the feature vectors (cloned in ``fit``), e.g. from
        :func:`~aldmp_torch.recognition.make_classifier`; default a linear SVM.
    on_error : {"raise", "skip"}
        Trajectories whose features cannot be computed: ``"raise"`` an
        :class:`~aldmp_torch.errors.InvalidTrajectoryError` listing them; ``"skip"`` leave them
        out of training (listed in ``skipped_``) and give them NaN scores and the label None in
        prediction, with a warning. :meth:`predict_trajectories` never raises on bad
        trajectories.

    Attributes
    ----------
    features_ : fitted feature transformer
    classifier_ : fitted classifier
    classes_ : ndarray, shape (n_classes,)
    n_dims_ : int
        Dimension ``d`` of the trajectories.
    coord_names_ : list of str
        Names of the ``d`` coordinates (from the training set, else ``x0, x1, ...``).
    n_features_ : int
        Length of the feature vectors.
    feature_params_ : dict
        :func:`feature_spec` of ``features_`` (class and every parameter).
    score_kind_ : {"proba", "decision"}
    input_units_ : str, dict or None
        ``metadata["units"]`` of the training set, when it has one (e.g. ``"m"``, or
        ``{"positions": "rad", "time": "s"}``).
    skipped_ : list of TrajectoryProblem
        Training trajectories left out (``on_error="skip"``).
    """

    def __init__(self, features=None, classifier=None, on_error: str = "raise"):
        self.features = features
        self.classifier = classifier
        self.on_error = on_error

    # ---------------------------------------------------------------- fit

    def fit(self, X, y=None, *, timestamps=None) -> TrajectoryClassifier:
        """Fit the transformer and the classifier on raw trajectories.

        Parameters
        ----------
        X : TrajectorySet, sequence of (T_i, d) arrays or (n, T, d) array
        y : array-like, shape (n,), optional
            Labels; default ``X.labels`` of a TrajectorySet.
        timestamps : sequence of (T_i,) arrays, optional

        Returns
        -------
        self
        """
        from aldmp_torch.recognition.classifiers import make_classifier

        check_on_error(self.on_error)
        if y is None:
            y = getattr(X, "labels", None)
            if y is None:
                raise DataError("fit needs labels: pass y or a TrajectorySet with labels")
        y = np.asarray(y)
        data, ids, _ = as_trajectory_input(X, timestamps)
        if y.shape[0] != ids.shape[0]:
            raise DataError(f"got {ids.shape[0]} trajectories but {y.shape[0]} labels")
        features = clone(self.features) if self.features is not None else ALDMPFeatures()
        feature_spec(features)  # refuse transformers that cannot be saved / exported
        F, valid, problems = features.extract(data)
        valid = valid & np.isfinite(F).all(axis=1)
        if not valid.any():
            raise InvalidTrajectoryError(problems or "no trajectory could be encoded")
        features.fit(_take(data, np.flatnonzero(valid)))
        if problems and self.on_error == "raise":
            raise InvalidTrajectoryError(problems)
        if problems:
            warnings.warn(
                f"TrajectoryClassifier: {len(problems)} training trajectories could not be "
                "encoded and are left out (see skipped_)",
                stacklevel=2,
            )
        classifier = (
            clone(self.classifier) if self.classifier is not None else make_classifier("linear_svm")
        )
        classifier.fit(F[valid], y[valid])
        self._set_fitted(features, classifier, data)
        self.skipped_ = list(problems)
        return self

    def _set_fitted(self, features, classifier, data=None, coord_names=None, units=None):
        self.features_ = features
        self.classifier_ = classifier
        self.classes_ = np.asarray(classifier.classes_)
        self.n_dims_ = int(features.n_dims_)
        names = coord_names
        if names is None and data is not None and _is_trajectory_set(data):
            names = list(data.coord_names)
            units = units if units is not None else data.metadata.get("units")
        self.coord_names_ = (
            list(names) if names is not None else [f"x{j}" for j in range(self.n_dims_)]
        )
        if len(self.coord_names_) != self.n_dims_:
            raise ConfigError(
                f"coord_names has {len(self.coord_names_)} names for {self.n_dims_} dimensions"
            )
        self.n_features_ = int(len(features.get_feature_names_out()))
        n_in = getattr(classifier, "n_features_in_", self.n_features_)
        if int(n_in) != self.n_features_:
            raise ModelError(
                f"the classifier expects {n_in} features but the {type(features).__name__} "
                f"parameters give {self.n_features_}: they were not trained together"
            )
        self.feature_params_ = feature_spec(features)
        self.score_kind_, self.score_layout_ = score_layout(classifier, len(self.classes_))
        self.input_units_ = units
        self.skipped_ = getattr(self, "skipped_", [])

    @classmethod
    def from_fitted(
        cls,
        features: Any,
        classifier: Any,
        *,
        n_dims: int | None = None,
        coord_names: Sequence[str] | None = None,
        units: str | dict | None = None,
    ) -> TrajectoryClassifier:
        """A fitted TrajectoryClassifier from a transformer and a classifier trained on its
        features (e.g. the experiment's precomputed feature matrix), without refitting.

        Parameters
        ----------
        features : feature transformer
            Fitted (``n_dims_`` set), or unfitted with ``n_dims`` given.
        classifier : fitted classifier of ``features``'s feature vectors
        n_dims : int, optional
            Dimension of the trajectories when ``features`` is not fitted.
        coord_names, units
            Recorded as the model's input description.
        """
        check_is_fitted(classifier)
        if not hasattr(features, "n_dims_"):
            if n_dims is None:
                raise ConfigError("from_fitted: the transformer is not fitted; pass n_dims")
            features = clone(features)
            features.n_dims_ = int(n_dims)
        model = cls(features=features, classifier=classifier)
        model._set_fitted(features, classifier, coord_names=coord_names, units=units)
        return model

    # ---------------------------------------------------------------- predict

    def _check_dims(self, data: Any) -> None:
        if data is None:
            return
        if _is_trajectory_set(data):
            d = data.dim
        elif isinstance(data, np.ndarray) and data.ndim == 3:
            d = data.shape[2]
        else:
            dims = {np.asarray(p).reshape(np.asarray(p).shape[0], -1).shape[1] for p in data}
            if len(dims) != 1:
                raise ModelError(f"trajectories of different dimensions {sorted(dims)}")
            d = dims.pop()
        if d != self.n_dims_:
            raise ModelError(
                f"the model was trained on {self.n_dims_}-dimensional trajectories "
                f"({', '.join(self.coord_names_)}), got {d} dimension(s); pass the same "
                "coordinates in the same order"
            )

    def _class_scores(self, F: np.ndarray) -> np.ndarray:
        if self.score_kind_ == "proba":
            return np.asarray(self.classifier_.predict_proba(F), dtype=np.float64)
        raw = np.asarray(self.classifier_.decision_function(F), dtype=np.float64)
        return per_class_scores(raw, len(self.classes_), self.score_layout_)

    def _encode(self, data: Any) -> tuple[Any, np.ndarray, list[TrajectoryProblem]]:
        """What the classifier takes for every trajectory of ``data`` (feature rows), which are
        usable (finite features), and the problems found."""
        F, ok, found = self.features_.extract(data)
        return F, ok & np.isfinite(F).all(axis=1), found

    def _labels_and_scores(self, encoded: Any, rows: np.ndarray) -> tuple[Any, np.ndarray]:
        """Labels and per-class scores of the usable ``rows`` of :meth:`_encode`'s output."""
        F = encoded[rows]
        return self.classifier_.predict(F), self._class_scores(F)

    def predict_trajectories(self, X, timestamps=None, ids=None) -> Prediction:
        """Labels and per-class scores of every trajectory; bad ones reported, never raised.

        Parameters
        ----------
        X : TrajectorySet, DataFrame (long format with the model's coordinate columns),
            sequence of (T_i, d) arrays or (n, T, d) array
        timestamps : sequence of (T_i,) arrays, optional
        ids : sequence of str, optional

        Returns
        -------
        Prediction

        Raises
        ------
        ModelError
            When the data's dimension (or a DataFrame's columns) does not match the model.
        """
        check_is_fitted(self, "classifier_")
        data, data_ids, read_problems = as_trajectory_input(
            X, timestamps, ids, coord_names=self.coord_names_
        )
        self._check_dims(data)
        order: list[str] = []
        if _is_frame(X):  # every id of the frame, in order of first appearance
            order = list(dict.fromkeys(X[ID_COLUMN].astype(str).tolist()))
        else:
            order = [str(t) for t in data_ids]
        n, k = len(order), len(self.classes_)
        position = {tid: i for i, tid in enumerate(order)}
        labels = np.full(n, None, dtype=object)
        scores = np.full((n, k), np.nan)
        valid = np.zeros(n, dtype=bool)
        problems = [
            TrajectoryProblem(
                position[p.trajectory_id],
                p.reason,
                p.sample,
                p.trajectory_id,
                p.source,
                p.row,
                code=p.code,
            )
            for p in read_problems
        ]
        if data is not None and len(data_ids):
            encoded, ok, found = self._encode(data)
            for p in found:
                tid = str(data_ids[p.index])
                problems.append(
                    TrajectoryProblem(
                        position[tid], p.reason, p.sample, tid, p.source, p.row, code=p.code
                    )
                )
            rows = np.flatnonzero(ok)
            for i in np.flatnonzero(~ok):
                tid = str(data_ids[i])
                if not any(p.trajectory_id == tid for p in problems):
                    problems.append(
                        Problem.NON_FINITE_FEATURES.at(position[tid], trajectory_id=tid)
                    )
            if rows.size:
                target = np.asarray([position[str(data_ids[i])] for i in rows])
                pred, rows_scores = self._labels_and_scores(encoded, rows)
                labels[target] = list(pred)
                scores[target] = rows_scores
                valid[target] = True
        problems.sort(key=lambda p: p.index)
        return Prediction(
            np.asarray(order, dtype=str),
            labels,
            scores,
            self.score_kind_,
            self.classes_,
            valid,
            problems,
        )

    def _checked(self, X, timestamps) -> Prediction:
        result = self.predict_trajectories(X, timestamps)
        if result.problems:
            check_on_error(self.on_error)
            if self.on_error == "raise":
                raise InvalidTrajectoryError(result.problems)
            warnings.warn(
                f"{len(result.problems)} trajectories could not be classified; their label is "
                "None and their scores NaN",
                stacklevel=3,
            )
        return result

    def predict(self, X, timestamps=None) -> np.ndarray:
        """Predicted class of each trajectory, shape (n,) (None for bad ones with "skip")."""
        result = self._checked(X, timestamps)
        if result.valid.all():
            return np.asarray(list(result.labels), dtype=self.classes_.dtype)
        return result.labels

    @available_if(_has_proba)
    def predict_proba(self, X, timestamps=None) -> np.ndarray:
        """Class probabilities, shape (n, n_classes), columns ``classes_``.

        Only when the classifier gives probabilities (``score_kind_ == "proba"``: calibrated
        SVMs built with ``make_classifier(..., with_proba=True)``, the torch classifiers).
        """
        check_is_fitted(self, "classifier_")
        return self._checked(X, timestamps).scores

    def decision_function(self, X, timestamps=None) -> np.ndarray:
        """Per-class scores, shape (n, n_classes): probabilities or decision values."""
        return self._checked(X, timestamps).scores

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.three_d_array = True
        tags.input_tags.allow_nan = False
        return tags
