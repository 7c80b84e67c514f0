"""MLflow tracking: the :class:`~aldmp_torch.runlog.RunLogger` protocol on an MLflow store.

This module holds what touches MLflow runs and the store; the MLflow flavour of a model
(:mod:`aldmp_torch.export.mlflow_model`), the model registry (:mod:`aldmp_torch.export.registry`)
and :mod:`aldmp_torch.cli` are the only other modules importing MLflow, all lazily (``import
mlflow`` costs seconds). This module does not import them: an experiment's models reach MLflow
through :meth:`MlflowRunLogger.log_model`, whose ``model_logger`` the CLI passes in. Conventions:

- The tracking URI comes from the ``tracking`` config group (``configs/tracking/*.yaml``), whose
  default falls back to ``$MLFLOW_TRACKING_URI`` and then to MLflow 3's embedded default, a SQLite
  store ``sqlite:///mlflow.db`` with local artifacts beside it. The deprecated file store
  (``./mlruns`` or any plain path / ``file:`` URI as *backend*) is refused.
- Telemetry is off unless the configuration asks for it (``MLFLOW_DISABLE_TELEMETRY=true`` is set
  before MLflow is imported).
- One Hydra job is one MLflow run. A Hydra multirun gets a *parent* run from
  :class:`MlflowMultirunCallback`; its id and the sweep id are handed to the jobs explicitly,
  through the environment (:data:`PARENT_RUN_ENV`, :data:`SWEEP_ID_ENV`) and through a file
  :data:`PARENT_RUN_FILE` in the sweep directory, because jobs may run in other processes.
- Tags: :data:`TAG_EXPERIMENT` (the experiment's name), :data:`TAG_SWEEP` (the sweep id),
  :data:`TAG_ROLE` (``"parent"`` / ``"job"``) and :data:`TAG_TASK`.

Reading runs back (for :mod:`aldmp_torch.reporting`) goes through :func:`load_runs`, which returns
plain pandas DataFrames.
"""

from __future__ import annotations

import atexit
import json
import logging
import math
import os
import re
import subprocess
import tempfile
import time
import uuid
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback

from aldmp_torch.errors import ConfigError

__all__ = [
    "PARENT_RUN_ENV",
    "SWEEP_ID_ENV",
    "PARENT_RUN_FILE",
    "PARENT_KEY",
    "SWEEP_KEY",
    "URI_KEY",
    "check_sweep_store",
    "TAG_EXPERIMENT",
    "TAG_SWEEP",
    "TAG_ROLE",
    "TAG_TASK",
    "MlflowRunLogger",
    "MlflowMultirunCallback",
    "import_mlflow",
    "resolve_tracking_uri",
    "make_client",
    "check_server",
    "default_artifact_location",
    "get_or_create_experiment",
    "start_run",
    "mlflow_run",
    "read_parent_context",
    "flatten_params",
    "code_version",
    "load_runs",
    "finished_only",
    "describe_left_out",
    "find_abandoned_runs",
    "mark_abandoned",
    "describe_run",
    "require_store",
    "format_run_summary",
    "EXPERIMENT_KIND_TAG",
]

log = logging.getLogger(__name__)

#: Environment variable carrying the parent run id of a multirun to its jobs.
PARENT_RUN_ENV = "ALDMP_MLFLOW_PARENT_RUN_ID"
#: Environment variable carrying the sweep id of a multirun to its jobs.
SWEEP_ID_ENV = "ALDMP_SWEEP_ID"
#: Keys of the ``tracking`` group that carry the parent run and sweep id to multirun jobs.
PARENT_KEY = "parent_run_id"
SWEEP_KEY = "sweep_id"
#: ... and the absolute tracking URI of the parent (the job's own ``tracking.uri`` may be relative).
URI_KEY = "sweep_uri"

#: File in the sweep directory with ``{"parent_run_id", "sweep_id", "tracking_uri"}``.
PARENT_RUN_FILE = "mlflow_parent_run.json"

TAG_EXPERIMENT = "aldmp.experiment"
TAG_SWEEP = "aldmp.sweep_id"
TAG_ROLE = "aldmp.role"
TAG_TASK = "aldmp.task"
#: Host name and process id of the process that created the run (to tell abandoned runs).
TAG_HOST = "aldmp.host"
TAG_PID = "aldmp.pid"
#: Experiment tag that makes MLflow 3's UI open an experiment on its "Training runs" (model
#: development) view rather than the GenAI view; set on the experiments this project creates.
EXPERIMENT_KIND_TAG = "mlflow.experimentKind"
_EXPERIMENT_KIND = "custom_model_development"
_TAG_PARENT = "mlflow.parentRunId"
_TAG_RUN_NAME = "mlflow.runName"

_MAX_PARAMS_PER_BATCH = 100
_MAX_METRICS_PER_BATCH = 1000
_MAX_PARAM_VALUE = 6000
_MAX_TAG_VALUE = 8000
_REMOTE_SCHEMES = ("sqlite", "postgresql", "mysql", "mssql", "http", "https", "databricks")


# --------------------------------------------------------------------------------------------
# MLflow import and store
# --------------------------------------------------------------------------------------------


def import_mlflow(telemetry: bool = False) -> Any:
    """Import MLflow with telemetry off unless ``telemetry`` is True.

    ``MLFLOW_DISABLE_TELEMETRY`` is only set when the user has not set it; it has to be in the
    environment before MLflow is imported for the first time.
    """
    if not telemetry:
        os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
    import mlflow

    for name in ("mlflow.store.db.utils", "alembic.runtime.migration"):
        logging.getLogger(name).setLevel(logging.WARNING)
    return mlflow


@contextmanager
def use_tracking_uri(mlflow: Any, uri: str) -> Iterator[None]:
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


