"""The saved-model format of a :class:`~aldmp_torch.recognition.TrajectoryClassifier`: data
only, no pickle, no MLflow.

On disk a model is a folder (``aldmp_model/``):

``aldmp_model.json``
    Format version, package version, the feature transformer's class and every parameter, the
    input description (dimension, coordinate names, units), the classes, how the classifier is
    stored, sha256 checksums of the other files and of its own content.
``classifier.skops``
    scikit-learn classifiers (SVM pipelines, calibrated SVMs) in skops format. Loading accepts
    only skops' default trusted types plus a fixed list of scikit-learn calibration helpers
    (:data:`TRUSTED_SKOPS_TYPES`); anything else in the file is refused with a
    :class:`~aldmp_torch.errors.ModelError`, so loading an untrusted file never builds
    arbitrary objects or runs code from it.
``classifier.npz``
    The torch classifiers' state (weights, biases, standardisation) as plain arrays, read with
    ``allow_pickle=False``; their hyperparameters are in the JSON.
``recognizer.npz``
    Instead of the three above, for a recognizer on raw trajectories
    (:class:`~aldmp_torch.recognition.recognizer_model.RecognizerModel`: the recommended
    ensemble, arc-length views in front of MiniRocket, DTW 1-NN or the 1-D CNN): the arrays of
    its components (MiniRocket kernels and ridge head, DTW training series, CNN weights, ...),
    read with ``allow_pickle=False``; the JSON holds the component tree (``"recognizer"``, one
    node a component, written and read by :mod:`aldmp_torch.export.components`). Such a model
    has format version 2 (older versions of the package refuse it with "newer format").

The MLflow flavour (:mod:`aldmp_torch.export.mlflow_model`) stores this folder as the data of a
``python_function`` model.
"""

from __future__ import annotations

import copy
import io
import json
import os
import shutil
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from aldmp_torch.errors import ConfigError, ModelError
from aldmp_torch.export.components import (
    TORCH_CLASSIFIERS,
    TRUSTED_SKOPS_TYPES,
    Reader,
    Writer,
    decode_component,
    encode_component,
    load_arrays,
    save_arrays,
    torch_classifier_from,
    torch_classifier_state,
)
from aldmp_torch.export.components import classes_from as _classes_from
from aldmp_torch.export.components import classes_record as _classes_record
from aldmp_torch.export.runtime import manifest_digest, read_listed_file, sha256_file
from aldmp_torch.recognition.trajectory_classifier import (
    ID_COLUMN,
    TIME_COLUMN,
    TrajectoryClassifier,
    build_features,
)

__all__ = [
    "MODEL_FORMAT",
    "MODEL_FORMAT_VERSION",
    "MODEL_DIR",
    "MODEL_FILE",
    "INPUT_DESCRIPTION",
    "MLFLOW_LOADER_MODULE",
    "TRUSTED_SKOPS_TYPES",
    "save_model",
    "load_model_folder",
    "find_model_folder",
    "read_model_manifest",
    "copy_model_folder",
    "describe",
    "package_versions",
    "pip_requirements",
    "model_tags",
]

MODEL_FORMAT = "aldmp_torch-model"
#: The newest format this version reads (1: feature transformer + classifier; 2: adds
#: recognizers on raw trajectories). A model is written with the lowest version that holds it.
MODEL_FORMAT_VERSION = 2
_FEATURE_MODEL_VERSION = 1
_RECOGNIZER_FILE = "recognizer.npz"
#: Name of the model folder inside an MLflow model (``data/aldmp_model``).
MODEL_DIR = "aldmp_model"
MODEL_FILE = "aldmp_model.json"
_DIGEST_KEY = "content_sha256"


_TORCH_CLASSES = TORCH_CLASSIFIERS


#: The MLflow model's input, one row per sample (see :func:`model_signature`).
INPUT_DESCRIPTION = (
    "Long format, one row per sample: 'trajectory_id' (string), 't' (double, optional: sample "
    "time, strictly increasing within a trajectory; absent = uniform samples with the feature "
    "step dt), then one double column per coordinate in the model's order (tag "
    "aldmp.input.coord_names). Rows of a trajectory are taken in input order."
)

