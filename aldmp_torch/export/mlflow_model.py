"""Save, load and log a :class:`~aldmp_torch.export.TrajectoryClassifier` without pickle.

On disk a model is a folder (``aldmp_model/``) of data only:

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

The MLflow model is a ``python_function`` model with ``loader_module =
aldmp_torch.export.mlflow_model`` and that folder as its data: MLflow imports this installed
module and calls :func:`_load_pyfunc`; nothing is cloudpickled. Its input is the long format
(:data:`INPUT_DESCRIPTION`), documented by the model signature; its output one row per
trajectory id.
"""

from __future__ import annotations

import contextlib
import copy
import json
import os
import shutil
import tempfile
import time
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from aldmp_torch.errors import ConfigError, ModelError
from aldmp_torch.export.model import (
    ID_COLUMN,
    TIME_COLUMN,
    TrajectoryClassifier,
    build_features,
)
from aldmp_torch.export.runtime import manifest_digest, sha256_file

__all__ = [
    "MODEL_FORMAT",
    "MODEL_FORMAT_VERSION",
    "MODEL_DIR",
    "MODEL_FILE",
    "TRUSTED_SKOPS_TYPES",
    "INPUT_DESCRIPTION",
    "save_model",
    "load_model",
    "model_signature",
    "pip_requirements",
    "model_tags",
    "log_trajectory_classifier",
    "log_recognition_model",
    "find_logged_model",
    "resolve_model_uri",
    "PyfuncTrajectoryModel",
]

MODEL_FORMAT = "aldmp_torch-model"
MODEL_FORMAT_VERSION = 1
#: Name of the model folder inside an MLflow model (``data/aldmp_model``).
MODEL_DIR = "aldmp_model"
MODEL_FILE = "aldmp_model.json"
_DIGEST_KEY = "content_sha256"

#: Types beyond skops' defaults that a saved classifier may contain (calibrated SVMs).
TRUSTED_SKOPS_TYPES: tuple[str, ...] = (
    "sklearn.calibration._CalibratedClassifier",
    "sklearn.calibration._SigmoidCalibration",
    "sklearn.calibration._TemperatureScaling",
    "sklearn.isotonic.IsotonicRegression",
    "sklearn.model_selection._split.StratifiedKFold",
)

#: The MLflow model's input, one row per sample (see :func:`model_signature`).
INPUT_DESCRIPTION = (
    "Long format, one row per sample: 'trajectory_id' (string), 't' (double, optional: sample "
    "time, strictly increasing within a trajectory; absent = uniform samples with the feature "
    "step dt), then one double column per coordinate in the model's order (tag "
    "aldmp.input.coord_names). Rows of a trajectory are taken in input order."
)

_TORCH_CLASSES = ("TorchLogisticRegression", "TorchMLPClassifier")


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


def _classes_record(classes: np.ndarray) -> dict[str, Any]:
    return {
        "values": [c.item() if isinstance(c, np.generic) else c for c in classes],
        "dtype": np.asarray(classes).dtype.str,
    }


def _classes_from(record: Mapping[str, Any]) -> np.ndarray:
    return np.asarray(record["values"], dtype=np.dtype(record["dtype"]))