def resolve_tracking_uri(uri: str | None = None) -> str:
    """The tracking URI to use: ``uri``, else ``$MLFLOW_TRACKING_URI``, else MLflow's default.

    Relative SQLite paths (``sqlite:///mlflow.db``) are made absolute against the current
    directory, so that every process of a multirun writes to the same file.

    Raises
    ------
    ConfigError
        For the deprecated file store (a plain path or a ``file:`` URI) and unknown schemes.
    """
    uri = (uri or os.environ.get("MLFLOW_TRACKING_URI") or "").strip()
    if not uri:
        uri = import_mlflow().get_tracking_uri()
    scheme = uri.split(":", 1)[0].lower() if ":" in uri else ""
    if scheme.split("+", 1)[0] not in _REMOTE_SCHEMES:
        raise ConfigError(
            f"tracking.uri={uri!r} is not supported: the MLflow file store (a path such as "
            "./mlruns or a file: URI) is deprecated. Use a database such as "
            "'sqlite:///mlflow.db' (the default) or a tracking server 'http://127.0.0.1:5000' "
            "(tracking=server)."
        )
    if scheme == "sqlite" and uri.startswith("sqlite:///") and not uri.startswith("sqlite:////"):
        path = uri[len("sqlite:///") :]
        if path and path != ":memory:":
            uri = "sqlite:///" + str(Path(path).expanduser().resolve())
    return uri


def require_store(uri: str | None = None) -> str:
    """The resolved tracking URI, refusing a SQLite store whose file does not exist.

    For commands that only read (``aldmp-predict``, ``aldmp-register``, ``aldmp-export``,
    ``aldmp-compare``): opening a missing SQLite file would create an empty ``mlflow.db`` in
    the current folder and then report that the run or model is not in it.

    Raises
    ------
    ConfigError
        Naming the file and how to point at the right store.
    """
    uri = resolve_tracking_uri(uri)
    if uri.startswith("sqlite:///"):
        path = uri[len("sqlite:///") :]
        if path and path != ":memory:" and not Path(path).is_file():
            raise ConfigError(
                f"no MLflow store at {path} (tracking URI {uri}): run the command in the folder "
                "where aldmp-run ran, or give the store with --tracking-uri / tracking.uri= or "
                "$MLFLOW_TRACKING_URI"
            )
    return uri


def make_client(uri: str | None = None, *, telemetry: bool = False, existing: bool = False) -> Any:
    """An ``mlflow.tracking.MlflowClient`` on :func:`resolve_tracking_uri` ``(uri)``.

    ``existing=True`` (readers): a SQLite store must exist already (:func:`require_store`),
    none is created.

    The store is opened before the client is returned: a SQLite file is created (and its schema
    migrated) under a file lock, so that processes starting at once do not race; a tracking
    server that does not answer is reported at once (:func:`check_server`).
    """
    import_mlflow(telemetry)
    from mlflow.tracking import MlflowClient

    uri = require_store(uri) if existing else resolve_tracking_uri(uri)
    if uri.split(":", 1)[0].lower() in ("http", "https"):
        check_server(uri)
    path = uri[len("sqlite:///") :] if uri.startswith("sqlite:///") else ""
    if uri in _OPENED_STORES or path in ("", ":memory:"):
        return MlflowClient(tracking_uri=uri)
    with _file_lock(Path(path + ".lock")):  # MLflow creates and migrates the schema here
        client = MlflowClient(tracking_uri=uri)
        client.search_experiments(max_results=1)
    _OPENED_STORES.add(uri)
    return client


#: SQLite stores this process has opened (their schema exists and is current).
_OPENED_STORES: set[str] = set()


