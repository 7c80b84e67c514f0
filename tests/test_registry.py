"""MLflow model logging (log -> load -> predict), the registry alias flow, aldmp-register."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from export_samples import long_frame, tiny_set
from mlflow_server import running_mlflow_server

from aldmp_torch.errors import ModelError
from aldmp_torch.export import TrajectoryClassifier
from aldmp_torch.export.mlflow_model import (
    find_logged_model,
    load_model,
    log_recognition_model,
    log_trajectory_classifier,
)
from aldmp_torch.export.registry import (
    list_versions,
    load_registered,
    main,
    register_model,
    set_alias,
)
from aldmp_torch.features import BSplineFeatures, DMPFeatures
from aldmp_torch.recognition import make_classifier


def _log(model, experiment: str, uri: str | None = None) -> dict:
    from aldmp_torch import tracking as trk

    tracking = {"uri": uri} if uri else {}
    with trk.mlflow_run(tracking, experiment, run_name="job") as logger:
        logger.log_metrics({"accuracy": 1.0})
        return log_trajectory_classifier(model, "model", logger=logger, metadata={"k": 1})


@pytest.fixture(scope="module")
def store(tmp_path_factory, new_store):
    """A fresh SQLite store as $MLFLOW_TRACKING_URI and two models logged in two runs."""
    folder = tmp_path_factory.mktemp("mlflow")
    uri = new_store(folder)
    train = tiny_set()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MLFLOW_TRACKING_URI", uri)
        mp.chdir(folder)  # nothing may land in the working directory of the tests
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            first = TrajectoryClassifier(DMPFeatures(n_basis=6)).fit(train)
            second = TrajectoryClassifier(
                BSplineFeatures(n_basis=5), make_classifier("logreg_torch")
            ).fit(train)
        info1 = _log(first, "export-tests")
        info2 = _log(second, "export-tests")
        yield {"uri": uri, "folder": folder, "models": (first, second), "infos": (info1, info2)}


@pytest.fixture(scope="module")
def test_set():
    return tiny_set(seed=1)


def test_log_load_round_trip(store, test_set):
    first, _ = store["models"]
    info = store["infos"][0]
    ref = first.predict_trajectories(test_set)
    for source in (info["run_id"], f"runs:/{info['run_id']}/model", info["model_uri"]):
        loaded = load_model(source)
        got = loaded.predict_trajectories(test_set)
        np.testing.assert_array_equal(got.labels, ref.labels)
        np.testing.assert_array_equal(got.scores, ref.scores)
    assert loaded.manifest_["metadata"] == {"k": 1}
    from aldmp_torch.tracking import make_client

    client = make_client()
    logged = client.get_logged_model(info["model_id"])
    assert logged.source_run_id == info["run_id"]
    assert logged.tags["aldmp.features.class"] == "DMPFeatures"
    assert json.loads(logged.tags["aldmp.features.params"])["n_basis"] == 6
    assert logged.tags["aldmp.package_version"]
    assert json.loads(logged.tags["aldmp.input.coord_names"]) == ["x", "y"]
    run = client.get_run(info["run_id"])
    assert run.data.tags["aldmp.model.model"] == info["model_uri"]
    assert run.info.status == "FINISHED"


def test_pyfunc_has_a_signature_and_no_pickle(store, test_set):
    from aldmp_torch.tracking import import_mlflow

    mlflow = import_mlflow()
    info = store["infos"][0]
    model = mlflow.pyfunc.load_model(info["model_uri"])
    schema = model.metadata.get_input_schema()
    assert schema.input_names() == ["trajectory_id", "t", "x", "y"]
    assert not [c for c in schema.inputs if c.name == "t"][0].required
    frame = long_frame(test_set)
    bad_id = test_set.ids[3]
    frame.loc[frame.index[frame["trajectory_id"] == bad_id][2], "x"] = np.nan
    out = model.predict(frame)
    assert list(out["trajectory_id"]) == list(test_set.ids)
    assert not out.set_index("trajectory_id").loc[bad_id, "valid"]
    assert "NaN or Inf in positions" in out.set_index("trajectory_id").loc[bad_id, "problem"]
    ref = store["models"][0].predict_trajectories(test_set)
    keep = out["valid"].to_numpy()
    np.testing.assert_array_equal(out["label"][keep], ref.labels[keep])
    local = Path(mlflow.artifacts.download_artifacts(info["model_uri"]))
    files = {p.name for p in local.rglob("*") if p.is_file()}
    assert "python_model.pkl" not in files and not any(f.endswith(".pkl") for f in files)
    mlmodel = (local / "MLmodel").read_text()
    assert "loader_module: aldmp_torch.export.mlflow_model" in mlmodel
    requirements = (local / "requirements.txt").read_text()
    # the code is bundled (no index has aldmp_torch); the other pins are installable
    assert "aldmp_torch==" not in requirements and "skops==" in requirements
    assert "+cpu" not in requirements
    assert (local / "code" / "aldmp_torch" / "export" / "mlflow_model.py").is_file()
    assert "input_example" in mlmodel


def test_registry_alias_flow(store, test_set):
    first, second = store["models"]
    info1, info2 = store["infos"]
    v1 = register_model(info1["run_id"], "reacher", alias="champion")
    assert v1["version"] == "1" and v1["run_id"] == info1["run_id"]
    champion = load_registered("reacher", "champion")
    np.testing.assert_array_equal(champion.predict(test_set), first.predict(test_set))
    v2 = register_model(info2["model_uri"], "reacher", alias="challenger")
    assert v2["version"] == "2"
    versions = {v["version"]: v["aliases"] for v in list_versions("reacher")}
    assert versions == {"1": ["champion"], "2": ["challenger"]}
    set_alias("reacher", "champion", 2)
    promoted = load_model("models:/reacher@champion")
    np.testing.assert_allclose(
        promoted.predict_trajectories(test_set).scores,
        second.predict_trajectories(test_set).scores,
    )
    assert load_model("models:/reacher/1").feature_params_["class"] == "DMPFeatures"


def test_log_recognition_model_from_precomputed_features(store, test_set):
    """The experiment's hook: classifier fitted on the feature matrix, transformer spec built."""
    from aldmp_torch import tracking as trk
    from aldmp_torch.recognition.experiment import build
    from aldmp_torch.runlog import NullLogger

    spec = {"_target_": "aldmp_torch.features.DMPFeatures", "n_basis": 6, "on_error": "skip"}
    train = tiny_set()
    X = build(spec).fit_transform(train)
    clf = make_classifier("linear_svm").fit(X, train.labels)
    assert log_recognition_model(NullLogger(), "dmp-linear_svm", build(spec), clf, train) is None
    with trk.mlflow_run({}, "export-tests", run_name="experiment") as logger:
        info = log_recognition_model(logger, "dmp-linear_svm", build(spec), clf, train)
    loaded = load_model(f"runs:/{info['run_id']}/dmp-linear_svm")
    expected = clf.predict(build(spec).fit(train).transform(test_set))
    np.testing.assert_array_equal(loaded.predict(test_set), expected)
    with pytest.raises(ModelError, match="dmp-linear_svm"):
        find_logged_model(info["run_id"])  # no model named "model": the message lists names


