r"""``aldmp-export``: a folder that classifies trajectories with numpy + onnxruntime only.

The export holds the feature extractor as an ONNX graph, the classifier as a second ONNX graph
(skl2onnx for the SVM pipelines, the torch ONNX exporter for the torch classifiers), a JSON
manifest (classes, feature parameters, input dimension / coordinate names / units, package
versions, sha256 of every file and of its own content) and the runtime
:mod:`aldmp_torch.export.runtime`, copied as ``aldmp_runtime.py``.

Feature graph
-------------
The feature graph is :class:`~aldmp_torch.features.graph.FeatureGraph`: the transformer's
traceable fit (:mod:`aldmp_torch.primitives.traceable`, status codes instead of exceptions)
plus the transformer's own normalisation, traced here with the TorchScript-based ONNX exporter
(``searchsorted`` becomes a comparison count, ONNX has no such operator). The result matches
the library's features within float round-off (tested, and checked again on every export: the
manifest's ``parity``).
"""

from __future__ import annotations

import json
import shutil
import sys
import time
import warnings
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from aldmp_torch.errors import ALDMPError, ConfigError, ModelError
from aldmp_torch.export.runtime import (
    FORMAT,
    FORMAT_VERSION,
    MANIFEST,
    manifest_digest,
    per_class_scores,
    postprocess_scores,
    sha256_file,
)
from aldmp_torch.features.graph import FeatureGraph
from aldmp_torch.primitives.traceable import (
    SCAN_STEPS,
    spd_solve,
    spline_tangents_scan,
    tridiagonal_solve,
)
from aldmp_torch.problems import status_table, template_table
from aldmp_torch.recognition.trajectory_classifier import TrajectoryClassifier

__all__ = [
    "SCAN_STEPS",
    "OPSET",
    "STATUS_CODES",
    "FeatureGraph",
    "spline_tangents_scan",
    "tridiagonal_solve",
    "spd_solve",
    "export_features_onnx",
    "export_classifier_onnx",
    "export_standalone",
    "main",
]

#: ONNX opset of the exported graphs.
OPSET = 17
#: Status codes of the feature graph and what they mean (0: features computed), from the one
#: problem table (:mod:`aldmp_torch.problems`) with the export's constants filled in.
STATUS_CODES: dict[int, str] = status_table(min_samples=3)


# --------------------------------------------------------------------------------------------
# ONNX export
# --------------------------------------------------------------------------------------------

_SYMBOLICS_REGISTERED = False


def _searchsorted_symbolic(g, sorted_seq, values, out_int32, right, side, sorter):
    """ONNX for ``torch.searchsorted`` on a sorted last axis: count of ``sorted <(=) value``."""
    from torch.onnx import symbolic_helper

    right_v = symbolic_helper._maybe_get_const(right, "b")
    side_v = symbolic_helper._maybe_get_const(side, "s")
    use_right = right_v is True or side_v == "right"
    seq = g.op("Unsqueeze", sorted_seq, g.op("Constant", value_t=torch.tensor([-2])))
    val = g.op("Unsqueeze", values, g.op("Constant", value_t=torch.tensor([-1])))
    hit = g.op("LessOrEqual", seq, val) if use_right else g.op("Less", seq, val)
    count = g.op("Cast", hit, to_i=7)  # int64
    return g.op("ReduceSum", count, g.op("Constant", value_t=torch.tensor([-1])), keepdims_i=0)


def _cumsum_symbolic(g, values, dim, dtype):
    """``torch.cumsum`` also on booleans (ONNX CumSum takes numbers only: count in int64)."""
    from torch.onnx import symbolic_opset11

    if values.type().scalarType() == "Bool":
        values = g.op("Cast", values, to_i=7)
    return symbolic_opset11.cumsum(g, values, dim, dtype)