@contextmanager
def _file_lock(path: Path) -> Iterator[None]:
    """An exclusive advisory lock on ``path`` (created) for the block; none where unsupported."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows: MLflow's own retries only
        yield
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


#: Seconds to wait for a tracking server's answer before giving up.
SERVER_TIMEOUT_S = 5.0


def check_server(uri: str, timeout: float = SERVER_TIMEOUT_S) -> None:
    """Make sure an MLflow tracking server answers at ``uri`` (an ``http(s)://`` URI).

    MLflow itself retries a server that is not there for minutes, with a stack trace each
    time; this asks once, with a short timeout.

    Raises
    ------
    ConfigError
        Naming the URI, when nothing answers there (or the answer is not an MLflow server).
    """
    import ssl
    import urllib.error
    import urllib.request

    url = uri.rstrip("/") + "/health"
    try:
        with urllib.request.urlopen(url, timeout=timeout) as response:  # noqa: S310
            response.read(64)
    except urllib.error.HTTPError as exc:  # it answers (401/403: behind authentication)
        if exc.code == 404:
            raise ConfigError(
                f"the server at {uri} is not an MLflow tracking server (GET {url}: HTTP 404); "
                "check the address and port of tracking.uri / --tracking-uri / "
                "$MLFLOW_TRACKING_URI"
            ) from None
        if exc.code >= 500:
            raise ConfigError(
                f"the MLflow tracking server at {uri} answers with HTTP {exc.code}; check "
                "the server's log"
            ) from None
    except (urllib.error.URLError, OSError, ValueError) as exc:
        reason = getattr(exc, "reason", exc)
        if isinstance(reason, ssl.SSLError):  # something answers TLS there; MLflow has its
            return  # own certificate settings (MLFLOW_TRACKING_INSECURE_TLS, ...)
        raise ConfigError(
            f"no MLflow tracking server answers at {uri} ({reason}); start one (mlflow server "
            "--backend-store-uri sqlite:///mlflow.db --host 127.0.0.1 --port 5000) or point the "
            "tracking URI (tracking.uri=, --tracking-uri, $MLFLOW_TRACKING_URI) at a running one; "
            "aldmp-run tracking=sqlite logs to a local file instead"
        ) from None


def default_artifact_location(tracking_uri: str, experiment: str) -> str | None:
    """Artifact folder of a new experiment: ``<folder of the SQLite file>/mlruns/<experiment>``.

    Keeps the artifacts beside the store wherever the process runs (MLflow's own default is
    ``./mlruns`` relative to the current directory). None for servers and other databases,
    which have their own artifact root.
    """
    if not tracking_uri.startswith("sqlite:///"):
        return None
    db_path = Path(tracking_uri[len("sqlite:///") :])
    if str(db_path) in ("", ":memory:"):
        return None
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", experiment).strip("._") or "experiment"
    return (db_path.parent / "mlruns" / slug).as_uri()


def get_or_create_experiment(client: Any, name: str, artifact_location: str | None = None) -> str:
    """Id of the MLflow experiment ``name``, created (or restored if deleted) when needed."""
    from mlflow.exceptions import MlflowException

    experiment = client.get_experiment_by_name(name)
    if experiment is None:
        try:
            return client.create_experiment(
                name,
                artifact_location=artifact_location,
                tags={EXPERIMENT_KIND_TAG: _EXPERIMENT_KIND},
            )
        except MlflowException:  # another process created it in the meantime
            experiment = client.get_experiment_by_name(name)
            if experiment is None:
                raise
    if experiment.lifecycle_stage == "deleted":
        client.restore_experiment(experiment.experiment_id)
    if EXPERIMENT_KIND_TAG not in (experiment.tags or {}):  # never override the user's choice
        client.set_experiment_tag(experiment.experiment_id, EXPERIMENT_KIND_TAG, _EXPERIMENT_KIND)
    return experiment.experiment_id


# --------------------------------------------------------------------------------------------
# pure helpers
# --------------------------------------------------------------------------------------------


def flatten_params(params: Mapping[str, Any], prefix: str = "", sep: str = ".") -> dict[str, Any]:
    """Flatten nested mappings into dotted keys: ``{"a": {"b": 1}} -> {"a.b": 1}``.

    Lists, tuples and other values are kept as they are (the logger turns them into strings).
    An empty mapping becomes ``{prefix: "{}"}`` so that it stays visible.
    """
    out: dict[str, Any] = {}
    for key, value in params.items():
        full = f"{prefix}{sep}{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            if value:
                out.update(flatten_params(value, full, sep))
            else:
                out[full] = "{}"
        else:
            out[full] = value
    return out


def _param_value(value: Any) -> str:
    text = (
        json.dumps(value) if isinstance(value, (list, tuple, bool)) or value is None else str(value)
    )
    return text[:_MAX_PARAM_VALUE]


def _chunks(items: Sequence[Any], size: int) -> Iterator[Sequence[Any]]:
    for start in range(0, len(items), size):
        yield items[start : start + size]


def code_version(repo_dir: str | Path | None = None) -> dict[str, str]:
    """Package version and, when the code is a git checkout, the commit and whether it is dirty.

    Returns
    -------
    dict
        ``{"package_version": ..., "git_commit": ..., "git_dirty": "true"/"false"}``; the git
        keys are absent outside a git checkout or without a ``git`` executable.
    """
    from importlib.metadata import PackageNotFoundError, version

    try:
        out = {"package_version": version("aldmp_torch")}
    except PackageNotFoundError:
        out = {"package_version": "unknown"}
    repo = Path(repo_dir) if repo_dir is not None else Path(__file__).resolve().parents[1]
    try:
        commit = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return out
    out["git_commit"] = commit
    out["git_dirty"] = "true" if status else "false"
    return out


# --------------------------------------------------------------------------------------------
# the run logger
# --------------------------------------------------------------------------------------------


class MlflowRunLogger:
    """A :class:`~aldmp_torch.runlog.RunLogger` writing to one MLflow run.

    Every call is written to the store at once (nothing is buffered), so a run that dies part way
    keeps every result logged before.

    Parameters
    ----------
    client : mlflow.tracking.MlflowClient
    run_id : str
    model_logger : callable, optional
        ``model_logger(model, name, logger=self, tags=tags)`` logs a fitted model for
        :meth:`log_model`; the CLI passes
        :func:`aldmp_torch.export.mlflow_model.log_trajectory_classifier` (this module stays
        below the MLflow flavour, which uses its store helpers).
    """

    def __init__(self, client: Any, run_id: str, model_logger: Any = None) -> None:
        self.client = client
        self.run_id = run_id
        self.model_logger = model_logger
        #: ``(name, digest)`` of the last training data set logged (:meth:`log_dataset`).
        self.training_dataset: tuple[str, str] | None = None

    @property
    def tracking_uri(self) -> str:
        return self.client.tracking_uri

    def log_params(self, params: Mapping[str, Any]) -> None:
        from mlflow.entities import Param

        items = [Param(str(k), _param_value(v)) for k, v in flatten_params(params).items()]
        for chunk in _chunks(items, _MAX_PARAMS_PER_BATCH):
            self.client.log_batch(self.run_id, params=list(chunk))

    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = []
        for key, value in metrics.items():
            value = float(value)
            if math.isinf(value):  # the SQL stores cannot hold infinities
                value = math.copysign(1.7976931348623157e308, value)
            items.append(Metric(str(key), value, now, int(step or 0)))
        for chunk in _chunks(items, _MAX_METRICS_PER_BATCH):
            self.client.log_batch(self.run_id, metrics=list(chunk))

    def log_figure(self, figure: Any, name: str) -> None:
        self.client.log_figure(self.run_id, figure, name)

    def log_table(self, table: Any, name: str) -> None:
        path = Path(name)
        with tempfile.TemporaryDirectory() as tmp:
            local = Path(tmp) / path.name
            if path.suffix == ".json":
                table.to_json(local, orient="records", indent=1)
            elif path.suffix == ".csv":
                table.to_csv(local, index=False)
            else:
                raise ConfigError(f"log_table: name must end in .csv or .json, got {name!r}")
            parent = path.parent.as_posix()
            self.client.log_artifact(self.run_id, str(local), None if parent == "." else parent)

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        self.client.log_artifact(self.run_id, str(path), artifact_path)

    def log_dataset(
        self,
        name: str,
        digest: str,
        *,
        source: Mapping[str, Any] | None = None,
        profile: Mapping[str, Any] | None = None,
        context: str = "training",
    ) -> None:
        """Record a data set as an MLflow dataset input of the run (Inputs in the UI).

        Parameters
        ----------
        name : str
        digest : str
            Content fingerprint (:meth:`~aldmp_torch.datasets.TrajectorySet.fingerprint`); MLflow
            shows its first 36 characters, the full value is in the source.
        source, profile : mapping, optional
            JSON-able description of where the data came from (e.g. the loader spec) and of its
            size (counts, lengths).
        context : str
            The ``mlflow.data.context`` tag: ``"training"``, ``"evaluation"``, ...
        """
        from mlflow.entities import Dataset, DatasetInput, InputTag
        from mlflow.exceptions import MlflowException

        dataset = Dataset(
            name=str(name)[:500],
            digest=str(digest)[:36],
            source_type="aldmp_torch",
            source=json.dumps({"fingerprint": digest, **dict(source or {})}, default=str),
            profile=json.dumps(dict(profile or {}), default=str),
        )
        inputs = [DatasetInput(dataset, [InputTag("mlflow.data.context", context)])]
        try:
            self.client.log_inputs(self.run_id, datasets=inputs)
        except MlflowException:
            # MLflow's SQL store looks the data set up and then inserts it, not atomically: when
            # parallel jobs of a sweep log the same data set at once, all but one insert fail on
            # the store's unique constraint. The winner's row is committed by then, so a second
            # call finds it and links it to this run; any other failure repeats and is raised.
            self.client.log_inputs(self.run_id, datasets=inputs)
        if context == "training":
            self.training_dataset = (dataset.name, dataset.digest)

    def log_model_metrics(self, model_id: str, metrics: Mapping[str, float]) -> None:
        """Record ``metrics`` as metrics of the logged model ``model_id`` (and of the run),
        evaluated on the training data set of :meth:`log_dataset` when there is one: MLflow 3
        shows them on the model's page and compares models by them."""
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        name, digest = self.training_dataset or (None, None)
        items = [
            Metric(
                str(k),
                float(v),
                now,
                0,
                model_id=model_id,
                dataset_name=name,
                dataset_digest=digest,
            )
            for k, v in metrics.items()
            if math.isfinite(float(v))
        ]
        for chunk in _chunks(items, _MAX_METRICS_PER_BATCH):
            self.client.log_batch(self.run_id, metrics=list(chunk))

    def log_text(self, text: str, name: str) -> None:
        """Record ``text`` as the artifact file ``name`` (e.g. ``"config/resolved.yaml"``)."""
        self.client.log_text(self.run_id, text, name)

    def log_model(
        self, model: Any, name: str, tags: Mapping[str, str] | None = None
    ) -> dict[str, str]:
        """Log a fitted ``TrajectoryClassifier`` as an MLflow model of this run."""
        if self.model_logger is None:
            raise ConfigError(
                "this MLflow run logger cannot log models: create it with model_logger="
                "aldmp_torch.export.mlflow_model.log_trajectory_classifier (as aldmp-run does)"
            )
        return self.model_logger(model, name, logger=self, tags=tags)

    def set_tags(self, tags: Mapping[str, str]) -> None:
        from mlflow.entities import RunTag

        items = [RunTag(str(k), str(v)[:_MAX_TAG_VALUE]) for k, v in tags.items()]
        for chunk in _chunks(items, _MAX_PARAMS_PER_BATCH):
            self.client.log_batch(self.run_id, tags=list(chunk))


def start_run(
    tracking: Mapping[str, Any] | None,
    experiment: str,
    *,
    run_name: str | None = None,
    parent_run_id: str | None = None,
    tags: Mapping[str, str] | None = None,
    model_logger: Any = None,
) -> MlflowRunLogger:
    """Create an MLflow run and return its logger (end it with ``set_terminated``).

    Parameters
    ----------
    tracking : mapping or None
        The ``tracking`` config group: ``uri`` (None: ``$MLFLOW_TRACKING_URI`` / MLflow's
        default), ``artifact_location`` (None: MLflow's default beside the store),
        ``telemetry`` (bool, default False).
    experiment : str
        MLflow experiment name (created when missing). Ignored when ``parent_run_id`` is given:
        children live in their parent's experiment.
    run_name, parent_run_id, tags
        Name shown in the UI, the parent run of a multirun job, extra tags.
    model_logger : callable, optional
        What :meth:`MlflowRunLogger.log_model` calls (see :class:`MlflowRunLogger`).
    """
    tracking = dict(tracking or {})
    client = make_client(tracking.get("uri"), telemetry=bool(tracking.get("telemetry", False)))
    import socket

    all_tags = {
        TAG_EXPERIMENT: experiment,
        TAG_HOST: socket.gethostname(),
        TAG_PID: str(os.getpid()),
        **_source_tags(),
        **dict(tags or {}),
    }
    if parent_run_id:
        experiment_id = client.get_run(parent_run_id).info.experiment_id
        all_tags[_TAG_PARENT] = parent_run_id
    else:
        artifact_location = tracking.get("artifact_location") or default_artifact_location(
            client.tracking_uri, experiment
        )
        experiment_id = get_or_create_experiment(client, experiment, artifact_location)
    run = client.create_run(
        experiment_id, tags={k: str(v) for k, v in all_tags.items()}, run_name=run_name
    )
    log.info(
        "MLflow run %s started (experiment %r, tracking URI %s)",
        run.info.run_id,
        experiment,
        client.tracking_uri,
    )
    return MlflowRunLogger(client, run.info.run_id, model_logger=model_logger)


def _source_tags() -> dict[str, str]:
    """The tags MLflow's fluent API sets on a run and its client API does not: the user and
    the source (the command and its arguments)."""
    import getpass
    import sys

    try:
        user = getpass.getuser()
    except (KeyError, OSError):  # no user name in the environment or passwd database
        user = "unknown"
    command = " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]) if sys.argv else "python"
    return {
        "mlflow.user": user,
        "mlflow.source.name": command[:_MAX_TAG_VALUE],
        "mlflow.source.type": "LOCAL",
    }


@contextmanager
def mlflow_run(
    tracking: Mapping[str, Any] | None,
    experiment: str,
    *,
    run_name: str | None = None,
    parent_run_id: str | None = None,
    tags: Mapping[str, str] | None = None,
    model_logger: Any = None,
) -> Iterator[MlflowRunLogger]:
    """Context manager around :func:`start_run`: the run ends FINISHED, FAILED (exception) or
    KILLED (Ctrl-C, SIGTERM); the exception propagates.

    SIGTERM (a job scheduler's stop, ``kill``) is turned into :class:`RunTerminated` in the main
    thread while the run is open, so the run is ended KILLED instead of staying RUNNING. Only
    SIGKILL and power loss leave a RUNNING run behind (see :func:`find_abandoned_runs`).
    """
    logger = start_run(
        tracking,
        experiment,
        run_name=run_name,
        parent_run_id=parent_run_id,
        tags=tags,
        model_logger=model_logger,
    )
    status = "FINISHED"
    previous = _catch_sigterm()
    try:
        yield logger
    except (KeyboardInterrupt, RunTerminated) as exc:
        status = "KILLED"
        if isinstance(exc, RunTerminated):
            logger.set_tags({"aldmp.error": "terminated by SIGTERM"})
        raise
    except SystemExit as exc:
        status = "FINISHED" if exc.code in (0, None) else "FAILED"
        raise
    except BaseException as exc:
        status = "FAILED"
        logger.set_tags({"aldmp.error": f"{type(exc).__name__}: {exc}"})
        raise
    finally:
        _restore_sigterm(previous)
        logger.client.set_terminated(logger.run_id, status)


class RunTerminated(BaseException):
    """SIGTERM arrived while a tracked run was open (the process exits with code 143)."""

    def __init__(self) -> None:
        super().__init__("terminated by SIGTERM")
        self.code = 128 + 15


def _on_sigterm(signum: int, frame: Any) -> None:
    raise RunTerminated()


def _catch_sigterm() -> Any:
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None
    try:
        return signal.signal(signal.SIGTERM, _on_sigterm)
    except (ValueError, OSError):  # pragma: no cover - no signals here
        return None


def _restore_sigterm(previous: Any) -> None:
    import signal

    if previous is not None:
        signal.signal(signal.SIGTERM, previous)


def describe_run(client: Any, run_id: str) -> dict[str, Any]:
    """Where a run's results are: its id, name, status, experiment, tracking URI, the models it
    logged (``{name: "models:/<model id>"}``, from its ``aldmp.model.<name>`` tags) and its sweep.
    """
    run = client.get_run(run_id)
    experiment = client.get_experiment(run.info.experiment_id)
    tags = run.data.tags
    prefix = "aldmp.model."
    return {
        "run_id": run_id,
        "run_name": run.info.run_name,
        "status": run.info.status,
        "experiment": experiment.name,
        "experiment_id": run.info.experiment_id,
        "tracking_uri": client.tracking_uri,
        "models": {k[len(prefix) :]: v for k, v in sorted(tags.items()) if k.startswith(prefix)},
        "sweep_id": tags.get(TAG_SWEEP, ""),
        "parent_run_id": tags.get(_TAG_PARENT, ""),
    }


def _ui_hint(tracking_uri: str, experiment_id: str, run_id: str | None = None) -> str:
    if tracking_uri.startswith(("http://", "https://")):
        url = f"{tracking_uri.rstrip('/')}/#/experiments/{experiment_id}"
        return url + (f"/runs/{run_id}" if run_id else "")
    return f"mlflow ui --backend-store-uri {tracking_uri} (the experiment's Training runs tab)"


def format_run_summary(info: Mapping[str, Any]) -> str:
    """The lines ``aldmp-run`` prints at the end of a run (:func:`describe_run`'s dict)."""
    lines = [
        f"MLflow run: {info['run_id']} ({info['status']})",
        f"  experiment: {info['experiment']} (id {info['experiment_id']})",
        f"  tracking URI: {info['tracking_uri']}",
    ]
    if info.get("sweep_id"):
        lines.append(f"  sweep: {info['sweep_id']} (parent run {info['parent_run_id']})")
    models = list(info.get("models") or {})
    if models:
        lines.append(f"  models: {', '.join(models)}")
        lines.append(
            f"  use: aldmp-predict new.csv --model {info['run_id']} --model-name {models[0]}"
        )
    else:
        lines.append("  models: none logged")
    lines.append(
        f"  browse: {_ui_hint(info['tracking_uri'], info['experiment_id'], info['run_id'])}"
    )
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# multiruns: a parent run per sweep
# --------------------------------------------------------------------------------------------


def read_parent_context(
    sweep_dir: str | Path | None = None, tracking: Mapping[str, Any] | None = None
) -> dict[str, str] | None:
    """The parent run of the current multirun job, or None outside a multirun.

    Looks at the job's own config first (``tracking.parent_run_id`` / ``tracking.sweep_id``,
    which :class:`MlflowMultirunCallback` adds to every job's overrides, so that they reach jobs
    on any launcher and machine), then at :data:`PARENT_RUN_ENV` / :data:`SWEEP_ID_ENV`, then
    at ``<sweep_dir>/`` :data:`PARENT_RUN_FILE`.

    Returns
    -------
    dict or None
        ``{"parent_run_id": ..., "sweep_id": ...}``.
    """
    explicit = (tracking or {}).get(PARENT_KEY)
    if explicit:
        return {"parent_run_id": str(explicit), "sweep_id": str(tracking.get(SWEEP_KEY) or "")}
    parent = os.environ.get(PARENT_RUN_ENV)
    if parent:
        return {"parent_run_id": parent, "sweep_id": os.environ.get(SWEEP_ID_ENV, "")}
    if sweep_dir is not None:
        path = Path(sweep_dir) / PARENT_RUN_FILE
        if path.is_file():
            data = json.loads(path.read_text())
            return {"parent_run_id": data["parent_run_id"], "sweep_id": data.get("sweep_id", "")}
    return None


def _is_relative_sqlite(uri: str) -> bool:
    return uri.startswith("sqlite:///") and not uri.startswith("sqlite:////")


def check_sweep_store(tracking: Mapping[str, Any] | None, launcher: str | None) -> None:
    """Refuse a tracking store the jobs of ``launcher`` cannot share.

    A relative SQLite path (the default ``sqlite:///mlflow.db``) names a file in each worker's
    own folder: jobs of the Ray launcher (other processes, other folders, other machines) would
    each create a second store. The basic and joblib launchers run on this machine and get the
    absolute path.

    Raises
    ------
    ConfigError
        Pointing to ``tracking=server``.
    """
    tracking = dict(tracking or {})
    if not tracking.get("enabled", True) or "ray" not in str(launcher or "").lower():
        return
    uri = str(tracking.get("uri") or os.environ.get("MLFLOW_TRACKING_URI") or "")
    if not uri or _is_relative_sqlite(uri):
        raise ConfigError(
            f"tracking.uri={uri or '(MLflow default)'!r} is a relative SQLite path that the jobs "
            "of the Ray launcher cannot share (each worker would write a store of its own): "
            "start an MLflow server and use tracking=server (tracking.uri=http://HOST:PORT), "
            "or give an absolute sqlite:////shared/path/mlflow.db on a file system every "
            "worker sees"
        )


def _planned_jobs(config: Any) -> int | None:
    """Number of jobs of the basic sweeper's cartesian product (None for other sweepers)."""
    from omegaconf import OmegaConf

    if "basic_sweeper" not in str(OmegaConf.select(config, "hydra.sweeper._target_") or ""):
        return None
    try:
        from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
        from hydra.core.override_parser.overrides_parser import OverridesParser

        parsed = OverridesParser.create().parse_overrides(list(config.hydra.overrides.task))
        batches = BasicSweeper.split_arguments(parsed, None)
        return sum(len(b) for b in batches)
    except Exception:  # a Hydra version without this helper: the count is only a tag
        return None


def _plain(config: Any) -> dict[str, Any]:
    from omegaconf import OmegaConf

    return OmegaConf.to_container(config, resolve=True)  # type: ignore[return-value]


class MlflowMultirunCallback(Callback):
    """Hydra callback creating one MLflow parent run per multirun.

    ``on_multirun_start`` (in the launching process, before any job) creates the parent run in
    the experiment ``cfg.name`` on the store of ``cfg.tracking``, exports its id and a fresh
    sweep id through the environment and writes them to ``<sweep dir>/`` :data:`PARENT_RUN_FILE`.
    ``on_multirun_end`` ends the parent run (FAILED when a child failed).

    Registered in ``configs/hydra/default.yaml``::

        callbacks:
          mlflow_parent:
            _target_: aldmp_torch.tracking.MlflowMultirunCallback
    """

    def __init__(self) -> None:
        self._logger: MlflowRunLogger | None = None
        self._planned: int | None = None

    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        tracking = _plain(config.tracking) if "tracking" in config else {}
        if not tracking.get("enabled", True):  # tracking=none: no parent run either
            return
        from omegaconf import OmegaConf, read_write

        check_sweep_store(tracking, OmegaConf.select(config, "hydra.launcher._target_"))
        self._name = str(config.get("name", "default"))
        name = str(config.get("name", "default"))
        sweep_dir = Path(str(config.hydra.sweep.dir))
        sweep_id = time.strftime("%Y%m%d-%H%M%S") + "-" + uuid.uuid4().hex[:6]
        overrides = list(config.hydra.overrides.task)
        self._logger = start_run(
            tracking,
            name,
            run_name=f"{name}-sweep-{sweep_id}",
            tags={TAG_SWEEP: sweep_id, TAG_ROLE: "parent", TAG_TASK: str(config.get("task", ""))},
        )
        self._logger.log_params({"sweep.overrides": " ".join(overrides), "sweep.dir": sweep_dir})
        self._logger.set_tags(code_version())
        planned = _planned_jobs(config)
        if planned is not None:
            self._logger.set_tags({"aldmp.n_jobs_planned": str(planned)})
        self._planned = planned
        os.environ[PARENT_RUN_ENV] = self._logger.run_id
        os.environ[SWEEP_ID_ENV] = sweep_id
        # explicitly to every job, whatever process or machine runs it: the parent, the sweep
        # and the absolute tracking URI become overrides of each job's config
        explicit = [
            f"++tracking.{URI_KEY}='{self._logger.tracking_uri}'",
            f"++tracking.{PARENT_KEY}={self._logger.run_id}",
            f"++tracking.{SWEEP_KEY}={sweep_id}",
        ]
        with read_write(config.hydra.overrides):
            if OmegaConf.select(config, "hydra.overrides.hydra") is None:
                config.hydra.overrides.hydra = []
            config.hydra.overrides.hydra.extend(explicit)
        atexit.register(self._abandoned)
        sweep_dir.mkdir(parents=True, exist_ok=True)
        (sweep_dir / PARENT_RUN_FILE).write_text(
            json.dumps(
                {
                    "parent_run_id": self._logger.run_id,
                    "sweep_id": sweep_id,
                    "tracking_uri": self._logger.tracking_uri,
                },
                indent=1,
            )
        )

    def _abandoned(self) -> None:
        """At exit without ``on_multirun_end`` (the launcher or sweeper raised): FAILED."""
        if self._logger is None:
            return
        logger, self._logger = self._logger, None
        try:
            logger.set_tags({"aldmp.error": "the launcher failed before the sweep ended"})
            self._finish(logger, launcher_failed=True)
        except Exception:  # exiting anyway; the run shows RUNNING in the worst case
            pass

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        if self._logger is None:
            return
        logger, self._logger = self._logger, None
        atexit.unregister(self._abandoned)
        self._finish(logger, launcher_failed=False)

    def _finish(self, logger: MlflowRunLogger, *, launcher_failed: bool) -> None:
        """Count the children, tag ``aldmp.n_jobs`` / ``aldmp.n_failed``, end the parent:
        FAILED when the launcher failed, a child failed or fewer children than planned."""
        experiment_id = logger.client.get_run(logger.run_id).info.experiment_id
        children = logger.client.search_runs(
            [experiment_id], filter_string=f"tags.`{_TAG_PARENT}` = '{logger.run_id}'"
        )
        failed = [c.info.run_id for c in children if c.info.status != "FINISHED"]
        logger.set_tags({"aldmp.n_jobs": str(len(children)), "aldmp.n_failed": str(len(failed))})
        planned = getattr(self, "_planned", None)
        missing = planned is not None and len(children) < planned
        bad = launcher_failed or bool(failed) or missing
        logger.client.set_terminated(logger.run_id, "FAILED" if bad else "FINISHED")
        sweep_id = os.environ.get(SWEEP_ID_ENV, "")
        for var in (PARENT_RUN_ENV, SWEEP_ID_ENV):
            os.environ.pop(var, None)
        print(
            f"MLflow sweep: {sweep_id}, parent run {logger.run_id}: {len(children)} jobs"
            + (f", {len(failed)} failed" if failed else "")
            + f"\n  experiment: {getattr(self, '_name', 'default')} (id {experiment_id})"
            + f"\n  tracking URI: {logger.tracking_uri}"
            + f"\n  compare: aldmp-compare sweep={sweep_id}"
            + f"\n  browse: {_ui_hint(logger.tracking_uri, experiment_id, logger.run_id)}",
            flush=True,
        )


# --------------------------------------------------------------------------------------------
# reading runs back
# --------------------------------------------------------------------------------------------


def load_runs(
    tracking_uri: str | None = None,
    *,
    experiments: Sequence[str] | str | None = None,
    sweep_id: str | None = None,
    filter_string: str | None = None,
    include_parents: bool = False,
) -> tuple[Any, Any]:
    """Runs of a tracking store as two pandas DataFrames.

    Parameters
    ----------
    tracking_uri : str or None
        See :func:`resolve_tracking_uri`.
    experiments : str or list of str or None
        MLflow experiment names (None: all active experiments).
    sweep_id : str or None
        Only the jobs of this multirun (tag :data:`TAG_SWEEP`).
    filter_string : str or None
        Extra MLflow search filter, e.g. ``"params.`dataset.name` = 'msr_action3d'"``.
    include_parents : bool
        Keep the parent runs of multiruns (they hold no results).

    Returns
    -------
    runs : DataFrame
        One row a run: ``run_id, run_name, experiment, status, start_time, parent_run_id,
        sweep_id, role`` plus one ``params.<key>`` column per parameter.
    metrics : DataFrame
        Long format, one row per (run, metric): ``run_id, key, value, step``.
    """
    import pandas as pd

    client = make_client(tracking_uri, existing=True)
    if isinstance(experiments, str):
        experiments = [experiments]
    if experiments:
        found = {}
        for name in experiments:
            exp = client.get_experiment_by_name(name)
            if exp is None:
                known = sorted(e.name for e in client.search_experiments())
                raise ConfigError(
                    f"no MLflow experiment named {name!r} in {client.tracking_uri}; "
                    f"known experiments: {known}"
                )
            found[exp.experiment_id] = exp.name
    else:
        found = {e.experiment_id: e.name for e in client.search_experiments()}
    clauses = []
    if sweep_id:
        clauses.append(f"tags.`{TAG_SWEEP}` = '{sweep_id}'")
    if filter_string:
        clauses.append(f"({filter_string})" if " or " in filter_string.lower() else filter_string)
    query = " and ".join(clauses)

    run_rows: list[dict[str, Any]] = []
    metric_rows: list[dict[str, Any]] = []
    token = None
    while found:
        page = client.search_runs(
            list(found), filter_string=query, max_results=1000, page_token=token
        )
        for run in page:
            tags = run.data.tags
            role = tags.get(TAG_ROLE, "job")
            if role == "parent" and not include_parents:
                continue
            row = {
                "run_id": run.info.run_id,
                "run_name": run.info.run_name,
                "experiment": found.get(run.info.experiment_id, run.info.experiment_id),
                "status": run.info.status,
                "start_time": pd.to_datetime(run.info.start_time, unit="ms"),
                "parent_run_id": tags.get(_TAG_PARENT, ""),
                "sweep_id": tags.get(TAG_SWEEP, ""),
                "role": role,
            }
            row.update({f"params.{k}": v for k, v in run.data.params.items()})
            run_rows.append(row)
            metric_rows.extend(
                {"run_id": run.info.run_id, "key": k, "value": float(v), "step": 0}
                for k, v in run.data.metrics.items()
            )
        token = page.token
        if not token:
            break
    runs = pd.DataFrame(
        run_rows,
        columns=None
        if run_rows
        else [
            "run_id",
            "run_name",
            "experiment",
            "status",
            "start_time",
            "parent_run_id",
            "sweep_id",
            "role",
        ],
    )
    metrics = pd.DataFrame(metric_rows, columns=["run_id", "key", "value", "step"])
    return runs, metrics


#: Why a run of each status is not in a report.
_LEFT_OUT_REASONS = {
    "RUNNING": "not ended: still running, or its process was killed (mark abandoned runs with "
    "`aldmp-runs --mark-abandoned`)",
    "SCHEDULED": "not started",
    "FAILED": "failed",
    "KILLED": "interrupted or marked abandoned",
}


def finished_only(runs: Any, metrics: Any) -> tuple[Any, Any, dict[str, int]]:
    """Keep the FINISHED runs of :func:`load_runs` output and count the others by status.

    A run that did not finish holds partial results (a killed process leaves its run RUNNING
    for good), so reports read finished runs only and say how many were left out.

    Returns
    -------
    runs, metrics : DataFrame
        The finished runs and their metrics.
    left_out : dict of str -> int
        Number of runs left out per status (e.g. ``{"RUNNING": 1}``).
    """
    if runs.empty or "status" not in runs:
        return runs, metrics, {}
    done = runs["status"] == "FINISHED"
    left_out = {str(k): int(v) for k, v in runs.loc[~done, "status"].value_counts().items()}
    kept = runs.loc[done].reset_index(drop=True)
    metrics = metrics[metrics["run_id"].isin(set(kept["run_id"]))].reset_index(drop=True)
    return kept, metrics, left_out


def describe_left_out(left_out: Mapping[str, int]) -> str:
    """One line saying how many runs were left out of a report and why ('' when none)."""
    if not left_out:
        return ""
    parts = [
        f"{n} {status} ({_LEFT_OUT_REASONS.get(status, status.lower())})"
        for status, n in sorted(left_out.items())
    ]
    total = sum(left_out.values())
    return f"{total} unfinished run{'s' if total != 1 else ''} left out: " + "; ".join(parts)


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, owned by someone else
        return True
    return True


def find_abandoned_runs(
    tracking_uri: str | None = None,
    *,
    older_than_hours: float | None = None,
    experiments: Sequence[str] | str | None = None,
) -> list[dict[str, Any]]:
    """RUNNING runs whose process is gone.

    A run is abandoned when it was started on this host (tag :data:`TAG_HOST`) by a process
    (:data:`TAG_PID`) that no longer exists, or, with ``older_than_hours``, when it started more
    than that many hours ago (runs of other hosts, or made before the tags existed).

    Returns
    -------
    list of dict
        ``{"run_id", "run_name", "experiment", "start_time", "reason"}`` per abandoned run.
    """
    import socket

    client = make_client(tracking_uri, existing=True)
    if isinstance(experiments, str):
        experiments = [experiments]
    found = {e.experiment_id: e.name for e in client.search_experiments()}
    if experiments:
        found = {k: v for k, v in found.items() if v in set(experiments)}
    host = socket.gethostname()
    now_ms = time.time() * 1000
    out: list[dict[str, Any]] = []
    token = None
    while found:
        page = client.search_runs(
            list(found),
            filter_string="attributes.status = 'RUNNING'",
            max_results=1000,
            page_token=token,
        )
        for run in page:
            tags = run.data.tags
            reason = None
            pid = tags.get(TAG_PID, "")
            if tags.get(TAG_HOST) == host and pid.isdigit() and not _process_alive(int(pid)):
                reason = f"its process {pid} on {host} no longer exists"
            elif older_than_hours is not None:
                age = (now_ms - float(run.info.start_time or now_ms)) / 3.6e6
                if age > older_than_hours:
                    reason = f"running for {age:.1f} h (more than {older_than_hours:g} h)"
            if reason:
                out.append(
                    {
                        "run_id": run.info.run_id,
                        "run_name": run.info.run_name,
                        "experiment": found.get(run.info.experiment_id, ""),
                        "start_time": run.info.start_time,
                        "reason": reason,
                    }
                )
        token = page.token
        if not token:
            break
    return out


def mark_abandoned(tracking_uri: str | None, run_ids: Sequence[str]) -> int:
    """End the given runs as KILLED (tag ``aldmp.abandoned``) and fail their PENDING models.

    Returns the number of runs marked.
    """
    client = make_client(tracking_uri, existing=True)
    n = 0
    for run_id in run_ids:
        run = client.get_run(run_id)
        if run.info.status != "RUNNING":
            continue
        client.set_tag(run_id, "aldmp.abandoned", "true")
        _fail_pending_models(client, run)
        client.set_terminated(run_id, "KILLED")
        n += 1
    return n


def _fail_pending_models(client: Any, run: Any) -> None:
    """Mark the PENDING logged models (MLflow 3) of ``run`` FAILED."""
    try:
        from mlflow.entities import LoggedModelStatus
    except ImportError:  # MLflow 2 has no logged models
        return
    models = client.search_logged_models(experiment_ids=[run.info.experiment_id])
    for model in models:
        if model.source_run_id == run.info.run_id and model.status == LoggedModelStatus.PENDING:
            client.finalize_logged_model(model.model_id, LoggedModelStatus.FAILED)