def model_tags(model: TrajectoryClassifier, prefix: str = "aldmp") -> dict[str, str]:
    """MLflow tags describing a model: package version, feature parameters, input."""
    return {
        f"{prefix}.package_version": _version("aldmp_torch") or "unknown",
        f"{prefix}.features.class": model.feature_params_["class"],
        f"{prefix}.features.params": json.dumps(model.feature_params_["params"], sort_keys=True),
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
        arrays = {"mean": np.asarray(clf.mean_), "scale": np.asarray(clf.scale_)}
        for i, (w, b) in enumerate(zip(clf.coefs_, clf.intercepts_, strict=True)):
            arrays[f"coef_{i}"] = np.asarray(w, dtype=np.float64)
            arrays[f"intercept_{i}"] = np.asarray(b, dtype=np.float64)
        np.savez(folder / "classifier.npz", **arrays)
        params = {k: _jsonable(v) for k, v in clf.get_params(deep=False).items()}
        return {
            "type": "torch",
            "class": name,
            "params": params,
            "file": "classifier.npz",
            "n_layers": len(clf.coefs_),
            "n_features_in": int(clf.n_features_in_),
            "classes": _classes_record(clf.classes_),
        }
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


def _decode_classifier(node: Mapping[str, Any], folder: Path, classes: np.ndarray) -> Any:
    kind = node.get("type")
    if kind == "sklearn":
        import skops.io as sio

        path = folder / node["file"]
        untrusted = sio.get_untrusted_types(file=path)
        refused = sorted(set(untrusted) - set(TRUSTED_SKOPS_TYPES))
        if refused:
            raise ModelError(
                f"{path}: the file holds types {refused} that aldmp_torch does not load (only "
                "scikit-learn classifiers are expected); the model was not saved by "
                "aldmp_torch or was tampered with"
            )
        return sio.load(path, trusted=list(untrusted))
    if kind == "torch":
        from aldmp_torch.recognition import classifiers as clf_module

        if node.get("class") not in _TORCH_CLASSES:
            raise ModelError(f"unknown torch classifier {node.get('class')!r} in the model")
        cls = getattr(clf_module, node["class"])
        params = dict(node.get("params") or {})
        if "hidden_layer_sizes" in params and isinstance(params["hidden_layer_sizes"], list):
            params["hidden_layer_sizes"] = tuple(params["hidden_layer_sizes"])
        if str(params.get("device", "cpu")).startswith("cuda"):
            import torch

            if not torch.cuda.is_available():
                params["device"] = "cpu"
        try:
            est = cls(**params)
        except TypeError as exc:
            raise ModelError(
                f"the saved {node['class']} parameters do not fit this version of aldmp_torch "
                f"({exc})"
            ) from None
        with np.load(folder / node["file"], allow_pickle=False) as data:
            n = int(node["n_layers"])
            est.coefs_ = [np.array(data[f"coef_{i}"]) for i in range(n)]
            est.intercepts_ = [np.array(data[f"intercept_{i}"]) for i in range(n)]
            est.mean_ = np.array(data["mean"])
            est.scale_ = np.array(data["scale"])
        est.classes_ = _classes_from(node["classes"])
        est.n_features_in_ = int(node["n_features_in"])
        if node["class"] == "TorchLogisticRegression":
            est.coef_ = est.coefs_[0].T.copy()
            est.intercept_ = est.intercepts_[0].copy()
        return est
    if kind == "calibrated":
        from sklearn.base import clone

        from aldmp_torch.recognition.classifiers import SafeCalibratedClassifierCV

        inner = _decode_classifier(node["inner"], folder, classes)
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

        inner = _decode_classifier(node["inner"], folder, classes)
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
    folder.mkdir(parents=True, exist_ok=True)
    node = _encode_classifier(model.classifier_, folder)
    files = {p.name: sha256_file(p) for p in sorted(folder.iterdir()) if p.is_file()}
    manifest = {
        "format": MODEL_FORMAT,
        "format_version": MODEL_FORMAT_VERSION,
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "package_version": _version("aldmp_torch") or "unknown",
        "versions": package_versions(),
        "features": model.feature_params_,
        "n_features": model.n_features_,
        "input": {
            "n_dims": model.n_dims_,
            "coord_names": list(model.coord_names_),
            "units": model.input_units_,
            "id_column": ID_COLUMN,
            "time_column": TIME_COLUMN,
            "dt": model.features_.dt,
            "description": INPUT_DESCRIPTION,
        },
        "classes": _classes_record(model.classes_),
        "score_kind": model.score_kind_,
        "score_layout": model.score_layout_,
        "classifier": node,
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
        if pyfunc.get("loader_module") != __name__:
            raise ModelError(
                f"{path} is an MLflow model but not an aldmp_torch one (loader_module "
                f"{pyfunc.get('loader_module')!r}); aldmp_torch loads only the models it logged"
            )
        data = path / str(pyfunc.get("data", ""))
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
    for name, expected in (manifest.get("files") or {}).items():
        file = folder / name
        if not file.is_file() or sha256_file(file) != expected:
            raise ModelError(
                f"{file}: missing or modified (sha256 does not match the manifest); the model "
                "folder was tampered with or corrupted"
            )
    return manifest


def load_model(
    source: str | os.PathLike,
    *,
    tracking_uri: str | None = None,
    device: str | None = None,
) -> TrajectoryClassifier:
    """Load a model saved by :func:`save_model` or logged by :func:`log_trajectory_classifier`.

    Parameters
    ----------
    source : str or path-like
        A model folder, a downloaded MLflow model directory, or an MLflow URI
        (``models:/name@alias``, ``models:/name/3``, ``models:/<model id>``,
        ``runs:/<run id>/<name>``) or a bare run id (its model ``"model"``).
    tracking_uri : str, optional
        Tracking / registry store of a URI (default: ``$MLFLOW_TRACKING_URI`` or MLflow's).
    device : str, optional
        Torch device of the feature extraction (default: the saved one, or the CPU when CUDA
        is not available).

    Raises
    ------
    ModelError
        Not an aldmp_torch model, tampered files, a newer format, feature parameters this
        version cannot reproduce, or features that do not fit the classifier.
    """
    path = Path(str(source))
    if path.exists():
        return _load_folder(_find_model_folder(path), device=device)
    uri = resolve_model_uri(str(source), tracking_uri=tracking_uri)
    with tempfile.TemporaryDirectory(prefix="aldmp_model_") as tmp:
        local = _download(uri, tmp, tracking_uri)
        return _load_folder(_find_model_folder(Path(local)), device=device)


def _load_folder(folder: Path, *, device: str | None = None) -> TrajectoryClassifier:
    manifest = _read_manifest(folder)
    spec = manifest["features"]
    if device is None:
        saved = str((spec.get("params") or {}).get("device", "cpu"))
        if saved.startswith("cuda"):
            import torch

            device = saved if torch.cuda.is_available() else "cpu"
    features = build_features(spec, device=device)
    features.n_dims_ = int(manifest["input"]["n_dims"])
    classes = _classes_from(manifest["classes"])
    classifier = _decode_classifier(manifest["classifier"], folder, classes)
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


# --------------------------------------------------------------------------------------------
# MLflow
# --------------------------------------------------------------------------------------------


def model_signature(model: TrajectoryClassifier) -> Any:
    """MLflow signature: long-format input (see :data:`INPUT_DESCRIPTION`), one row a trajectory
    out (``trajectory_id, label, valid, problem, <proba|decision>.<class>...``)."""
    from mlflow.models import ModelSignature
    from mlflow.types import ColSpec, Schema

    inputs = [ColSpec("string", ID_COLUMN), ColSpec("double", TIME_COLUMN, required=False)]
    inputs += [ColSpec("double", str(c)) for c in model.coord_names_]
    kind = np.asarray(model.classes_).dtype.kind
    label_type = {"i": "long", "u": "long", "f": "double", "b": "boolean"}.get(kind, "string")
    outputs = [
        ColSpec("string", ID_COLUMN),
        ColSpec(label_type, "label", required=False),
        ColSpec("boolean", "valid"),
        ColSpec("string", "problem"),
    ]
    outputs += [ColSpec("double", f"{model.score_kind_}.{c}") for c in model.classes_]
    return ModelSignature(inputs=Schema(inputs), outputs=Schema(outputs))


@contextlib.contextmanager
def _tracking(mlflow: Any, uri: str) -> Iterator[None]:
    """Point MLflow's fluent API at ``uri`` for the block.

    The previous URI and ``$MLFLOW_TRACKING_URI`` (which ``mlflow.set_tracking_uri`` also
    changes) are restored afterwards.
    """
    env = os.environ.get("MLFLOW_TRACKING_URI")
    previous = mlflow.get_tracking_uri() if mlflow.is_tracking_uri_set() else None
    mlflow.set_tracking_uri(uri)
    try:
        yield
    finally:
        mlflow.set_tracking_uri(previous)  # None: back to "not set"
        if env is None:
            os.environ.pop("MLFLOW_TRACKING_URI", None)
        else:
            os.environ["MLFLOW_TRACKING_URI"] = env


def log_trajectory_classifier(
    model: TrajectoryClassifier,
    name: str = "model",
    *,
    logger: Any = None,
    run_id: str | None = None,
    tracking_uri: str | None = None,
    registered_model_name: str | None = None,
    alias: str | None = None,
    tags: Mapping[str, str] | None = None,
    metadata: Mapping[str, Any] | None = None,
) -> dict[str, str]:
    """Log a fitted model to an MLflow run as a pickle-free ``python_function`` model.

    Parameters
    ----------
    model : TrajectoryClassifier
    name : str
        Name of the logged model within the run (``runs:/<run id>/<name>``).
    logger : MlflowRunLogger, optional
        The run to log to (``logger.run_id`` on ``logger.tracking_uri``); or give ``run_id``.
    run_id, tracking_uri : str, optional
    registered_model_name : str, optional
        Also register the model under this name (a new version)...
    alias : str, optional
        ...and point this alias (e.g. ``"champion"``) at the new version.
    tags : mapping, optional
        Extra tags of the logged model.
    metadata : mapping, optional
        Stored in the model's manifest and its MLmodel file.

    Returns
    -------
    dict
        ``model_id``, ``model_uri`` (``models:/<model id>``), ``run_id``, ``name`` and, when
        registered, ``registered_model``, ``version``.
    """
    from aldmp_torch.tracking import import_mlflow, make_client, resolve_tracking_uri

    mlflow = import_mlflow()
    from mlflow.entities import LoggedModelOutput
    from mlflow.models import Model

    if logger is not None:
        run_id = logger.run_id
        tracking_uri = tracking_uri or logger.tracking_uri
    if not run_id:
        raise ConfigError("log_trajectory_classifier needs the run: pass logger= or run_id=")
    uri = resolve_tracking_uri(tracking_uri)
    client = make_client(uri)
    run = client.get_run(run_id)
    all_tags = {**model_tags(model), **{str(k): str(v) for k, v in (tags or {}).items()}}
    logged = client.create_logged_model(
        run.info.experiment_id,
        name=name,
        source_run_id=run_id,
        tags=all_tags,
        model_type="aldmp_torch.TrajectoryClassifier",
    )
    try:
        with tempfile.TemporaryDirectory(prefix="aldmp_log_") as tmp:
            folder = save_model(model, Path(tmp) / MODEL_DIR, metadata=metadata)
            with _tracking(mlflow, uri), warnings.catch_warnings():
                # the signature documents the input; an example would cost a test prediction
                warnings.filterwarnings("ignore", message=".*input example was not provided")
                Model.log(
                    None,
                    name=name,
                    flavor=mlflow.pyfunc,
                    model_id=logged.model_id,
                    loader_module=__name__,
                    data_path=str(folder),
                    signature=model_signature(model),
                    pip_requirements=pip_requirements(),
                    metadata={
                        "aldmp_torch": {
                            "input": INPUT_DESCRIPTION,
                            **_jsonable(dict(metadata or {})),
                        }
                    },
                )
    except BaseException:
        client.finalize_logged_model(logged.model_id, "FAILED")
        raise
    client.finalize_logged_model(logged.model_id, "READY")
    client.log_outputs(run_id, [LoggedModelOutput(logged.model_id, step=0)])
    client.set_tag(run_id, f"aldmp.model.{name}", f"models:/{logged.model_id}")
    client.set_tag(run_id, "aldmp.package_version", all_tags["aldmp.package_version"])
    info = {
        "model_id": logged.model_id,
        "model_uri": f"models:/{logged.model_id}",
        "run_id": run_id,
        "name": name,
    }
    if registered_model_name:
        from aldmp_torch.export.registry import register_model

        version = register_model(
            info["model_uri"], registered_model_name, alias=alias, tracking_uri=uri
        )
        info.update(registered_model=registered_model_name, version=str(version["version"]))
    return info


def log_recognition_model(
    logger: Any,
    name: str,
    features: Any,
    classifier: Any,
    trajectories: Any,
    *,
    tags: Mapping[str, str] | None = None,
    metadata: Mapping[str, Any] | None = None,
) -> dict[str, str] | None:
    """Log a classifier trained on precomputed features as a raw-trajectory MLflow model.

    The hook of the recognition experiment: it has the feature matrix of every trajectory
    already, fits the classifier on it and calls this with the (unfitted or fitted) feature
    transformer; nothing is recomputed.

    Parameters
    ----------
    logger : RunLogger
        The run's logger; a logger that is not an MLflow run (no ``run_id``, e.g.
        :class:`~aldmp_torch.runlog.NullLogger`) logs nothing and None is returned.
    name : str
        Name of the logged model in the run, e.g. ``"aldmp-linear_svm"``.
    features : feature transformer
        The transformer (spec built) whose features ``classifier`` was fitted on.
    classifier : fitted classifier
    trajectories : TrajectorySet
        The training trajectories (for the dimension, coordinate names and units).
    tags, metadata : optional
        Extra tags of the logged model; JSON metadata stored with it.

    Returns
    -------
    dict or None
        As :func:`log_trajectory_classifier`.
    """
    if getattr(logger, "run_id", None) is None:
        return None
    units = (getattr(trajectories, "metadata", None) or {}).get("units")
    model = TrajectoryClassifier.from_fitted(
        features,
        classifier,
        n_dims=int(trajectories.dim),
        coord_names=list(trajectories.coord_names),
        units=units,
    )
    return log_trajectory_classifier(model, name, logger=logger, tags=tags, metadata=metadata)


def find_logged_model(run_id: str, name: str = "model", *, tracking_uri: str | None = None) -> str:
    """``models:/<model id>`` of the model ``name`` logged by a run.

    Raises
    ------
    ModelError
        When the run logged no model of that name (the message lists the ones it has).
    """
    from aldmp_torch.tracking import make_client

    client = make_client(tracking_uri)
    try:
        run = client.get_run(run_id)
    except Exception as exc:  # noqa: BLE001 - MlflowException for unknown ids
        raise ModelError(f"no run {run_id!r} in {client.tracking_uri} ({exc})") from None
    found = client.search_logged_models(
        experiment_ids=[run.info.experiment_id],
        filter_string=f"source_run_id = '{run_id}'",
    )
    models = [m for m in found if m.status is None or str(m.status).endswith("READY")]
    by_name = [m for m in models if m.name == name]
    if not by_name:
        names = sorted({m.name for m in models})
        raise ModelError(
            f"run {run_id} logged no model named {name!r} (it has {names or 'none'}); was "
            "model_logging enabled?"
        )
    latest = max(by_name, key=lambda m: m.creation_timestamp or 0)
    return f"models:/{latest.model_id}"


def resolve_model_uri(source: str, *, tracking_uri: str | None = None, name: str = "model") -> str:
    """An MLflow URI for ``source``: URIs pass through; a bare run id becomes its model's URI;
    ``runs:/<run id>/<name>`` becomes ``models:/<model id>`` of that logged model."""
    source = str(source).strip()
    if source.startswith("runs:/"):
        rest = source[len("runs:/") :].strip("/")
        run_id, _, model_name = rest.partition("/")
        return find_logged_model(run_id, model_name or name, tracking_uri=tracking_uri)
    if "://" in source or source.startswith("models:/"):
        return source
    if source and all(c in "0123456789abcdef" for c in source.lower()) and len(source) >= 16:
        return find_logged_model(source, name, tracking_uri=tracking_uri)
    raise ModelError(
        f"{source!r} is neither a model folder, an MLflow URI (models:/name@alias, "
        "runs:/<run id>/model) nor a run id"
    )


def _download(uri: str, dst: str, tracking_uri: str | None) -> str:
    from aldmp_torch.tracking import import_mlflow, resolve_tracking_uri

    mlflow = import_mlflow()
    store = resolve_tracking_uri(tracking_uri)
    quiet = os.environ.get("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR")
    os.environ["MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR"] = "false"
    try:
        # registered versions point at models:/<model id>; MLflow resolves that nested URI on
        # the global store, so the global store is this one for the download
        with _tracking(mlflow, store):
            return mlflow.artifacts.download_artifacts(
                artifact_uri=uri, dst_path=dst, tracking_uri=store, registry_uri=store
            )
    except Exception as exc:  # noqa: BLE001 - MlflowException / OSError variants
        raise ModelError(f"cannot load {uri} from {store}: {exc}") from None
    finally:
        if quiet is None:
            os.environ.pop("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", None)
        else:
            os.environ["MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR"] = quiet


class PyfuncTrajectoryModel:
    """What ``mlflow.pyfunc.load_model`` returns the ``predict`` of: long DataFrame in, one row
    per trajectory out (``trajectory_id, label, valid, problem, <kind>.<class>...``)."""

    def __init__(self, model: TrajectoryClassifier):
        self.model = model

    def predict(self, model_input: Any, params: Mapping[str, Any] | None = None) -> Any:
        import pandas as pd

        frame = model_input if isinstance(model_input, pd.DataFrame) else pd.DataFrame(model_input)
        return self.model.predict_trajectories(frame).to_frame()


def _load_pyfunc(data_path: str, model_config: Any = None) -> PyfuncTrajectoryModel:
    """MLflow's ``loader_module`` hook: build the model from the data folder (no unpickling)."""
    return PyfuncTrajectoryModel(_load_folder(_find_model_folder(Path(data_path))))


def copy_model_folder(source: str | os.PathLike, dest: str | os.PathLike) -> Path:
    """Copy a saved model folder after checking it (e.g. out of a downloaded MLflow model)."""
    folder = _find_model_folder(Path(source))
    _read_manifest(folder)
    return Path(shutil.copytree(folder, dest))


def describe(model: TrajectoryClassifier) -> dict[str, Any]:
    """Short JSON-serializable description (for CLIs)."""
    return {
        "features": model.feature_params_,
        "n_features": model.n_features_,
        "n_dims": model.n_dims_,
        "coord_names": list(model.coord_names_),
        "classes": _classes_record(model.classes_)["values"],
        "score_kind": model.score_kind_,
    }