def _where_symbolic(g, condition, self=None, other=None, _outputs=None):
    """``torch.where`` also between booleans (onnxruntime's Where has no bool kernel)."""
    from torch.onnx import symbolic_opset9

    boolean = self is not None and all(
        v.type().scalarType() == "Bool" for v in (self, other) if hasattr(v, "type")
    )
    if not boolean:
        return symbolic_opset9.where(g, condition, self, other, _outputs)
    if condition.type().scalarType() != "Bool":
        condition = g.op("Cast", condition, to_i=9)
    picked = g.op(
        "Where", condition, g.op("Cast", self, to_i=2), g.op("Cast", other, to_i=2)
    )  # uint8
    return g.op("Cast", picked, to_i=9)


def _register_symbolics() -> None:
    global _SYMBOLICS_REGISTERED
    if not _SYMBOLICS_REGISTERED:
        torch.onnx.register_custom_op_symbolic("aten::searchsorted", _searchsorted_symbolic, OPSET)
        torch.onnx.register_custom_op_symbolic("aten::cumsum", _cumsum_symbolic, OPSET)
        torch.onnx.register_custom_op_symbolic("aten::where", _where_symbolic, OPSET)
        _SYMBOLICS_REGISTERED = True


def _onnx_export(module: torch.nn.Module, args: tuple, path: Path, **kwargs: Any) -> None:
    """The TorchScript-based ONNX exporter (dynamic shapes without onnxscript), quietly."""
    _register_symbolics()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module,
            args,
            str(path),
            dynamo=False,
            opset_version=OPSET,
            do_constant_folding=True,
            **kwargs,
        )


def _example_batch(n_dims: int, dtype: torch.dtype) -> tuple[Tensor, Tensor, Tensor]:
    g = torch.Generator().manual_seed(0)
    pos = torch.cumsum(torch.rand(3, 12, n_dims, generator=g, dtype=torch.float64), dim=1)
    t = torch.cumsum(0.5 + torch.rand(3, 12, generator=g, dtype=torch.float64), dim=1)
    return pos.to(dtype), t.to(dtype), torch.tensor([12, 9, 7])


def export_features_onnx(transformer: Any, path: str | Path) -> dict[str, Any]:
    """Write the feature graph of a fitted transformer to ``path``; returns its manifest entry.

    Raises
    ------
    ConfigError
        For transformers without a graph, or a device other than the CPU in the parameters
        (the graph always runs where onnxruntime runs).
    """
    graph = FeatureGraph(transformer).eval()
    dtype = graph.dtype
    n_dims = int(transformer.n_dims_)
    args = _example_batch(n_dims, dtype)
    path = Path(path)
    _onnx_export(
        graph,
        args,
        path,
        input_names=["positions", "timestamps", "lengths"],
        output_names=["features", "status"],
        dynamic_axes={
            "positions": {0: "batch", 1: "samples"},
            "timestamps": {0: "batch", 1: "samples"},
            "lengths": {0: "batch"},
            "features": {0: "batch"},
            "status": {0: "batch"},
        },
    )
    params = {k: _json_value(v) for k, v in transformer.get_params(deep=False).items()}
    min_samples = int(graph.core.config.min_samples)
    return {
        "file": path.name,
        "class": type(transformer).__name__,
        "params": params,
        "names": [str(c) for c in transformer.get_feature_names_out()],
        "n_features": len(transformer.get_feature_names_out()),
        "dtype": str(transformer.dtype),
        "dt": float(transformer.dt),
        "min_samples": min_samples,
        "n_resample_points": int(graph.u.shape[0]),
        "status_codes": {str(k): v for k, v in status_table(min_samples=min_samples).items()},
        "problems": template_table(),
        "inputs": {
            "positions": f"(batch, samples, {n_dims}) {transformer.dtype}",
            "timestamps": f"(batch, samples) {transformer.dtype}",
            "lengths": "(batch,) int64: valid samples per row, the rest is padding",
        },
        "outputs": {"features": "(batch, n_features) float64", "status": "(batch,) int64"},
    }


