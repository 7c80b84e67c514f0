"""Tests of aldmp_torch.tracking: the MLflow RunLogger, parent runs of multiruns, reading back."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from omegaconf import OmegaConf

from aldmp_torch import tracking as trk
from aldmp_torch.errors import ConfigError
from aldmp_torch.runlog import RunLogger


@pytest.fixture(scope="module")
def store(tmp_path_factory, new_store) -> str:
    """One SQLite store for the module."""
    return new_store(tmp_path_factory.mktemp("mlflow"))


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch):
    monkeypatch.delenv(trk.PARENT_RUN_ENV, raising=False)
    monkeypatch.delenv(trk.SWEEP_ID_ENV, raising=False)


def _artifacts(client, run_id: str, path: str | None = None) -> set[str]:
    out = set()
    for item in client.list_artifacts(run_id, path):
        if item.is_dir:
            out |= _artifacts(client, run_id, item.path)
        else:
            out.add(item.path)
    return out


# --------------------------------------------------------------------------------------------
# pure helpers
# --------------------------------------------------------------------------------------------


def test_flatten_params_dotted_keys():
    flat = trk.flatten_params({"a": {"b": 1, "c": {"d": [1, 2]}}, "e": None, "f": {}})
    assert flat == {"a.b": 1, "a.c.d": [1, 2], "e": None, "f": "{}"}


def test_resolve_tracking_uri_makes_sqlite_paths_absolute(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    uri = trk.resolve_tracking_uri("sqlite:///sub/mlflow.db")
    assert uri == f"sqlite:///{(tmp_path / 'sub' / 'mlflow.db').resolve()}"
    assert trk.resolve_tracking_uri("http://127.0.0.1:5000") == "http://127.0.0.1:5000"


def test_resolve_tracking_uri_uses_env_var(monkeypatch, tmp_path):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/env.db")
    assert trk.resolve_tracking_uri(None) == f"sqlite:///{tmp_path}/env.db"
    assert trk.resolve_tracking_uri("http://host:1") == "http://host:1"  # config wins


@pytest.mark.parametrize("uri", ["./mlruns", "mlruns", "file:///tmp/mlruns", "ftp://x"])
def test_file_store_is_refused(uri):
    with pytest.raises(ConfigError, match="file store .* is deprecated"):
        trk.resolve_tracking_uri(uri)


def test_telemetry_is_off_after_import():
    trk.import_mlflow()
    assert os.environ.get("MLFLOW_DISABLE_TELEMETRY", "").lower() == "true"


def test_code_version_has_package_version():
    version = trk.code_version()
    assert version["package_version"]
    if "git_commit" in version:
        assert len(version["git_commit"]) == 40
        assert version["git_dirty"] in ("true", "false")


def test_default_artifact_location_is_beside_the_store(tmp_path):
    loc = trk.default_artifact_location(f"sqlite:///{tmp_path}/x.db", "paper sim/1")
    assert loc == (tmp_path / "mlruns" / "paper_sim_1").as_uri()
    assert trk.default_artifact_location("http://127.0.0.1:5000", "e") is None


# --------------------------------------------------------------------------------------------
# the run logger
# --------------------------------------------------------------------------------------------


def test_run_logger_writes_everything(store):
    with trk.mlflow_run({"uri": store}, "logger_test", run_name="r1", tags={"x": "1"}) as logger:
        assert isinstance(logger, RunLogger)
        logger.log_params({"model": {"C": 1.0, "ratios": [0.1, 0.2]}, "name": "a"})
        logger.log_params({f"p{i}": i for i in range(150)})  # more than one batch
        logger.log_metrics({"accuracy/aldmp/linear_svm/r0.2/s0": 0.75, "big": float("inf")})
        logger.log_metrics({"curve": 1.0}, step=3)
        fig = Figure()
        FigureCanvasAgg(fig)
        fig.add_subplot().plot([0, 1], [1, 0])
        logger.log_figure(fig, "plots/line.png")
        logger.log_table(pd.DataFrame({"a": [1, 2], "b": ["x", "y"]}), "tables/t.csv")
        logger.log_table(pd.DataFrame({"a": [1]}), "t.json")
        logger.log_text("a: 1\n", "config/resolved_config.yaml")
        logger.set_tags({"k": "v"})
        run_id = logger.run_id
    client = trk.make_client(store)
    run = client.get_run(run_id)
    assert run.info.status == "FINISHED"
    assert run.data.params["model.C"] == "1.0"
    assert json.loads(run.data.params["model.ratios"]) == [0.1, 0.2]
    assert run.data.params["p149"] == "149"
    assert run.data.metrics["accuracy/aldmp/linear_svm/r0.2/s0"] == 0.75
    assert np.isfinite(run.data.metrics["big"])
    assert run.data.tags["k"] == "v" and run.data.tags["x"] == "1"
    assert run.data.tags[trk.TAG_EXPERIMENT] == "logger_test"
    assert _artifacts(client, run_id) == {
        "plots/line.png",
        "tables/t.csv",
        "t.json",
        "config/resolved_config.yaml",
    }
    table = pd.read_csv(client.download_artifacts(run_id, "tables/t.csv"))
    assert table["b"].tolist() == ["x", "y"]
    # artifacts live beside the SQLite file, not in the current directory
    db_dir = Path(store[len("sqlite:///") :]).parent
    assert (db_dir / "mlruns" / "logger_test").is_dir()


def test_run_logger_rejects_unknown_table_suffix(store):
    with trk.mlflow_run({"uri": store}, "logger_test") as logger:
        with pytest.raises(ConfigError, match=".csv or .json"):
            logger.log_table(pd.DataFrame({"a": [1]}), "t.txt")


def test_failed_run_is_marked_failed_and_keeps_results(store):
    with pytest.raises(RuntimeError, match="boom"):
        with trk.mlflow_run({"uri": store}, "logger_test") as logger:
            logger.log_metrics({"done": 1.0})
            run_id = logger.run_id
            raise RuntimeError("boom")
    run = trk.make_client(store).get_run(run_id)
    assert run.info.status == "FAILED"
    assert run.data.metrics["done"] == 1.0
    assert "boom" in run.data.tags["aldmp.error"]


# --------------------------------------------------------------------------------------------
# multiruns
# --------------------------------------------------------------------------------------------


def _sweep_config(store: str, sweep_dir: Path):
    return OmegaConf.create(
        {
            "name": "sweep_test",
            "task": "recognition",
            "tracking": {"uri": store, "artifact_location": None},
            "hydra": {"sweep": {"dir": str(sweep_dir)}, "overrides": {"task": ["seed=1,2"]}},
        }
    )


def test_multirun_callback_creates_parent_and_children(store, tmp_path, capsys):
    callback = trk.MlflowMultirunCallback()
    config = _sweep_config(store, tmp_path / "sweep")
    callback.on_multirun_start(config)
    parent_id = os.environ[trk.PARENT_RUN_ENV]
    sweep_id = os.environ[trk.SWEEP_ID_ENV]
    info = json.loads((tmp_path / "sweep" / trk.PARENT_RUN_FILE).read_text())
    assert info["parent_run_id"] == parent_id and info["sweep_id"] == sweep_id

    context = trk.read_parent_context(tmp_path / "sweep")
    assert context == {"parent_run_id": parent_id, "sweep_id": sweep_id}
    children = []
    for job in range(2):
        with trk.mlflow_run(
            {"uri": store},
            "ignored: children use the parent's experiment",
            parent_run_id=context["parent_run_id"],
            tags={trk.TAG_SWEEP: sweep_id, trk.TAG_ROLE: "job"},
        ) as logger:
            logger.log_metrics({result: 0.5 + job for result in ["accuracy/f/c/r0.2/s0"]})
            children.append(logger.run_id)
    callback.on_multirun_end(config)
    assert trk.PARENT_RUN_ENV not in os.environ
    # the sweep says where its results are
    printed = capsys.readouterr().out
    assert f"MLflow sweep: {sweep_id}, parent run {parent_id}: 2 jobs" in printed
    assert f"aldmp-compare sweep={sweep_id}" in printed and "tracking URI: sqlite:" in printed

    client = trk.make_client(store)
    parent = client.get_run(parent_id)
    assert parent.info.status == "FINISHED"
    assert parent.data.tags[trk.TAG_ROLE] == "parent"
    assert parent.data.tags["aldmp.n_jobs"] == "2"
    for child_id in children:
        child = client.get_run(child_id)
        assert child.data.tags["mlflow.parentRunId"] == parent_id
        assert child.info.experiment_id == parent.info.experiment_id

    runs, metrics = trk.load_runs(store, experiments="sweep_test", sweep_id=sweep_id)
    assert set(runs["run_id"]) == set(children)  # parents hold no results
    assert set(runs["parent_run_id"]) == {parent_id}
    assert sorted(metrics["value"]) == [0.5, 1.5]
    runs_all, _ = trk.load_runs(store, sweep_id=sweep_id, include_parents=True)
    assert parent_id in set(runs_all["run_id"])


def test_read_parent_context_from_file_when_env_is_missing(tmp_path):
    assert trk.read_parent_context(tmp_path) is None
    (tmp_path / trk.PARENT_RUN_FILE).write_text(json.dumps({"parent_run_id": "p", "sweep_id": "s"}))
    assert trk.read_parent_context(tmp_path) == {"parent_run_id": "p", "sweep_id": "s"}


def test_load_runs_unknown_experiment_names_the_known_ones(store):
    with trk.mlflow_run({"uri": store}, "logger_test"):
        pass
    with pytest.raises(ConfigError, match="known experiments: .*logger_test"):
        trk.load_runs(store, experiments="no_such_experiment")


def test_load_runs_filter_string(store):
    with trk.mlflow_run({"uri": store}, "filter_test") as logger:
        logger.log_params({"dataset.name": "lasa"})
    with trk.mlflow_run({"uri": store}, "filter_test") as logger:
        logger.log_params({"dataset.name": "msr"})
    runs, _ = trk.load_runs(
        store, experiments=["filter_test"], filter_string="params.`dataset.name` = 'lasa'"
    )
    assert runs["params.dataset.name"].tolist() == ["lasa"]


class _RacingClient:
    """A real MlflowClient whose first ``log_inputs`` loses the race a parallel sweep job can
    lose: another run logs the same data set first and the store refuses the duplicate row."""

    def __init__(self, client, other_run_id: str, failures: int = 1) -> None:
        self._client, self._other, self.failures, self.calls = client, other_run_id, failures, 0

    def __getattr__(self, name):
        return getattr(self._client, name)

    def log_inputs(self, run_id, datasets):
        from mlflow.exceptions import MlflowException

        self.calls += 1
        if self.calls <= self.failures:
            self._client.log_inputs(self._other, datasets=datasets)
            raise MlflowException("UNIQUE constraint failed: datasets.experiment_id, ...")
        return self._client.log_inputs(run_id, datasets=datasets)


@pytest.mark.parametrize("failures", [1, 2])
def test_log_dataset_survives_a_parallel_job_logging_the_same_data_set(store, failures):
    from mlflow.exceptions import MlflowException

    client = trk.make_client(store)
    experiment_id = trk.get_or_create_experiment(client, f"dataset_race_{failures}")
    runs = [client.create_run(experiment_id).info.run_id for _ in range(2)]
    racing = _RacingClient(client, runs[1], failures)
    logger = trk.MlflowRunLogger(racing, runs[0])
    log = lambda: logger.log_dataset("tiny", "ab" * 20, source={"n": 1}, profile={"n": 2})  # noqa: E731
    if failures == 2:  # a failure that repeats is not a race: it is raised
        with pytest.raises(MlflowException, match="UNIQUE"):
            log()
        return
    log()
    assert racing.calls == 2
    (mine,), (theirs,) = (client.get_run(r).inputs.dataset_inputs for r in runs)
    assert mine.dataset.name == "tiny" and mine.dataset.digest == ("ab" * 20)[:36]
    assert mine.tags[0].value == "training" and logger.training_dataset == ("tiny", "ab" * 18)
    assert (theirs.dataset.name, theirs.dataset.digest) == (mine.dataset.name, mine.dataset.digest)


def test_a_copied_store_is_the_store_mlflow_creates(new_store, tmp_path, monkeypatch):
    """The tests' new_store (a copy of one migrated store) holds what MLflow writes into a
    store it creates in the same working folder: the Default experiment, its artifacts in
    ./mlruns/0 of that folder."""
    monkeypatch.chdir(tmp_path)

    def experiments(uri):
        found = trk.make_client(uri).search_experiments()
        return [(e.experiment_id, e.name, e.artifact_location, e.lifecycle_stage) for e in found]

    fresh = experiments(f"sqlite:///{tmp_path}/fresh.db")
    assert fresh == experiments(new_store(tmp_path / "copy.db"))
    assert fresh[0][2] == str(tmp_path / "mlruns" / "0")
