"""Speed-invariant recognizers on raw trajectories, and the recommended one.

Every recognizer here is a scikit-learn classifier that takes raw trajectories in ``fit(X, y)`` /
``predict(X)``: a list of ``(T_i, d)`` arrays (``d`` may be 60 for 20 joints x 3), one
``(n, T, d)`` array, or a :class:`~aldmp_torch.datasets.TrajectorySet` (whose groups then make
the inner folds subject-grouped). Each puts an
:class:`~aldmp_torch.features.views.ArcLengthResampler` in front of a time-series classifier, so
that the classifier sees paths uniform in arc length: re-timing a trajectory does not change its
input (up to the resampling of the samples themselves).

- :func:`arc_length_classifier`: one view + MiniRocket, DTW 1-NN or the torch 1-D CNN;
- :func:`recommended_classifier`: the recognizer to pick, an ensemble of eight arc-length
  MiniRocket views (whole body, the most moving joint, body-centred joints with the body's own
  path, the five most moving body-centred joints with the body's path; each as positions and as
  unit tangents along the arc length) whose min-max normalised scores are summed.

How the defaults were chosen
----------------------------
By nested, subject-grouped cross-validation on the training subjects (odd) of MSR Action3D only
(``scripts/select_recognizer.py``, never on the test subjects; outer folds hold out one training
subject, the procedure that builds the ensemble sees only the other four). Nested accuracy in %,
original / 2x faster / 2x slower / worst re-timed, seeds 0 and 1 of the kernels:

- positions + tangents, all eight views summed (the default): 92.3 / 91.9 / 92.3 / 88.7 and
  92.6 / 93.3 / 93.0 / 90.5;
- the same eight views, subset chosen by inner out-of-fold accuracy: 92.3 / 91.5 / 91.9 / 86.6
  and 90.5 / 92.3 / 91.2 / 88.7; with a logistic stacker: 93.0 / 92.3 / 93.0 / 87.7 and
  92.6 / 90.5 / 91.9 / 86.6;
- the four position views, cheapest subset within one point (the previous default):
  88.7 / 89.1 / 88.7 / 83.8 and 87.3 / 87.0 / 87.7 / 83.1; all four summed: 90.8 / 89.1 /
  90.1 / 85.6 and 89.4 / 89.4 / 89.8 / 86.3.

Choosing a subset on about 230 trajectories overfits the inner folds (it lost 1-3 points against
summing every view), so the default uses every view (``select="all"``); the tangent views add
about 2 points. Earlier runs of the same script chose 64 samples over 32 and 2,000 MiniRocket
kernels per view (10,000 were no better in the ensemble at five times the cost).
"""

from __future__ import annotations

from typing import Any

from sklearn.pipeline import Pipeline

from aldmp_torch.errors import ConfigError
from aldmp_torch.features.views import ArcLengthResampler
from aldmp_torch.recognition.ensemble import ViewEnsembleClassifier

__all__ = [
    "RECOGNIZER_KINDS",
    "RECOMMENDED_VIEWS",
    "arc_length_classifier",
    "recommended_classifier",
]

#: Classifiers :func:`arc_length_classifier` can put behind the resampler.
RECOGNIZER_KINDS = ("minirocket", "dtw", "cnn")

#: The views of :func:`recommended_classifier` (ArcLengthResampler parameters): four joint
#: choices, each as positions and as unit tangents along the arc length.
RECOMMENDED_VIEWS: dict[str, dict[str, Any]] = {
    "body": {},
    "hand": {"joints": 1},
    "centred_root": {"centre": "centroid", "keep_root": True},
    "centred_top5_root": {"joints": 5, "centre": "centroid", "keep_root": True},
    "body_tangent": {"output": "tangent"},
    "hand_tangent": {"joints": 1, "output": "tangent"},
    "centred_root_tangent": {"centre": "centroid", "keep_root": True, "output": "tangent"},
    "centred_top5_root_tangent": {
        "joints": 5,
        "centre": "centroid",
        "keep_root": True,
        "output": "tangent",
    },
}


def _time_series_classifier(kind: str, n_samples: int, random_state: int | None, params: dict):
    if kind == "minirocket":
        from aldmp_torch.recognition.peers import MiniRocketClassifier

        options = {"n_kernels": 2000, "length": n_samples, "random_state": random_state}
        return MiniRocketClassifier(**{**options, **params})
    if kind == "dtw":
        from aldmp_torch.recognition.peers import DTW1NNClassifier

        return DTW1NNClassifier(**{"window": 0.1, **params})
    if kind == "cnn":
        from aldmp_torch.recognition.cnn import TorchCNN1DClassifier

        return TorchCNN1DClassifier(**{"random_state": random_state, **params})
    raise ConfigError(f"unknown recognizer kind {kind!r}; allowed: {', '.join(RECOGNIZER_KINDS)}")