def _json_value(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [_json_value(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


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
# --------------------------------------------------------------------------------------------


def synthetic_trajectories(
    n_dims: int, n: int = 12, seed: int = 0
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Smooth random curves of various lengths with jittered timestamps (for parity checks)."""
    rng = np.random.default_rng(seed)
    positions, times = [], []
    for i in range(n):
        k = int(rng.integers(8, 160))
        u = np.linspace(0.0, 1.0, k)[:, None]
        freq = rng.uniform(0.3, 2.0, (1, n_dims))
        phase = rng.uniform(0, 2 * np.pi, (1, n_dims))
        p = np.sin(2 * np.pi * freq * u + phase) + rng.normal(0, 0.2, (1, n_dims)) * u
        if i % 4 == 3:  # a pause in the middle
            p = np.concatenate([p[: k // 2], np.repeat(p[k // 2 : k // 2 + 1], 5, 0), p[k // 2 :]])
        positions.append(p)
        times.append(np.cumsum(rng.uniform(0.5, 1.5, p.shape[0])))
    return positions, times


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in (
        "aldmp_torch",
        "torch",
        "numpy",
        "scikit-learn",
        "onnx",
        "onnxruntime",
        "skl2onnx",
    ):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            pass
    return out


def _write_manifest(folder: Path, manifest: dict[str, Any]) -> None:
    manifest["files"] = {
        p.name: sha256_file(p)
        for p in sorted(folder.iterdir())
        if p.is_file() and p.name != MANIFEST
    }
    manifest.pop("content_sha256", None)
    manifest["content_sha256"] = manifest_digest(manifest)
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True))


def export_standalone(
    model: TrajectoryClassifier,
    out: str | Path,
    *,
    example: Any = None,
    archive: bool = False,
    metadata: dict[str, Any] | None = None,
) -> Path:
    """Export a fitted model to a folder needing only numpy + onnxruntime at inference.

    Parameters
    ----------
    model : TrajectoryClassifier
    out : path-like
        New (or empty) folder.
    example : TrajectorySet or sequence of (T_i, d) arrays, optional
        Trajectories for the parity check (default: synthetic smooth curves of the model's
        dimension, with timestamps and with pauses).
    archive : bool
        Also write ``<out>.zip`` (which :func:`aldmp_torch.export.runtime.load` reads).
    metadata : dict, optional
        Stored in the manifest (e.g. the source run and model URI).

    Returns
    -------
    Path
        The folder (or the zip archive when ``archive``).

    Raises
    ------
    ModelError
        When a part cannot be converted, or the exported model disagrees with the in-process
        one on the parity check (labels must be identical, scores within 1e-4 relative).
    """
    from aldmp_torch.export.runtime import ExportedClassifier

    folder = Path(out)
    if folder.exists() and any(folder.iterdir()):
        raise ConfigError(f"{folder} exists and is not empty; choose a new folder")
    folder.mkdir(parents=True, exist_ok=True)
    try:
        feature_entry = export_features_onnx(model.features_, folder / "features.onnx")
        if example is None:
            positions, times = synthetic_trajectories(model.n_dims_)
            from aldmp_torch.datasets import TrajectorySet

            example = TrajectorySet(positions, timestamps=times)
        reference = model.predict_trajectories(example)
        F, ok, _ = model.features_.extract(example)
        sample = F[ok & np.isfinite(F).all(axis=1)]
        if sample.shape[0] == 0:
            raise ModelError("no example trajectory could be encoded; pass example=...")
        classifier_entry = export_classifier_onnx(model, folder / "classifier.onnx", sample)
        shutil.copyfile(Path(__file__).with_name("runtime.py"), folder / "aldmp_runtime.py")
        from aldmp_torch.export.model_file import _classes_record

        manifest: dict[str, Any] = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "package": {"name": "aldmp_torch", "version": _versions().get("aldmp_torch")},
            "versions": _versions(),
            "feature": feature_entry,
            "classifier": classifier_entry,
            "classes": _classes_record(model.classes_),
            "input": {
                "n_dims": model.n_dims_,
                "coord_names": list(model.coord_names_),
                "units": model.input_units_,
                "timestamps": "optional, strictly increasing, in the unit of the training "
                "data; absent: uniform with step feature.dt",
            },
            "runtime": {"module": "aldmp_runtime.py", "requires": ["numpy", "onnxruntime"]},
            "metadata": _json_safe(metadata or {}),
        }
        _write_manifest(folder, manifest)
        exported = ExportedClassifier(folder).predict(
            *_as_lists(example), ids=[str(i) for i in reference.ids]
        )
        parity = _parity(reference, exported, model, example)
        manifest["parity"] = parity
        _write_manifest(folder, manifest)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    if archive:
        target = folder.with_suffix(".zip")
        with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zf:
            for p in sorted(folder.iterdir()):
                zf.write(p, f"{folder.name}/{p.name}")
        return target
    return folder


def _json_safe(value: Any) -> Any:
    return json.loads(json.dumps(value, default=str))


def _as_lists(example: Any) -> tuple[list[np.ndarray], list[np.ndarray] | None]:
    if hasattr(example, "positions") and hasattr(example, "timestamps"):
        times = None if example.timestamps is None else list(example.timestamps)
        return list(example.positions), times
    return [np.asarray(p) for p in example], None


def _parity(reference, exported, model, example) -> dict[str, Any]:
    F_ref, ok, _ = model.features_.extract(example)
    ref_valid = np.asarray(reference.valid)
    exp_valid = np.asarray(exported.valid)
    if not np.array_equal(ref_valid, exp_valid):
        raise ModelError(
            "the export and the model disagree on which example trajectories can be classified; "
            "refused"
        )
    labels_ref = np.asarray(reference.labels[ref_valid]).astype(str)
    labels_exp = np.asarray([exported.labels[i] for i in np.flatnonzero(exp_valid)]).astype(str)
    if not np.array_equal(labels_ref, labels_exp):
        raise ModelError("the export predicts other labels than the model on the examples")
    s_ref, s_exp = reference.scores[ref_valid], exported.scores[exp_valid]
    diff = float(np.abs(s_ref - s_exp).max(initial=0.0))
    scale = float(np.abs(s_ref).max(initial=0.0))
    if diff > 1e-4 * (1.0 + scale):
        raise ModelError(f"the export's scores differ from the model's by {diff:.3g}; refused")
    return {
        "n_examples": int(ref_valid.shape[0]),
        "n_classified": int(ref_valid.sum()),
        "labels_identical": True,
        "max_score_abs_diff": diff,
    }


# --------------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------------


def _load_source(source: str, tracking_uri: str | None, model_name: str) -> TrajectoryClassifier:
    from aldmp_torch.export.mlflow_model import load_model, resolve_model_uri

    if Path(source).exists():
        return load_model(source)
    return load_model(
        resolve_model_uri(source, tracking_uri=tracking_uri, name=model_name),
        tracking_uri=tracking_uri,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``aldmp-export``."""
    from aldmp_torch.commands import export_parser

    parser = export_parser()
    args = parser.parse_args(argv)
    try:
        model = _load_source(args.model, args.tracking_uri, args.model_name)
        example = None
        if args.example:
            from aldmp_torch.datasets import load_long

            example = load_long(args.example, coords=model.coord_names_, on_error="skip")
        path = export_standalone(
            model,
            args.output,
            example=example,
            archive=args.archive,
            metadata={"source": args.model},
        )
    except ALDMPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    folder = path if path.is_dir() else Path(args.output)
    manifest = json.loads((folder / MANIFEST).read_text())
    parity = manifest.get("parity", {})
    print(f"exported to {path}")
    print(
        f"export verified: {parity.get('n_classified', '?')} example trajectories give the "
        "same labels as the model in this process; pin this export with --expect-sha256 "
        f"{manifest['content_sha256']}"
    )
    return 0
