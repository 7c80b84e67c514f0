"""A fitted recognizer on raw trajectories, as it is saved, logged and served.

The recognizers of :mod:`~aldmp_torch.recognition.recognizers` (the recommended ensemble, an
arc-length view in front of MiniRocket, DTW 1-NN or the 1-D CNN) and the peers of
:mod:`~aldmp_torch.recognition.peers` take raw trajectories themselves: there is no feature
transformer in front of them. :class:`RecognizerModel` wraps one with the description of its
input (dimension, coordinate names, units) and gives it the interface of
:class:`~aldmp_torch.recognition.TrajectoryClassifier`: ``predict_trajectories`` (one row per
trajectory, bad trajectories reported by id and never raised), ``predict``, scores, so that
``save_model``, the MLflow flavour and ``aldmp-predict`` treat both alike.

Scores are ``predict_proba`` when the recognizer has it (the ensemble's calibrated
probabilities, the CNN's softmax), else its per-class ``decision_function`` (MiniRocket's ridge
scores, minus DTW distances). Labels are the recognizer's own ``predict``, the same call as on
the in-memory estimator (the ensemble gives both from one pass over its views,
``predict_with_proba``, with the same values).
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from typing import Any

import numpy as np
from sklearn.base import clone
from sklearn.utils.validation import check_is_fitted

from aldmp_torch.errors import ConfigError, DataError, TrajectoryProblem, check_on_error
from aldmp_torch.recognition.peers import as_trajectory_list, check_trajectories
from aldmp_torch.recognition.trajectory_classifier import TrajectoryClassifier

__all__ = ["RecognizerModel", "recognizer_name", "recognizer_score_kind"]

#: Samples a trajectory needs to be classified by a raw-trajectory recognizer.
_MIN_SAMPLES = 2


def recognizer_name(recognizer: Any) -> str:
    """A short name of a recognizer: its class, with a pipeline's steps or an ensemble's views,
    e.g. ``"Pipeline(ArcLengthResampler, MiniRocketClassifier)"``."""
    name = type(recognizer).__name__
    if hasattr(recognizer, "steps"):
        return f"{name}({', '.join(type(step).__name__ for _, step in recognizer.steps)})"
    views = getattr(recognizer, "estimators_", None)
    if isinstance(views, dict) and views:
        return f"{name}({', '.join(views)})"
    return name


def recognizer_score_kind(recognizer: Any) -> str:
    """``"proba"`` when the fitted recognizer has ``predict_proba``, else ``"decision"``.

    Raises
    ------
    ConfigError
        When it has neither (it gives labels only).
    """
    if hasattr(recognizer, "predict_proba"):
        return "proba"
    if hasattr(recognizer, "decision_function"):
        return "decision"
    raise ConfigError(
        f"{type(recognizer).__name__} has neither predict_proba nor decision_function; a "
        "saved recognizer needs one score a class"
    )


class RecognizerModel(TrajectoryClassifier):
    """A recognizer on raw trajectories with its input description (scikit-learn estimator).

    Parameters
    ----------
    recognizer : classifier on raw trajectories
        E.g. :func:`~aldmp_torch.recognition.recommended_classifier` (cloned in ``fit``).
    on_error : {"raise", "skip"}
        As for :class:`~aldmp_torch.recognition.TrajectoryClassifier` (``predict`` of bad
        trajectories); :meth:`predict_trajectories` never raises on them.

    Attributes
    ----------
    recognizer_ : fitted recognizer
    classifier_ : the same object (the name the shared prediction code uses)
    features_ : None
        No feature transformer: the recognizer takes the trajectories.
    classes_, n_dims_, coord_names_, input_units_, score_kind_
        As for TrajectoryClassifier.
    """

    def __init__(self, recognizer=None, on_error: str = "raise"):
        self.recognizer = recognizer
        self.on_error = on_error

    def fit(self, X, y=None, groups=None) -> RecognizerModel:
        """Fit the recognizer on raw trajectories (groups: subjects for its inner folds)."""
        check_on_error(self.on_error)
        if self.recognizer is None:
            raise ConfigError("RecognizerModel needs a recognizer")
        if y is None:
            y = getattr(X, "labels", None)
            if y is None:
                raise DataError("fit needs labels: pass y or a TrajectorySet with labels")
        recognizer = clone(self.recognizer)
        kwargs = {}
        if groups is not None and "groups" in inspect.signature(recognizer.fit).parameters:
            kwargs["groups"] = groups
        recognizer.fit(X, np.asarray(y), **kwargs)
        names = list(X.coord_names) if hasattr(X, "coord_names") else None
        units = (getattr(X, "metadata", None) or {}).get("units")
        dims = X.dim if hasattr(X, "dim") else as_trajectory_list(X)[0].shape[1]
        self._set_recognizer(recognizer, int(dims), names, units)
        self.skipped_ = []
        return self

    @classmethod
    def from_fitted(
        cls,
        recognizer: Any,
        *,
        n_dims: int,
        coord_names: Sequence[str] | None = None,
        units: str | dict | None = None,
    ) -> RecognizerModel:
        """A RecognizerModel of a recognizer fitted on ``n_dims``-dimensional trajectories."""
        check_is_fitted(recognizer)
        model = cls(recognizer=recognizer)
        model._set_recognizer(recognizer, int(n_dims), coord_names, units)
        model.skipped_ = []
        return model

    def _set_recognizer(self, recognizer, n_dims, coord_names, units) -> None:
        self.recognizer_ = self.classifier_ = recognizer
        self.features_ = None
        self.feature_params_ = None
        self.n_features_ = None
        self.classes_ = np.asarray(recognizer.classes_)
        self.n_dims_ = int(n_dims)
        self.coord_names_ = (
            list(coord_names) if coord_names is not None else [f"x{j}" for j in range(n_dims)]
        )
        if len(self.coord_names_) != self.n_dims_:
            raise ConfigError(
                f"coord_names has {len(self.coord_names_)} names for {self.n_dims_} dimensions"
            )
        self.score_kind_ = recognizer_score_kind(recognizer)
        self.score_layout_ = "per_class"
        self.input_units_ = units

    def _encode(self, data: Any) -> tuple[list[np.ndarray], np.ndarray, list[TrajectoryProblem]]:
        positions = as_trajectory_list(data)
        problems = check_trajectories(positions, self.n_dims_, min_samples=_MIN_SAMPLES)
        ok = np.ones(len(positions), dtype=bool)
        ok[[p.index for p in problems]] = False
        return positions, ok, problems

    def _labels_and_scores(
        self, encoded: list[np.ndarray], rows: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        batch = [encoded[int(i)] for i in rows]
        if self.score_kind_ == "proba" and hasattr(self.recognizer_, "predict_with_proba"):
            labels, scores = self.recognizer_.predict_with_proba(batch)  # one pass (ensemble)
        elif self.score_kind_ == "proba":
            labels, scores = self.recognizer_.predict(batch), self.recognizer_.predict_proba(batch)
        else:
            labels = self.recognizer_.predict(batch)
            scores = self.recognizer_.decision_function(batch)
        scores = np.asarray(scores, dtype=np.float64)
        if scores.shape != (len(batch), self.classes_.shape[0]):
            raise ConfigError(
                f"{type(self.recognizer_).__name__} gives scores of shape {scores.shape} for "
                f"{len(batch)} trajectories and {self.classes_.shape[0]} classes"
            )
        return labels, scores
