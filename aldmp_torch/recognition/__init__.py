"""Action recognition from trajectories (Sec. 6 of the paper): the building blocks.

- :mod:`~aldmp_torch.recognition.classifiers`: torch classifiers as scikit-learn estimators,
  SVMs, tiny-class-safe grid search and calibration, and the :func:`make_classifier` factory;
- :mod:`~aldmp_torch.recognition.splits`: per-class stratified train-ratio splits, nested across
  ratios (Fig. 10), and subject-wise protocols;
- :mod:`~aldmp_torch.recognition.metrics`: flat metric dicts and confusion matrices;
- :mod:`~aldmp_torch.recognition.peers`: DTW 1-NN and MiniRocket on raw trajectories, the
  methods a user would choose instead of AL-DMP features;
- :mod:`~aldmp_torch.recognition.recognizers`: speed-invariant recognizers on raw trajectories
  (an arc-length view in front of MiniRocket, DTW 1-NN or the torch 1-D CNN of
  :mod:`~aldmp_torch.recognition.cnn`), view ensembles (:mod:`~aldmp_torch.recognition.ensemble`)
  and :func:`recommended_classifier`, the recognizer to pick;
- :mod:`~aldmp_torch.recognition.trajectory_classifier`: :class:`TrajectoryClassifier`, features +
  classifier on raw trajectories (the object that is saved, logged and exported), and
  :mod:`~aldmp_torch.recognition.recognizer_model`: :class:`RecognizerModel`, the same for a
  recognizer that takes raw trajectories itself (saved and logged too; no ONNX export).

Feature vectors follow the project's layout ``(n, d*N)`` (dimension-major forcing-term weights);
raw trajectories are lists of ``(T_i, d)`` arrays.
"""

from aldmp_torch.recognition.classifiers import (
    CLASSIFIER_KINDS,
    SafeCalibratedClassifierCV,
    SafeGridSearchCV,
    TorchLogisticRegression,
    TorchMLPClassifier,
    make_classifier,
    resolve_device,
    resolve_dtype,
)
from aldmp_torch.recognition.cnn import TorchCNN1DClassifier
from aldmp_torch.recognition.ensemble import ViewEnsembleClassifier
from aldmp_torch.recognition.metrics import (
    classification_metrics,
    confusion_matrix,
    metric_key,
    plot_confusion_matrix,
)
from aldmp_torch.recognition.peers import (
    DTW1NNClassifier,
    MiniRocketClassifier,
    as_trajectory_list,
    check_trajectories,
    normalize_trajectories,
    to_fixed_length,
)
from aldmp_torch.recognition.recognizer_model import RecognizerModel
from aldmp_torch.recognition.recognizers import (
    RECOMMENDED_VIEWS,
    arc_length_classifier,
    recommended_classifier,
)
from aldmp_torch.recognition.splits import (
    DEFAULT_RATIOS,
    cross_subject_split,
    leave_subjects_out,
    n_train_per_class,
    ratio_splits,
)
from aldmp_torch.recognition.trajectory_classifier import TrajectoryClassifier

__all__ = [
    "CLASSIFIER_KINDS",
    "DEFAULT_RATIOS",
    "DTW1NNClassifier",
    "MiniRocketClassifier",
    "RECOMMENDED_VIEWS",
    "RecognizerModel",
    "TorchCNN1DClassifier",
    "ViewEnsembleClassifier",
    "arc_length_classifier",
    "SafeCalibratedClassifierCV",
    "SafeGridSearchCV",
    "TorchLogisticRegression",
    "TorchMLPClassifier",
    "TrajectoryClassifier",
    "as_trajectory_list",
    "check_trajectories",
    "classification_metrics",
    "confusion_matrix",
    "cross_subject_split",
    "leave_subjects_out",
    "make_classifier",
    "metric_key",
    "n_train_per_class",
    "normalize_trajectories",
    "plot_confusion_matrix",
    "ratio_splits",
    "recommended_classifier",
    "resolve_device",
    "resolve_dtype",
    "to_fixed_length",
]