#: The ``loader_module`` of the MLflow models that hold an aldmp_torch model folder.
MLFLOW_LOADER_MODULE = "aldmp_torch.export.mlflow_model"

# --------------------------------------------------------------------------------------------
# versions and descriptions
# --------------------------------------------------------------------------------------------


def _version(name: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return None


def package_versions() -> dict[str, str]:
    """Versions of the packages a saved model depends on (those that are installed)."""
    names = ("aldmp_torch", "torch", "numpy", "scipy", "scikit-learn", "skops", "pandas")
    return {n: v for n in names if (v := _version(n)) is not None}


def pip_requirements() -> list[str]:
    """Pinned requirements of the MLflow model (passed explicitly: no inference)."""
    return [f"{n}=={v}" for n, v in package_versions().items()]


def _is_recognizer(model: Any) -> bool:
    """A raw-trajectory recognizer (RecognizerModel) rather than features + classifier."""
    return getattr(model, "recognizer_", None) is not None


def model_tags(model: TrajectoryClassifier, prefix: str = "aldmp") -> dict[str, str]:
    """MLflow tags describing a model: package version, feature parameters (or the
    recognizer's class for a recognizer on raw trajectories), input."""
    if _is_recognizer(model):
        from aldmp_torch.recognition.recognizer_model import recognizer_name

        what = {f"{prefix}.recognizer": recognizer_name(model.recognizer_)}
    else:
        what = {
            f"{prefix}.features.class": model.feature_params_["class"],
            f"{prefix}.features.params": json.dumps(
                model.feature_params_["params"], sort_keys=True
            ),
        }
    return {
        f"{prefix}.package_version": _version("aldmp_torch") or "unknown",
        **what,
        f"{prefix}.input.n_dims": str(model.n_dims_),
        f"{prefix}.input.coord_names": json.dumps(model.coord_names_),
        f"{prefix}.input.units": json.dumps(model.input_units_),
        f"{prefix}.classes": json.dumps(_classes_record(model.classes_)["values"]),
        f"{prefix}.score_kind": model.score_kind_,
    }


# --------------------------------------------------------------------------------------------
# classifier encoding (no pickle)
# --------------------------------------------------------------------------------------------


def _strip_grid_search(est: Any) -> Any:
    """Replace SafeGridSearchCV wrappers by their refitted best estimator (same predictions)."""
    from sklearn.calibration import CalibratedClassifierCV

    from aldmp_torch.recognition.classifiers import SafeGridSearchCV

    if isinstance(est, SafeGridSearchCV):
        return _strip_grid_search(est.estimator_)
    if isinstance(est, CalibratedClassifierCV):
        est = copy.deepcopy(est)
        template = est.estimator
        while isinstance(template, SafeGridSearchCV):
            template = template.estimator
        est.estimator = template
        for calibrated in est.calibrated_classifiers_:
            calibrated.estimator = _strip_grid_search(calibrated.estimator)
    return est


def _encode_classifier(clf: Any, folder: Path) -> dict[str, Any]:
    from aldmp_torch.recognition.classifiers import (
        SafeCalibratedClassifierCV,
        SafeGridSearchCV,
    )

    if isinstance(clf, SafeGridSearchCV):
        node = _encode_classifier(clf.estimator_, folder)
        node["grid_search"] = {
            "best_params": {k: _jsonable(v) for k, v in clf.best_params_.items()}
        }
        return node
    if isinstance(clf, SafeCalibratedClassifierCV):
        if clf.calibrated_:
            # predictions come from the full-data model inside (calibration adds scores only)
            return {"type": "calibrated", "inner": _encode_classifier(clf.estimator_, folder)}
        return {"type": "softmax_fallback", "inner": _encode_classifier(clf.estimator_, folder)}
    name = type(clf).__name__
    if name in _TORCH_CLASSES and type(clf).__module__.startswith("aldmp_torch."):
        node, arrays = torch_classifier_state(clf)
        np.savez(folder / "classifier.npz", **arrays)
        return {"type": "torch", **node, "file": "classifier.npz"}
    import skops.io as sio

    est = _strip_grid_search(clf)
    sio.dump(est, folder / "classifier.skops")
    untrusted = set(sio.get_untrusted_types(file=folder / "classifier.skops"))
    extra = sorted(untrusted - set(TRUSTED_SKOPS_TYPES))
    if extra:
        raise ConfigError(
            f"the classifier {type(clf).__name__} contains types {extra} that a saved model "
            "may not hold (only scikit-learn SVM pipelines, calibrated classifiers and the "
            "torch classifiers of aldmp_torch.recognition are supported)"
        )
    return {"type": "sklearn", "file": "classifier.skops"}


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if value is None or isinstance(value, str | int | float | bool):
        return value
    return str(value)


def _decode_classifier(
    node: Mapping[str, Any], folder: Path, classes: np.ndarray, files: Mapping[str, str]
) -> Any:
    """The classifier of a manifest node; ``files`` is the manifest's name -> sha256 listing,
    through which every file is read (:func:`~aldmp_torch.export.runtime.read_listed_file`)."""
    kind = node.get("type")
    if kind == "sklearn":
        import skops.io as sio

        path = folder / str(node.get("file"))
        data = read_listed_file(folder, dict(files), node.get("file"), what="classifier file")
        untrusted = sio.get_untrusted_types(data=data)
        refused = sorted(set(untrusted) - set(TRUSTED_SKOPS_TYPES))
        if refused:
            raise ModelError(
                f"{path}: the file holds types {refused} that aldmp_torch does not load (only "
                "scikit-learn classifiers are expected); the model was not saved by "
                "aldmp_torch or was tampered with"
            )
        return sio.loads(data, trusted=list(untrusted))
    if kind == "torch":
        if node.get("class") not in _TORCH_CLASSES:
            raise ModelError(f"unknown torch classifier {node.get('class')!r} in the model")
        raw = read_listed_file(folder, dict(files), node.get("file"), what="classifier file")
        with np.load(io.BytesIO(raw), allow_pickle=False) as data:
            arrays = {k: np.array(data[k]) for k in data.files}

        def array(key: str) -> np.ndarray:
            if key not in arrays:
                raise ModelError(f"the classifier file lacks {key!r}; the model is damaged")
            return arrays[key]

        return torch_classifier_from(node, array)
    if kind == "calibrated":
        from sklearn.base import clone

        from aldmp_torch.recognition.classifiers import SafeCalibratedClassifierCV

        inner = _decode_classifier(node["inner"], folder, classes, files)
        wrapper = SafeCalibratedClassifierCV(clone(inner.estimator))
        wrapper.estimator_ = inner
        wrapper.full_estimator_ = inner.calibrated_classifiers_[0].estimator
        wrapper.calibrated_ = True
        wrapper.n_splits_ = 0
        wrapper.classes_ = np.asarray(inner.classes_)
        return wrapper
    if kind == "softmax_fallback":
        from sklearn.base import clone

        from aldmp_torch.recognition.classifiers import SafeCalibratedClassifierCV

        inner = _decode_classifier(node["inner"], folder, classes, files)
        wrapper = SafeCalibratedClassifierCV(clone(inner))
        wrapper.estimator_ = inner
        wrapper.calibrated_ = False
        wrapper.n_splits_ = 0
        wrapper.classes_ = np.asarray(inner.classes_)
        return wrapper
    raise ModelError(f"unknown classifier storage {kind!r} in the model")


# --------------------------------------------------------------------------------------------
# save / load a model folder
# --------------------------------------------------------------------------------------------


def save_model(
    model: TrajectoryClassifier,
    path: str | os.PathLike,
    *,
    metadata: Mapping[str, Any] | None = None,
) -> Path:
    """Write a fitted model to the folder ``path`` (created; must not exist or be empty).

    Parameters
    ----------
    model : TrajectoryClassifier
        Fitted.
    path : path-like
    metadata : mapping, optional
        Free JSON-serializable information stored in the manifest (e.g. the run's data set).

    Returns
    -------
    Path
        The folder.
    """
    from sklearn.utils.validation import check_is_fitted

    check_is_fitted(model, "classifier_")
    folder = Path(path)
    if folder.exists() and any(folder.iterdir()):
        raise ConfigError(f"{folder} exists and is not empty; choose a new folder")
    recognizer = _is_recognizer(model)
    if recognizer:
        writer = Writer()
        node = encode_component(model.recognizer_, writer)  # ConfigError before any file
    folder.mkdir(parents=True, exist_ok=True)
    if recognizer:
        (folder / _RECOGNIZER_FILE).write_bytes(save_arrays(writer.arrays))
        content: dict[str, Any] = {"recognizer": node, "recognizer_file": _RECOGNIZER_FILE}
    else:
        node = _encode_classifier(model.classifier_, folder)
        content = {
            "features": model.feature_params_,
            "n_features": model.n_features_,
            "classifier": node,
        }
    files = {p.name: sha256_file(p) for p in sorted(folder.iterdir()) if p.is_file()}
    manifest = {
        "format": MODEL_FORMAT,
        "format_version": MODEL_FORMAT_VERSION if recognizer else _FEATURE_MODEL_VERSION,
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "package_version": _version("aldmp_torch") or "unknown",
        "versions": package_versions(),
        **content,
        "input": {
            "n_dims": model.n_dims_,
            "coord_names": list(model.coord_names_),
            "units": model.input_units_,
            "id_column": ID_COLUMN,
            "time_column": TIME_COLUMN,
            "dt": None if recognizer else model.features_.dt,
            "description": INPUT_DESCRIPTION,
        },
        "classes": _classes_record(model.classes_),
        "score_kind": model.score_kind_,
        "score_layout": model.score_layout_,
        "metadata": _jsonable(dict(metadata or {})),
        "files": files,
    }
    manifest[_DIGEST_KEY] = manifest_digest(manifest)
    (folder / MODEL_FILE).write_text(json.dumps(manifest, indent=1, sort_keys=True))
    return folder


def _find_model_folder(path: Path) -> Path:
    """The aldmp_model folder of a model folder or of an MLflow model directory."""
    if (path / MODEL_FILE).is_file():
        return path
    mlmodel = path / "MLmodel"
    if mlmodel.is_file():
        import yaml

        conf = yaml.safe_load(mlmodel.read_text()) or {}
        pyfunc = (conf.get("flavors") or {}).get("python_function") or {}
        if pyfunc.get("loader_module") != MLFLOW_LOADER_MODULE:
            raise ModelError(
                f"{path} is an MLflow model but not an aldmp_torch one (loader_module "
                f"{pyfunc.get('loader_module')!r}); aldmp_torch loads only the models it logged"
            )
        data = path / str(pyfunc.get("data", ""))
        if path.resolve() not in (data / MODEL_FILE).resolve().parents:
            raise ModelError(
                f"{mlmodel}: its data folder {pyfunc.get('data')!r} is not inside the MLflow "
                "model; the model was tampered with"
            )
        if (data / MODEL_FILE).is_file():
            return data
    raise ModelError(
        f"{path} holds no aldmp_torch model ({MODEL_FILE} or an MLflow model logged by "
        "log_trajectory_classifier)"
    )


def _read_manifest(folder: Path) -> dict[str, Any]:
    path = folder / MODEL_FILE
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ModelError(f"{path}: cannot read the model manifest ({exc})") from None
    if manifest.get("format") != MODEL_FORMAT:
        raise ModelError(f"{path}: not an aldmp_torch model (format != {MODEL_FORMAT!r})")
    if int(manifest.get("format_version", 0)) > MODEL_FORMAT_VERSION:
        raise ModelError(
            f"{path}: model format {manifest.get('format_version')} is newer than this "
            f"aldmp_torch reads ({MODEL_FORMAT_VERSION}); upgrade aldmp_torch to "
            f"{manifest.get('package_version')}"
        )
    if manifest.get(_DIGEST_KEY) != manifest_digest(manifest):
        raise ModelError(
            f"{path}: the manifest was modified after the model was saved (content checksum "
            "mismatch); use the model as saved"
        )
    files = manifest.get("files")
    if not isinstance(files, dict):
        raise ModelError(f"{path}: the manifest lists no files; the model folder is damaged")
    for name, expected in files.items():
        file = folder / str(name)
        inside = not Path(str(name)).is_absolute() and ".." not in Path(str(name)).parts
        if inside and (not file.is_file() or sha256_file(file) != expected):
            raise ModelError(
                f"{file}: missing or modified (sha256 does not match the manifest); the model "
                "folder was tampered with or corrupted"
            )
        read_listed_file(folder, files, name)  # also refuses names outside the folder
    return manifest


def _load_recognizer(folder: Path, manifest: Mapping[str, Any]) -> TrajectoryClassifier:
    from aldmp_torch.recognition.recognizer_model import RecognizerModel

    data = read_listed_file(
        folder, manifest["files"], manifest.get("recognizer_file"), what="recognizer file"
    )
    recognizer = decode_component(manifest["recognizer"], Reader(load_arrays(data)))
    model = RecognizerModel.from_fitted(
        recognizer,
        n_dims=int(manifest["input"]["n_dims"]),
        coord_names=manifest["input"]["coord_names"],
        units=manifest["input"].get("units"),
    )
    classes = _classes_from(manifest["classes"])
    if not np.array_equal(np.asarray(model.classes_).astype(str), classes.astype(str)):
        raise ModelError(f"{folder}: the recognizer's classes differ from the manifest's")
    if model.score_kind_ != manifest.get("score_kind"):
        raise ModelError(f"{folder}: the recognizer's scores differ from the manifest's")
    model.manifest_ = dict(manifest)
    return model


def _load_folder(folder: Path, *, device: str | None = None) -> TrajectoryClassifier:
    manifest = _read_manifest(folder)
    if "recognizer" in manifest:
        return _load_recognizer(folder, manifest)
    spec = manifest["features"]
    if device is None:
        saved = str((spec.get("params") or {}).get("device", "cpu"))
        if saved.startswith("cuda"):
            import torch

            device = saved if torch.cuda.is_available() else "cpu"
    features = build_features(spec, device=device)
    features.n_dims_ = int(manifest["input"]["n_dims"])
    classes = _classes_from(manifest["classes"])
    classifier = _decode_classifier(manifest["classifier"], folder, classes, manifest["files"])
    model = TrajectoryClassifier.from_fitted(
        features,
        classifier,
        coord_names=manifest["input"]["coord_names"],
        units=manifest["input"].get("units"),
    )
    if model.n_features_ != int(manifest["n_features"]):
        raise ModelError(
            f"{folder}: the saved {spec['class']} parameters give {model.n_features_} features "
            f"in this version of aldmp_torch, the model was trained on {manifest['n_features']}"
        )
    if not np.array_equal(np.asarray(model.classes_).astype(str), classes.astype(str)):
        raise ModelError(f"{folder}: the classifier's classes differ from the manifest's")
    model.manifest_ = manifest
    return model


def copy_model_folder(source: str | os.PathLike, dest: str | os.PathLike) -> Path:
    """Copy a saved model folder after checking it (e.g. out of a downloaded MLflow model)."""
    folder = _find_model_folder(Path(source))
    _read_manifest(folder)
    return Path(shutil.copytree(folder, dest))


def describe(model: TrajectoryClassifier) -> dict[str, Any]:
    """Short JSON-serializable description (for CLIs)."""
    from aldmp_torch.recognition.recognizer_model import recognizer_name

    what: dict[str, Any] = (
        {"recognizer": recognizer_name(model.recognizer_)}
        if _is_recognizer(model)
        else {"features": model.feature_params_, "n_features": model.n_features_}
    )
    return {
        **what,
        "n_dims": model.n_dims_,
        "coord_names": list(model.coord_names_),
        "classes": _classes_record(model.classes_)["values"],
        "score_kind": model.score_kind_,
    }


def find_model_folder(path: str | os.PathLike) -> Path:
    """The ``aldmp_model`` folder of a model folder or of a downloaded MLflow model directory."""
    return _find_model_folder(Path(path))


def read_model_manifest(folder: str | os.PathLike) -> dict[str, Any]:
    """The checked manifest of a model folder (:class:`ModelError` when anything is off)."""
    return _read_manifest(Path(folder))


def load_model_folder(
    path: str | os.PathLike, *, device: str | None = None
) -> TrajectoryClassifier:
    """Load a model folder written by :func:`save_model` (or an MLflow model directory)."""
    return _load_folder(_find_model_folder(Path(path)), device=device)