def test_predict_and_export_from_a_registered_model(store, test_set, tmp_path, capsys):
    from aldmp_torch.export import predict, standalone
    from aldmp_torch.export.runtime import load

    register_model(store["infos"][0]["run_id"], "for-cli", alias="champion")
    frame = long_frame(test_set)
    frame.to_csv(tmp_path / "data.csv", index=False)
    uri = "models:/for-cli@champion"
    out = tmp_path / "pred.csv"
    assert predict.main([str(tmp_path / "data.csv"), "--model", uri, "--output", str(out)]) == 0
    pred = pd.read_csv(out)
    assert list(pred["label"]) == list(store["models"][0].predict(test_set))
    assert standalone.main([uri, str(tmp_path / "export")]) == 0
    exported = load(tmp_path / "export").predict(test_set.positions, test_set.timestamps)
    assert [str(x) for x in exported.labels] == list(pred["label"])
    assert load(tmp_path / "export").manifest["metadata"] == {"source": uri}
    capsys.readouterr()


def test_register_cli(store, capsys):
    info = store["infos"][1]
    assert main([info["run_id"], "--name", "cli-model", "--alias", "champion"]) == 0
    assert "models:/cli-model@champion" in capsys.readouterr().out
    assert main(["--name", "cli-model", "--list"]) == 0
    listing = json.loads(capsys.readouterr().out)
    assert listing[0]["aliases"] == ["champion"]
    assert main(["--name", "cli-model", "--alias", "old", "--version", "1"]) == 0
    assert main(["0" * 32, "--name", "cli-model"]) == 2
    assert "error:" in capsys.readouterr().err


def test_unknown_sources_are_model_errors(store):
    from aldmp_torch import tracking as trk

    with trk.mlflow_run({}, "export-tests", run_name="no-model") as logger:
        run_id = logger.run_id
    with pytest.raises(ModelError, match="logged no model named 'model'"):
        find_logged_model(run_id)
    with pytest.raises(ModelError, match="cannot load"):
        load_model("models:/does-not-exist@champion")
    with pytest.raises(ModelError, match="neither"):
        load_model("not a model")


@pytest.mark.slow
def test_tracking_server_alias_flow(tmp_path, test_set):
    """The same flow against a local ``mlflow server`` (HTTP store, proxied artifacts)."""
    with running_mlflow_server(tmp_path, timeout=90) as uri:
        model = TrajectoryClassifier(BSplineFeatures(n_basis=5)).fit(tiny_set())
        info = _log(model, "server-tests", uri)
        register_model(info["run_id"], "served", alias="champion", tracking_uri=uri)
        loaded = load_registered("served", "champion", tracking_uri=uri)
        np.testing.assert_array_equal(loaded.predict(test_set), model.predict(test_set))


def test_register_with_an_explicit_store_other_than_the_global_one(
    tmp_path, monkeypatch, test_set, new_store
):
    """--tracking-uri must be enough: MLflow resolves models:/ sources through its global URI,
    which here points at another (empty) store."""
    import mlflow

    uri = new_store(tmp_path / "explicit.db")
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.chdir(tmp_path)
    model = TrajectoryClassifier(DMPFeatures(n_basis=5), make_classifier("linear_svm")).fit(
        test_set
    )
    info = _log(model, "explicit", uri)
    mlflow.set_tracking_uri(new_store(tmp_path / "other.db"))
    try:
        out = register_model(info["run_id"], "explicit-model", alias="champion", tracking_uri=uri)
        loaded = load_registered("explicit-model", "champion", tracking_uri=uri)
    finally:
        mlflow.set_tracking_uri(None)
    assert out["version"] == "1"
    assert list(loaded.predict(test_set)) == list(model.predict(test_set))
