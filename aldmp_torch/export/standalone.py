r"""``aldmp-export``: a folder that classifies trajectories with numpy + onnxruntime only.

The export holds the feature extractor as an ONNX graph, the classifier as a second ONNX graph
(skl2onnx for the SVM pipelines, the torch ONNX exporter for the torch classifiers), a JSON
manifest (classes, feature parameters, input dimension / coordinate names / units, package
versions, sha256 of every file and of its own content) and the runtime
:mod:`aldmp_torch.export.runtime`, copied as ``aldmp_runtime.py``.

Modules
-------
- :mod:`aldmp_torch.export.onnx_features`: the feature graph
  (:class:`~aldmp_torch.features.graph.FeatureGraph`: the transformer's traceable fit of
  :mod:`aldmp_torch.primitives.traceable` plus its own normalisation) as ONNX;
- :mod:`aldmp_torch.export.onnx_classifier`: the classifier as ONNX, its score layout found by
  comparison with the in-process classifier;
- this module: the export folder (manifest, parity check on example trajectories, archive) and
  the ``aldmp-export`` command line; it re-exports the names that lived here before.

The exported features match the library's within float round-off (tested, and checked again on
every export: the manifest's ``parity``).
"""

from __future__ import annotations

import json
import logging
import shutil
import sys
import time
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from aldmp_torch.errors import ALDMPError, ConfigError, ModelError
from aldmp_torch.export.onnx_classifier import export_classifier_onnx
from aldmp_torch.export.onnx_features import OPSET, export_features_onnx
from aldmp_torch.export.runtime import (
    FORMAT,
    FORMAT_VERSION,
    MANIFEST,
    manifest_digest,
    sha256_file,
)
from aldmp_torch.features.graph import FeatureGraph
from aldmp_torch.primitives.traceable import (
    SCAN_STEPS,
    spd_solve,
    spline_tangents_scan,
    tridiagonal_solve,
)
from aldmp_torch.problems import status_table
from aldmp_torch.recognition.trajectory_classifier import TrajectoryClassifier

log = logging.getLogger(__name__)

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

#: Status codes of the feature graph and what they mean (0: features computed), from the one
#: problem table (:mod:`aldmp_torch.problems`) with the export's constants filled in.
STATUS_CODES: dict[int, str] = status_table(min_samples=3)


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
        "onnxscript",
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

    if getattr(model, "recognizer_", None) is not None:
        from aldmp_torch.recognition.recognizer_model import recognizer_name

        name = recognizer_name(model.recognizer_)
        raise ModelError(
            f"{name} is a recognizer on raw trajectories, and "
            "aldmp-export has no ONNX graph for it (it exports feature transformers + feature "
            "classifiers; the arc-length resampling, MiniRocket, DTW 1-NN, the 1-D CNN and view "
            "ensembles are not written as ONNX graphs): classify with the saved or logged model "
            "itself, aldmp-predict --model <the same source>"
        )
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
        log.info("loading the model %s ...", args.model)
        model = _load_source(args.model, args.tracking_uri, args.model_name)
        log.info("exporting: ONNX graphs of the features and the classifier, parity check ...")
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
