"""Trained trajectory classifiers for use elsewhere: MLflow models, a registry, standalone export.

- :class:`TrajectoryClassifier` (defined in :mod:`aldmp_torch.recognition.trajectory_classifier`,
  re-exported here): feature transformer + classifier whose input is raw trajectories (ragged,
  optional timestamps) and whose output is labels and per-class probabilities or scores;
- :mod:`~aldmp_torch.export.model_file`: the pickle-free, checksummed model folder (no MLflow);
- :mod:`~aldmp_torch.export.mlflow_model`: the MLflow flavour, :func:`log_trajectory_classifier`
  (a ``python_function`` model with a long-format input signature) and :func:`load_model` from
  folders or MLflow URIs;
- :mod:`~aldmp_torch.export.registry`: register a run's model, aliases such as ``champion``,
  ``aldmp-register``;
- :mod:`~aldmp_torch.export.standalone`: ``aldmp-export``, an ONNX folder that needs only numpy
  and onnxruntime at inference (:mod:`~aldmp_torch.export.runtime` is its runtime);
- :mod:`~aldmp_torch.export.predict`: ``aldmp-predict`` on CSV / Parquet / C3D files.

MLflow, onnx, skl2onnx and onnxruntime are imported only inside the functions that need them.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "FEATURE_CLASSES",
    "Prediction",
    "TrajectoryClassifier",
    "as_trajectory_input",
    "build_features",
    "feature_spec",
    "trajectories_from_long",
    "save_model",
    "load_model",
    "log_trajectory_classifier",
    "log_recognition_model",
    "register_model",
    "set_alias",
    "export_standalone",
    "load_export",
]

_TRAJECTORY_CLASSIFIER = "aldmp_torch.recognition.trajectory_classifier"
_LAZY = {
    "Prediction": _TRAJECTORY_CLASSIFIER,
    "TrajectoryClassifier": _TRAJECTORY_CLASSIFIER,
    "as_trajectory_input": _TRAJECTORY_CLASSIFIER,
    "build_features": _TRAJECTORY_CLASSIFIER,
    "feature_spec": _TRAJECTORY_CLASSIFIER,
    "trajectories_from_long": _TRAJECTORY_CLASSIFIER,
    "save_model": "aldmp_torch.export.mlflow_model",
    "load_model": "aldmp_torch.export.mlflow_model",
    "log_trajectory_classifier": "aldmp_torch.export.mlflow_model",
    "log_recognition_model": "aldmp_torch.export.mlflow_model",
    "register_model": "aldmp_torch.export.registry",
    "set_alias": "aldmp_torch.export.registry",
    "export_standalone": "aldmp_torch.export.standalone",
    "FEATURE_CLASSES": "aldmp_torch.export.model",  # the feature registry, as before
}


def __getattr__(name: str) -> Any:
    if name == "load_export":
        from aldmp_torch.export.runtime import load

        return load
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        if name != "FEATURE_CLASSES":  # the registry may grow: never cache a snapshot
            globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
