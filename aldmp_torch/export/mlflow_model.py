"""The MLflow flavour of a :class:`~aldmp_torch.recognition.TrajectoryClassifier`.

The MLflow model is a ``python_function`` model with ``loader_module =
aldmp_torch.export.mlflow_model`` and the model folder of :mod:`aldmp_torch.export.model_file`
as its data: MLflow imports this installed module and calls :func:`_load_pyfunc`; nothing is
cloudpickled. Its input is the long format (:data:`INPUT_DESCRIPTION`), documented by the model
signature; its output one row per trajectory id. Registering a logged model under a name and
aliases is :mod:`aldmp_torch.export.registry` (which builds on this module, never the reverse).

The names of the file format (:func:`save_model`, ...) are re-exported here as before.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from aldmp_torch.errors import ConfigError, ModelError
from aldmp_torch.export.model_file import (  # noqa: F401 - re-exported, the former home
    _DIGEST_KEY,
    INPUT_DESCRIPTION,
    MODEL_DIR,
    MODEL_FILE,
    MODEL_FORMAT,
    MODEL_FORMAT_VERSION,
    TRUSTED_SKOPS_TYPES,
    _find_model_folder,
    _jsonable,
    _load_folder,
    _read_manifest,
    copy_model_folder,
    describe,
    model_tags,
    package_versions,
    pip_requirements,
    save_model,
)
from aldmp_torch.recognition.trajectory_classifier import (
    ID_COLUMN,
    TIME_COLUMN,
    TrajectoryClassifier,
)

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
    "serving_requirements",
    "bundled_code",
    "input_example",
    "pip_requirements",
    "model_tags",
    "log_trajectory_classifier",
    "log_recognition_model",
    "find_logged_model",
    "resolve_model_uri",
    "PyfuncTrajectoryModel",
]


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


#: Packages that importing the bundled ``aldmp_torch`` needs besides :func:`pip_requirements`.
_IMPORT_REQUIREMENTS = ("tqdm", "matplotlib", "pyarrow")


def serving_requirements() -> list[str]:
    """Requirements of a logged model that an index can satisfy.

    ``aldmp_torch`` itself is bundled as code (:func:`bundled_code`), so it is not pinned
    (no index has it); the other pins drop their local version label (``torch==2.13.0+cpu``
    -> ``torch==2.13.0``), which PyPI does not serve.
    """
    from importlib.metadata import PackageNotFoundError, version

    pins = [r for r in pip_requirements() if not r.startswith("aldmp_torch==")]
    for name in _IMPORT_REQUIREMENTS:
        try:
            pins.append(f"{name}=={version(name)}")
        except PackageNotFoundError:
            continue
    return [r.split("+", 1)[0] for r in pins]


def bundled_code(folder: Path) -> Path:
    """A copy of the installed ``aldmp_torch`` package under ``folder`` (no caches), for the
    model's ``code_paths``: the logged model carries the code that reads it."""
    import shutil

    source = Path(__file__).resolve().parents[1]
    dest = folder / "code" / "aldmp_torch"
    shutil.copytree(source, dest, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dest


def input_example(model: TrajectoryClassifier) -> Any:
    """A one-trajectory long-format input (20 samples of a curved path over the model's
    coordinates) that the model predicts: MLflow stores it and checks it at logging."""
    import pandas as pd

    u = np.linspace(0.0, 1.0, 20)
    frame = {"trajectory_id": ["example"] * u.size, "t": u}
    for j, name in enumerate(model.coord_names_):
        frame[str(name)] = (1.0 + j) * u + 0.1 * np.sin(np.pi * (j + 1) * u)
    return pd.DataFrame(frame)


def log_trajectory_classifier(
    model: TrajectoryClassifier,
    name: str = "model",
    *,
    logger: Any = None,
    run_id: str | None = None,
    tracking_uri: str | None = None,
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
    tags : mapping, optional
        Extra tags of the logged model.
    metadata : mapping, optional
        Stored in the model's manifest and its MLmodel file.

    Returns
    -------
    dict
        ``model_id``, ``model_uri`` (``models:/<model id>``), ``run_id``, ``name``. Register
        it with :func:`aldmp_torch.export.registry.register_model` (``info["model_uri"]``).
    """
    from aldmp_torch.tracking import (
        import_mlflow,
        make_client,
        resolve_tracking_uri,
        use_tracking_uri,
    )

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
            with use_tracking_uri(mlflow, uri), warnings.catch_warnings():
                Model.log(
                    None,
                    name=name,
                    flavor=mlflow.pyfunc,
                    model_id=logged.model_id,
                    loader_module=__name__,
                    data_path=str(folder),
                    signature=model_signature(model),
                    input_example=input_example(model),
                    code_paths=[str(bundled_code(Path(tmp)))],
                    pip_requirements=serving_requirements(),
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

    client = make_client(tracking_uri, existing=True)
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
    from aldmp_torch.tracking import import_mlflow, require_store, use_tracking_uri

    mlflow = import_mlflow()
    store = require_store(tracking_uri)  # a reader: never creates an empty store
    quiet = os.environ.get("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR")
    os.environ["MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR"] = "false"
    try:
        # registered versions point at models:/<model id>; MLflow resolves that nested URI on
        # the global store, so the global store is this one for the download
        with use_tracking_uri(mlflow, store):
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
