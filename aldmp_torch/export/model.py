"""Former home of :class:`TrajectoryClassifier`, kept so that old imports keep working.

The trained classifier on raw trajectories is a recognition concept: it lives in
:mod:`aldmp_torch.recognition.trajectory_classifier`. The saved-model format is
:mod:`aldmp_torch.export.model_file`, the MLflow flavour :mod:`aldmp_torch.export.mlflow_model`.
"""

from __future__ import annotations

from typing import Any

from aldmp_torch.recognition.trajectory_classifier import (
    ID_COLUMN,
    TIME_COLUMN,
    Prediction,
    TrajectoryClassifier,
    as_trajectory_input,
    build_features,
    feature_spec,
    score_layout,
    trajectories_from_long,
)

__all__ = [
    "ID_COLUMN",
    "TIME_COLUMN",
    "Prediction",
    "TrajectoryClassifier",
    "as_trajectory_input",
    "build_features",
    "feature_spec",
    "score_layout",
    "trajectories_from_long",
]


def __getattr__(name: str) -> Any:
    if name == "FEATURE_CLASSES":  # the former hand-kept list, now the feature registry
        from aldmp_torch.features.registry import feature_types

        return feature_types()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
