"""The classifier of a fitted model as ONNX (:func:`export_classifier_onnx`).

skl2onnx converts the SVM pipelines (with or without calibration); the torch classifiers are
traced by the torch ONNX exporter. The layout of the converted scores is found by comparing
them with the in-process classifier, and an export that disagrees is refused.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from aldmp_torch.errors import ModelError
from aldmp_torch.export.onnx_features import OPSET, _onnx_export
from aldmp_torch.export.runtime import (
    per_class_scores,
    postprocess_scores,
)
from aldmp_torch.recognition.trajectory_classifier import TrajectoryClassifier

__all__ = ["export_classifier_onnx"]


class _Logits(torch.nn.Module):
    """Forward pass of a fitted torch classifier (:func:`~aldmp_torch.recognition.classifiers.
    mlp_logits` on standardised features) with its weights as constants."""

    def __init__(self, clf: Any):
        super().__init__()
        self.n_layers = len(clf.coefs_)
        self.register_buffer("mean", torch.as_tensor(np.asarray(clf.mean_, dtype=np.float64)))
        self.register_buffer("scale", torch.as_tensor(np.asarray(clf.scale_, dtype=np.float64)))
        for i, (w, b) in enumerate(zip(clf.coefs_, clf.intercepts_, strict=True)):
            self.register_buffer(f"w{i}", torch.as_tensor(np.asarray(w, dtype=np.float64)))
            self.register_buffer(f"b{i}", torch.as_tensor(np.asarray(b, dtype=np.float64)))

    def forward(self, features: Tensor) -> Tensor:
        from aldmp_torch.recognition.classifiers import mlp_logits

        x = (features - self.mean) / self.scale
        weights = [getattr(self, f"w{i}") for i in range(self.n_layers)]
        biases = [getattr(self, f"b{i}") for i in range(self.n_layers)]
        return mlp_logits(x, weights, biases)


def _unwrap(clf: Any) -> tuple[Any, str]:
    """The estimator to convert and the post-processing of its scores."""
    from aldmp_torch.export.model_file import _strip_grid_search
    from aldmp_torch.recognition.classifiers import SafeCalibratedClassifierCV, SafeGridSearchCV

    post = "none"
    while True:
        if isinstance(clf, SafeGridSearchCV):
            clf = clf.estimator_
        elif isinstance(clf, SafeCalibratedClassifierCV):
            if not clf.calibrated_:
                post = "softmax_half" if len(clf.classes_) == 2 else "softmax"
            clf = clf.estimator_
        else:
            return _strip_grid_search(clf), post


def export_classifier_onnx(
    model: TrajectoryClassifier, path: str | Path, sample: np.ndarray
) -> dict[str, Any]:
    """Write the classifier of a fitted model to ``path``; returns its manifest entry.

    The layout of the ONNX scores is found by comparing them with the in-process classifier on
    ``sample`` (feature rows); an export whose labels or scores differ raises.

    Raises
    ------
    ModelError
        When the classifier cannot be converted or the converted one does not agree.
    """
    import onnxruntime as ort

    path = Path(path)
    est, post = _unwrap(model.classifier_)
    n_features = model.n_features_
    name = type(est).__name__
    if name in ("TorchLogisticRegression", "TorchMLPClassifier"):
        module = _Logits(est).eval()
        _onnx_export(
            module,
            (torch.zeros(2, n_features, dtype=torch.float64),),
            path,
            input_names=["features"],
            output_names=["logits"],
            dynamic_axes={"features": {0: "batch"}, "logits": {0: "batch"}},
        )
        entry = {
            "file": path.name,
            "converter": "torch.onnx",
            "input_name": "features",
            "input_dtype": "float64",
            "score_output": "logits",
            "label_output": None,
            "score_layout": "per_class",
            "score_postprocess": "softmax",
        }
    else:
        from skl2onnx import convert_sklearn
        from skl2onnx.common.data_types import DoubleTensorType
        from sklearn.calibration import CalibratedClassifierCV

        if isinstance(est, CalibratedClassifierCV) and len(model.classes_) == 2:
            raise ModelError(
                "skl2onnx converts calibrated two-class SVMs with the wrong sign (its "
                "probabilities do not match scikit-learn's), so they cannot be exported; for "
                "two classes train with with_proba=false (decision scores) or a torch "
                "classifier, or use the MLflow model"
            )

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FutureWarning)  # skl2onnx reads SVC.probA_
                onx = convert_sklearn(
                    est,
                    initial_types=[("features", DoubleTensorType([None, n_features]))],
                    options={id(est): {"zipmap": False}},
                    target_opset={"": OPSET, "ai.onnx.ml": 3},
                )
        except Exception as exc:  # noqa: BLE001 - skl2onnx raises many types
            raise ModelError(
                f"skl2onnx cannot convert {name} ({type(exc).__name__}: {exc}); the standalone "
                "export supports SVM pipelines (with or without calibration) and the torch "
                "classifiers"
            ) from None
        path.write_bytes(onx.SerializeToString())
        entry = {
            "file": path.name,
            "converter": "skl2onnx",
            "input_name": "features",
            "input_dtype": "float64",
            "score_output": "probabilities",
            "label_output": "label",
            "score_postprocess": post,
        }
    options = ort.SessionOptions()
    options.log_severity_level = 3  # as the runtime's sessions: errors only
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    outputs = dict(
        zip(
            [o.name for o in session.get_outputs()],
            session.run(None, {"features": np.ascontiguousarray(sample, dtype=np.float64)}),
            strict=True,
        )
    )
    expected = model._class_scores(sample)
    raw = outputs[entry["score_output"]]
    post = entry["score_postprocess"]
    k = len(model.classes_)
    if model.score_kind_ == "proba" and post == "none":
        layouts = ["per_class"]  # probabilities, or logits turned into them
    else:  # decision values: which of the known layouts the converter produced
        layouts = ["per_class", "pairwise", "binary_negated", "binary"]
    chosen = None
    tol = 1e-4 * (1.0 + float(np.abs(expected).max(initial=0.0)))
    for layout in layouts:
        try:
            got = postprocess_scores(per_class_scores(raw, k, layout), post)
        except (ValueError, IndexError, ModelError):
            continue
        if got.shape == expected.shape and np.allclose(got, expected, rtol=1e-4, atol=tol):
            chosen = layout
            break
    if chosen is None:
        raise ModelError(
            f"the ONNX {name} gives scores that match none of the known layouts of the "
            "in-process classifier; the export is refused"
        )
    entry["score_layout"] = chosen
    entry["score_kind"] = model.score_kind_
    if entry["label_output"]:
        onnx_labels = np.asarray(outputs["label"]).astype(str)
        ref = np.asarray(model.classifier_.predict(sample)).astype(str)
        if not np.array_equal(onnx_labels, ref):
            raise ModelError(f"the ONNX {name} predicts other labels than the model; refused")
    return entry


# --------------------------------------------------------------------------------------------
# the export folder