def arc_length_classifier(
    kind: str = "minirocket",
    *,
    n_samples: int = 64,
    joints=None,
    joint_dim: int = 3,
    centre=None,
    scale: bool = False,
    keep_root: bool = False,
    arc_length: str = "joint",
    output: str = "position",
    random_state: int | None = 0,
    **params: Any,
) -> Pipeline:
    """An arc-length view in front of a time-series classifier (unfitted Pipeline).

    Parameters
    ----------
    kind : {"minirocket", "dtw", "cnn"}
        :class:`~aldmp_torch.recognition.peers.MiniRocketClassifier` (2,000 kernels),
        :class:`~aldmp_torch.recognition.peers.DTW1NNClassifier` (band 0.1) or
        :class:`~aldmp_torch.recognition.cnn.TorchCNN1DClassifier`.
    n_samples, joints, joint_dim, centre, scale, keep_root, arc_length, output
        Of the :class:`~aldmp_torch.features.views.ArcLengthResampler` (``output="tangent"``
        for unit tangents along the arc length instead of positions).
    random_state : int or None
        Seeds the classifier.
    **params
        Parameters of the classifier (``n_kernels``, ``window``, ``epochs``, ``device``, ...).
    """
    resampler = ArcLengthResampler(
        n_samples=n_samples,
        joints=joints,
        joint_dim=joint_dim,
        centre=centre,
        scale=scale,
        keep_root=keep_root,
        arc_length=arc_length,
        output=output,
    )
    clf = _time_series_classifier(kind, n_samples, random_state, dict(params))
    return Pipeline([("resample", resampler), ("classifier", clf)])


def recommended_classifier(
    *,
    views: dict[str, dict[str, Any]] | None = None,
    kind: str = "minirocket",
    n_samples: int = 64,
    joint_dim: int = 3,
    select: str = "all",
    voting: str = "soft",
    cost_tolerance: float = 0.01,
    calibrate: bool = True,
    cv: int = 5,
    random_state: int | None = 0,
    **params: Any,
) -> ViewEnsembleClassifier:
    """The recommended speed-invariant recognizer (unfitted).

    An ensemble (:class:`~aldmp_torch.recognition.ensemble.ViewEnsembleClassifier`) of
    arc-length-resampled MiniRocket views of :data:`RECOMMENDED_VIEWS`: the whole body, the most
    moving joint (the acting hand, found from the training data), the body-centred joints with
    the centroid's own path, and the five most moving body-centred joints with the centroid's
    path, each as positions and as unit tangents ``dx/ds``. ``fit`` sums the views' min-max
    normalised scores (``select="all"``; ``select="cv"`` picks a subset by out-of-fold accuracy
    instead, which was less accurate in nested cross-validation, see the module docstring) and
    calibrates a softmax temperature for ``predict_proba`` on out-of-fold scores (folds grouped
    by subject when the input is a TrajectorySet with groups, or ``groups`` is given).
    No skeleton layout is needed: ``joint_dim`` says how many columns one joint has; input whose
    dimension is not a multiple of it is one joint (every view then sees the whole path).

    Parameters
    ----------
    views : dict of name -> ArcLengthResampler parameters, optional
        Candidate views (default :data:`RECOMMENDED_VIEWS`).
    kind : {"minirocket", "dtw", "cnn"}, default="minirocket"
    n_samples : int, default=64
    joint_dim : int, default=3
    select : {"all", "cv"}, default="all"
        Sum every view, or the subset chosen on out-of-fold scores.
    cost_tolerance : float, default=0.01
        With ``select="cv"``: the cheapest subset of views whose out-of-fold accuracy is within
        this much (0.01 = one point) of the best one.
    voting, calibrate, cv, random_state
        Of the ensemble.
    **params
        Parameters of every view's classifier.

    Returns
    -------
    ViewEnsembleClassifier

    Examples
    --------
    >>> model = recommended_classifier()            # doctest: +SKIP
    >>> model.fit(train_set, train_set.labels)      # doctest: +SKIP
    >>> model.predict(test_trajectories)            # doctest: +SKIP
    """
    chosen = RECOMMENDED_VIEWS if views is None else dict(views)
    members = [
        (
            name,
            arc_length_classifier(
                kind,
                n_samples=n_samples,
                joint_dim=joint_dim,
                random_state=random_state,
                **{**dict(view), **params},
            ),
        )
        for name, view in chosen.items()
    ]
    return ViewEnsembleClassifier(
        members,
        voting=voting,
        select=select,
        cost_tolerance=cost_tolerance,
        calibrate=calibrate,
        cv=cv,
        random_state=random_state,
    )
