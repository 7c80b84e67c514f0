"""Tests of the recognition experiment: result names, checks, and end-to-end runs on tiny data."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from aldmp_torch import cli
from aldmp_torch import tracking as trk
from aldmp_torch.errors import ConfigError
from aldmp_torch.recognition import experiment as ex
from aldmp_torch.runlog import NullLogger

TINY_LOADER = {
    "_target_": "aldmp_torch.datasets.simulated.make_recognition_set",
    "n_per_class": 6,
    "n_classes": 3,
    "seed": 0,
    "rate": 50.0,
}


def tiny_cfg(**changes) -> dict:
    cfg = {
        "task": "recognition",
        "name": "tiny_test",
        "progress": False,
        "print_table": False,
        "dataset": {"name": "tiny", "loader": dict(TINY_LOADER)},
        "features": {
            "aldmp": {"_target_": "aldmp_torch.features.ALDMPFeatures", "n_basis": 8},
            "dmp": {"_target_": "aldmp_torch.features.DMPFeatures", "n_basis": 8},
        },
        "classifier": {"linear_svm": {"kind": "linear_svm", "params": {"C": 1.0}}},
        "split": {"protocol": "ratio", "ratios": [0.3, 0.5], "seeds": [0, 1]},
        "warp": {
            "tests": {
                "warped": {"_target_": "aldmp_torch.datasets.warps.warp_set", "warp": "paper"}
            }
        },
    }
    cfg.update(changes)
    return cfg


# --------------------------------------------------------------------------------------------
# pure parts
# --------------------------------------------------------------------------------------------

_names = st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True).filter(lambda s: "_warped" not in s)


@given(
    metric=st.sampled_from(["accuracy", "balanced_accuracy", "macro_f1", "time_fit", "recall.3"]),
    feature=_names,
    classifier=_names,
    ratio=st.floats(0.01, 0.99).map(lambda r: round(r, 3)),
    seed=st.one_of(st.integers(0, 10_000), st.sampled_from(["mean", "std"])),
    testset=st.sampled_from(["original", "warped", "warped0.5", "warped2"]),
)
def test_result_key_round_trip(metric, feature, classifier, ratio, seed, testset):
    key = ex.result_key(metric, feature, classifier, f"r{ratio:g}", seed, testset)
    parsed = ex.parse_result_key(key)
    assert parsed is not None
    assert (parsed["metric"], parsed["feature"], parsed["classifier"]) == (
        metric,
        feature,
        classifier,
    )
    assert parsed["testset"] == testset
    assert parsed["ratio"] == pytest.approx(ratio)
    if isinstance(seed, int):
        assert parsed["seed"] == seed and parsed["stat"] == "value"
    else:
        assert parsed["seed"] is None and parsed["stat"] == seed
    if testset.startswith("warped") and testset != "warped":
        assert parsed["strength"] == float(testset[6:])


def test_result_key_format_and_other_names():
    assert ex.result_key("accuracy", "aldmp", "linear_svm", "r0.2", 0) == (
        "accuracy/aldmp/linear_svm/r0.2/s0"
    )
    assert ex.result_key("accuracy", "aldmp", "linear_svm", "r0.2", 0, "warped") == (
        "accuracy_warped/aldmp/linear_svm/r0.2/s0"
    )
    assert ex.parse_result_key("time/features/aldmp") is None
    assert ex.parse_result_key("recall/3/aldmp/linear_svm/r0.2/s0") is None


def test_build_calls_targets_and_reports_bad_arguments():
    obj = ex.build({"_target_": "collections.OrderedDict", "a": 1})
    assert obj == {"a": 1}
    part = ex.build({"_target_": "builtins.round", "_partial_": True, "ndigits": 1})
    assert part(1.26) == 1.3
    nested = ex.build(
        {"_target_": "builtins.dict", "x": {"_target_": "builtins.list", "_args_": [[1, 2]]}}
    )
    assert nested == {"x": [1, 2]}
    with pytest.raises(ConfigError, match="accepted: .*n_basis"):
        ex.build({"_target_": "aldmp_torch.features.ALDMPFeatures", "n_basi": 3}, where="f.a")
    with pytest.raises(ConfigError, match="no attribute 'Nope'"):
        ex.build({"_target_": "aldmp_torch.features.Nope"})
    with pytest.raises(ConfigError, match="cannot import"):
        ex.build({"_target_": "no_such_module.X"})


@pytest.mark.parametrize(
    "changes,match",
    [
        ({"split": {"ratios": [0.0], "seeds": [0]}}, r"not a train ratio in \(0, 1\)"),
        ({"split": {"ratios": [1.0], "seeds": [0]}}, r"not a train ratio"),
        ({"split": {"protocol": "kfold", "seeds": [0]}}, "split.protocol='kfold'"),
        ({"split": {"ratios": [0.2], "seeds": ["a"]}}, "split.seeds"),
        ({"features": {}, "peers": {}}, "no feature type selected"),
        ({"classifier": {}}, "no classifier selected"),
        ({"classifier": {"x": {"kind": "tree"}}}, "kind='tree'"),
        ({"features": {"aldmp": {"n_basis": 3}}}, "features.aldmp must have a '_target_'"),
        ({"features": {"bad/name": {"_target_": "builtins.dict"}}}, "feature name"),
        ({"dataset": {"name": "x"}}, "dataset.loader"),
        ({"warp": {"tests": {"fast": {"_target_": "builtins.dict"}}}}, "must start with 'warped'"),
        ({"warp": {"sweep": {"_target_": "builtins.dict", "strengths": []}}}, "strengths"),
    ],
)
def test_check_config_rejects(changes, match):
    with pytest.raises(ConfigError, match=match):
        ex.check_config(tiny_cfg(**changes))


def test_summarize_and_format_table():
    rows = pd.DataFrame(
        {
            "feature": ["a", "a", "a", "a"],
            "classifier": ["svm"] * 4,
            "split": ["r0.2"] * 4,
            "testset": ["original", "original", "warped", "warped"],
            "accuracy": [1.0, 0.8, 0.5, 0.7],
        }
    )
    summary = ex.summarize(rows, ["accuracy"])
    orig = summary[summary["testset"] == "original"].iloc[0]
    assert orig["accuracy_mean"] == pytest.approx(0.9)
    assert orig["accuracy_std"] == pytest.approx(0.1)
    assert orig["n_seeds"] == 2
    text = ex.format_table(summary)
    assert "90.0 ±" in text and "60.0 ±" in text and "warped" in text


# --------------------------------------------------------------------------------------------
# runs on tiny data
# --------------------------------------------------------------------------------------------


def test_run_logs_every_result_and_reuses_features(monkeypatch):
    ex.clear_cache()
    calls = []
    original = ex.compute_features

    def counting(spec, ts, **kw):
        calls.append(spec["_target_"])
        return original(spec, ts, **kw)

    monkeypatch.setattr(ex, "compute_features", counting)
    cfg = tiny_cfg()
    # max_iter=2 cannot converge: its warnings are collected once per run, not once per fit
    cfg["classifier"]["logreg_torch"] = {"kind": "logreg_torch", "params": {"max_iter": 2}}
    logger = NullLogger()
    final = ex.run(cfg, logger)
    # features computed once per feature type and test set, shared by 2 seeds x 2 ratios x 2 clfs
    assert len(calls) == 4
    for feature in ("aldmp", "dmp"):
        for clf in ("linear_svm", "logreg_torch"):
            for split in ("r0.3", "r0.5"):
                for seed in (0, 1):
                    for head in ("accuracy", "accuracy_warped", "macro_f1", "balanced_accuracy"):
                        value = logger.metrics[f"{head}/{feature}/{clf}/{split}/s{seed}"]
                        assert 0.0 <= value <= 1.0
                    assert f"recall.0/{feature}/{clf}/{split}/s{seed}" in logger.metrics
                    assert f"time_fit/{feature}/{clf}/{split}/s{seed}" in logger.metrics
                mean = final[f"accuracy/{feature}/{clf}/{split}/mean"]
                seeds = [logger.metrics[f"accuracy/{feature}/{clf}/{split}/s{s}"] for s in (0, 1)]
                assert mean == pytest.approx(np.mean(seeds))
        assert logger.metrics[f"time/features/{feature}"] > 0
        assert f"time/features_warped/{feature}" in logger.metrics
    assert len(logger.params["dataset.fingerprint"]) == 64
    assert logger.params["dataset.n_trajectories"] == 18
    assert {"results.csv", "summary.csv", "confusion_matrices.csv"} <= set(logger.tables)
    fit_warnings = logger.tables["fit_warnings.csv"]
    converge = fit_warnings[fit_warnings["warning"].str.startswith("ConvergenceWarning")]
    assert converge["fits"].sum() == 2 * 2 * 2  # logreg fits: seeds x ratios x features
    results = logger.tables["results.csv"]
    assert len(results) == 2 * 2 * 2 * 2 * 2  # seeds x ratios x features x classifiers x tests
    assert (results["n_train"] + results["n_test"] == 18).all()
    assert "confusion/aldmp_linear_svm_r0.5_original.png" in logger.figures
    cm = logger.tables["confusion_matrices.csv"]
    one = cm[(cm.feature == "aldmp") & (cm.classifier == "linear_svm") & (cm.split == "r0.3")]
    one = one[(one.seed == 0) & (one.testset == "original")]
    assert (
        one["count"].sum()
        == results.query("feature == 'aldmp' and split == 'r0.3' and seed == 0")["n_test"].iloc[0]
    )

    # a second run in the same process finds the features in memory
    calls.clear()
    logger2 = NullLogger()
    ex.run(tiny_cfg(classifier={"rbf_svm": {"kind": "rbf_svm", "params": {}}}), logger2)
    assert logger2.tags.get("aldmp.features_cached.aldmp") == "true"
    assert logger2.metrics["time/features/aldmp"] == logger.metrics["time/features/aldmp"]


def test_run_with_peer_and_warp_sweep():
    pytest.importorskip("tslearn")
    cfg = tiny_cfg(
        features={"aldmp": {"_target_": "aldmp_torch.features.ALDMPFeatures", "n_basis": 8}},
        peers={
            "dtw_1nn": {
                "_target_": "aldmp_torch.recognition.peers.DTW1NNClassifier",
                "resample": 20,
            }
        },
        split={"protocol": "ratio", "ratios": [0.5], "seeds": [0]},
        warp={
            "tests": {},
            "sweep": {
                "_target_": "aldmp_torch.datasets.warps.warp_set",
                "warp": "random",
                "seed": 0,
                "strengths": [0.0, 1.0],
            },
        },
    )
    logger = NullLogger()
    ex.run(cfg, logger)
    for testset in ("", "_warped0", "_warped1"):
        assert f"accuracy{testset}/raw/dtw_1nn/r0.5/s0" in logger.metrics
        assert f"accuracy{testset}/aldmp/linear_svm/r0.5/s0" in logger.metrics
    # strength 0 is the identity warp: same accuracy as the original test set
    assert logger.metrics["accuracy_warped0/raw/dtw_1nn/r0.5/s0"] == pytest.approx(
        logger.metrics["accuracy/raw/dtw_1nn/r0.5/s0"]
    )


def test_subject_protocol_needs_groups():
    cfg = tiny_cfg(split={"protocol": "subjects", "seeds": [0]})
    with pytest.raises(Exception, match="groups"):
        ex.run(cfg, NullLogger())


def test_end_to_end_run_is_tracked(tmp_path, capsys, new_store):
    """run_task on tiny data with a temporary SQLite store: check what MLflow holds."""
    store = new_store(tmp_path)
    cfg = tiny_cfg(tracking={"enabled": True, "uri": store}, print_table=True, seed=7)
    cli.run_task(cfg, context={"overrides": ["dataset=tiny"], "output_dir": str(tmp_path)})
    out = capsys.readouterr().out
    assert "accuracy (%)" in out and "aldmp" in out

    client = trk.make_client(store)
    experiment = client.get_experiment_by_name("tiny_test")
    (run,) = client.search_runs([experiment.experiment_id])
    assert run.info.status == "FINISHED"
    # where the results are: printed at the end of the run
    summary = out[out.index("MLflow run: ") :]
    assert run.info.run_id in summary and "experiment: tiny_test" in summary
    assert trk.resolve_tracking_uri(store) in summary
    assert "models: aldmp-linear_svm, dmp-linear_svm" in summary
    # MLflow metadata: the training data as a dataset input, source and user, the UI's view
    (dataset_input,) = run.inputs.dataset_inputs
    assert dataset_input.dataset.name == "tiny"
    assert run.data.params["dataset.fingerprint"].startswith(dataset_input.dataset.digest)
    assert (
        json.loads(dataset_input.dataset.source)["fingerprint"]
        == (run.data.params["dataset.fingerprint"])
    )
    assert {t.key: t.value for t in dataset_input.tags}["mlflow.data.context"] == "training"
    assert run.data.tags["mlflow.user"] and run.data.tags["mlflow.source.type"] == "LOCAL"
    assert experiment.tags[trk.EXPERIMENT_KIND_TAG] == "custom_model_development"
    # the logged models carry their metrics (evaluated on the training data set)
    model_id = run.data.tags["aldmp.model.aldmp-linear_svm"].removeprefix("models:/")
    model_metrics = {m.key: m for m in client.get_logged_model(model_id).metrics}
    key = "accuracy/aldmp/linear_svm/r0.3/mean"
    assert model_metrics[key].value == pytest.approx(run.data.metrics[key])
    assert model_metrics[key].dataset_name == "tiny"
    assert not any("/dmp/" in k for k in model_metrics)
    params, metrics, tags = run.data.params, run.data.metrics, run.data.tags
    assert params["features.aldmp.n_basis"] == "8"
    assert json.loads(params["split.ratios"]) == [0.3, 0.5]
    assert params["seed"] == "7"
    assert len(params["dataset.fingerprint"]) == 64
    assert "tracking.uri" not in params
    assert 0.0 <= metrics["accuracy/aldmp/linear_svm/r0.3/s0"] <= 1.0
    assert "accuracy_warped/dmp/linear_svm/r0.5/s1" in metrics
    assert metrics["time/features/aldmp"] > 0
    assert tags[trk.TAG_EXPERIMENT] == "tiny_test"
    assert tags["package_version"] and tags["aldmp.dataset"] == "tiny"
    assert tags["aldmp.dataset_fingerprint"] == params["dataset.fingerprint"]

    artifacts = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {"config", "confusion", "results.csv", "summary.csv", "confusion_matrices.csv"} <= (
        artifacts
    )
    config_file = client.download_artifacts(run.info.run_id, "config/resolved_config.yaml")
    import yaml

    logged_cfg = yaml.safe_load(Path(config_file).read_text())
    assert logged_cfg["features"]["aldmp"]["n_basis"] == 8
    pngs = {a.path for a in client.list_artifacts(run.info.run_id, "confusion")}
    assert "confusion/aldmp_linear_svm_r0.5_warped.png" in pngs
    cm = pd.read_csv(client.download_artifacts(run.info.run_id, "confusion_matrices.csv"))
    assert {"true", "predicted", "count", "testset"} <= set(cm.columns)


def test_data_error_is_refused_before_a_run_is_created(tmp_path):
    """Too few trajectories is found before the tracked run exists (no FAILED run left behind;
    a run failing part way is marked FAILED: tests/test_tracking.py)."""
    store = f"sqlite:///{tmp_path}/mlflow.db"
    cfg = tiny_cfg(tracking={"enabled": True, "uri": store})
    cfg["dataset"]["loader"]["n_per_class"] = 1  # fewer samples than needed per class
    with pytest.raises(Exception, match="fewer than 2"):
        cli.run_task(cfg, context={})
    assert not (tmp_path / "mlflow.db").exists()


@pytest.mark.slow
def test_multirun_has_a_parent_with_the_jobs_as_children(tmp_path, new_store):
    """`aldmp-run -m` in a subprocess: 2 jobs -> one parent run, two children, one sweep id."""
    store = new_store(tmp_path)
    start = time.time()
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "aldmp_torch.cli",
            "-m",
            "dataset=tiny",
            "features=[aldmp]",
            "features.aldmp.n_basis=8",
            "split.seeds=[0],[1]",
            "name=sweep_test",
            f"tracking.uri={store}",
            f"hydra.sweep.dir={tmp_path}/sweep",
            "progress=false",
        ],
        cwd=tmp_path,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    client = trk.make_client(store)
    exp_id = client.get_experiment_by_name("sweep_test").experiment_id
    runs = client.search_runs([exp_id])
    parents = [r for r in runs if r.data.tags.get(trk.TAG_ROLE) == "parent"]
    children = [r for r in runs if r.data.tags.get(trk.TAG_ROLE) == "job"]
    assert len(parents) == 1 and len(children) == 2
    parent = parents[0]
    assert parent.info.status == "FINISHED"
    sweep_id = parent.data.tags[trk.TAG_SWEEP]
    assert (tmp_path / "sweep" / trk.PARENT_RUN_FILE).is_file()
    for child in children:
        assert child.data.tags["mlflow.parentRunId"] == parent.info.run_id
        assert child.data.tags[trk.TAG_SWEEP] == sweep_id
        assert child.info.status == "FINISHED"
    seeds = sorted(json.loads(c.data.params["split.seeds"]) for c in children)
    assert seeds == [[0], [1]]
    assert time.time() - start < 600


def test_run_with_target_classifiers_and_model_logging(tmp_path, new_store):
    """SGDClassifier and LinearSVC by _target_ go through the experiment and are logged."""
    store = new_store(tmp_path)
    classifiers = {
        "sgd": {
            "_target_": "sklearn.linear_model.SGDClassifier",
            "params": {"alpha": 1e-3},
            "grid": {"alpha": [1e-3, 1e-2]},
            "cv": 2,
        },
        "linear_svc": {"_target_": "sklearn.svm.LinearSVC", "params": {"C": 1.0}},
    }
    cfg = tiny_cfg(
        classifier=classifiers,
        split={"protocol": "ratio", "ratios": [0.5], "seeds": [0]},
        tracking={"enabled": True, "uri": store},
    )
    ex.check_config(cfg)
    cli.run_task(cfg, context={})
    client = trk.make_client(store)
    (run,) = client.search_runs([client.get_experiment_by_name("tiny_test").experiment_id])
    assert run.info.status == "FINISHED"
    metrics = run.data.metrics
    for name in ("sgd", "linear_svc"):
        assert 0.0 <= metrics[f"accuracy/aldmp/{name}/r0.5/s0"] <= 1.0
    assert any(k.startswith("aldmp.model.") and "sgd" in k for k in run.data.tags)
    with pytest.raises(ConfigError, match="cannot import"):
        ex.check_config(tiny_cfg(classifier={"x": {"_target_": "sklearn.nope.X"}}))


def test_reference_test_set_latency_and_recognizer_peer():
    # issue 12: the unwarped test set resampled like the warped ones ("resampled"), cost columns
    cfg = tiny_cfg(
        features={"aldmp": {"_target_": "aldmp_torch.features.ALDMPFeatures", "n_basis": 8}},
        peers={
            "al_cnn": {
                "_target_": "aldmp_torch.recognition.arc_length_classifier",
                "kind": "cnn",
                "n_samples": 16,
                "channels": 8,
                "epochs": 5,
            }
        },
        split={"protocol": "ratio", "ratios": [0.5], "seeds": [0]},
        latency=True,
        warp={
            "reference": {
                "_target_": "aldmp_torch.datasets.warps.warp_set",
                "warp": "resample",
            },
            "tests": {
                "warped_fast": {
                    "_target_": "aldmp_torch.datasets.warps.warp_set",
                    "warp": "speed_up",
                    "factor": 2.0,
                }
            },
        },
    )
    logger = NullLogger()
    ex.run(cfg, logger)
    for testset in ("", "_resampled", "_warped_fast"):
        assert f"accuracy{testset}/raw/al_cnn/r0.5/s0" in logger.metrics
        assert f"time_per_trajectory{testset}/aldmp/linear_svm/r0.5/s0" in logger.metrics
    assert logger.metrics["latency_single/aldmp/linear_svm/r0.5/s0"] > 0
    assert logger.metrics["latency_single/raw/al_cnn/r0.5/s0"] > 0
    parsed = ex.parse_result_key("balanced_accuracy_resampled/raw/al_cnn/r0.5/mean")
    assert parsed["testset"] == "resampled" and parsed["metric"] == "balanced_accuracy"
    summary = logger.tables["summary.csv"]
    assert {"fit_time", "time_per_trajectory", "latency_single"} <= set(summary.columns)
    # the recognizer on raw trajectories is logged like the feature models (issue 12)
    from aldmp_torch.recognition.recognizer_model import RecognizerModel

    assert isinstance(logger.models["raw-al_cnn"], RecognizerModel)
    assert logger.models["raw-al_cnn"].coord_names_ == list(
        ex.load_dataset(cfg["dataset"]).coord_names
    )
    assert not any(k.startswith("aldmp.model_not_logged") for k in logger.tags)


def test_grid_search_folds_are_grouped_in_subject_protocols():
    from aldmp_torch.recognition.classifiers import make_classifier
    from aldmp_torch.recognition.experiment_models import _fit_kwargs as fit_kwargs

    grid = make_classifier("linear_svm", grid={"C": [1.0]})
    groups = np.arange(4)
    assert fit_kwargs(grid, {"protocol": "cross_subject"}, groups) == {"groups": groups}
    assert fit_kwargs(grid, {"protocol": "ratio"}, groups) == {}
    assert fit_kwargs(make_classifier("linear_svm"), {"protocol": "subjects"}, groups) == {}


@pytest.mark.slow
def test_recognizers_on_raw_trajectories_are_logged_and_predict_as_in_memory(
    tmp_path, capsys, new_store
):
    # issue 12: peers (the recommended ensemble, arc-length views, DTW, MiniRocket) were not
    # logged (tag aldmp.model_not_logged.<name>); now they are MLflow models for aldmp-predict
    from aldmp_torch.datasets import load_long
    from aldmp_torch.export.mlflow_model import load_model
    from aldmp_torch.export.predict import main as predict_main
    from aldmp_torch.recognition.recognizer_model import RecognizerModel

    store = new_store(tmp_path)
    peers = {
        "recommended": {
            "_target_": "aldmp_torch.recognition.recommended_classifier",
            "views": {"body": {}, "hand": {"joints": 1}},
            "n_samples": 16,
            "n_kernels": 84,
            "cv": 2,
        },
    }
    cfg = tiny_cfg(
        features={"aldmp": {"_target_": "aldmp_torch.features.ALDMPFeatures", "n_basis": 8}},
        peers=peers,
        split={"protocol": "ratio", "ratios": [0.5], "seeds": [0]},
        tracking={"enabled": True, "uri": store},
        warp={"tests": {}},
    )
    cli.run_task(cfg, context={})
    client = trk.make_client(store)
    (run,) = client.search_runs([client.get_experiment_by_name("tiny_test").experiment_id])
    assert run.info.status == "FINISHED"
    tags = run.data.tags
    assert not any(k.startswith("aldmp.model_not_logged") for k in tags)
    assert {"aldmp.model.aldmp-linear_svm", "aldmp.model.raw-recommended"} <= set(tags)
    # the logged model predicts what the same recognizer fitted in memory predicts
    ts = ex.load_dataset(cfg["dataset"])
    uri = f"runs:/{run.info.run_id}/raw-recommended"
    logged = load_model(uri, tracking_uri=store)
    assert isinstance(logged, RecognizerModel)
    in_memory = ex._peer_factory("recommended", peers["recommended"])(0).fit(ts, ts.labels)
    frame = pd.DataFrame(ts.to_long_columns()).drop(columns=["subject"], errors="ignore")
    frame.to_csv(tmp_path / "data.csv", index=False)
    out = tmp_path / "pred.csv"
    capsys.readouterr()
    argv = [str(tmp_path / "data.csv"), "--model", uri, "--tracking-uri", store]
    assert predict_main([*argv, "--output", str(out)]) == 0
    pred = pd.read_csv(out, float_precision="round_trip")
    again = load_long(tmp_path / "data.csv")
    np.testing.assert_array_equal(
        pred["label"].astype(str).to_numpy(), in_memory.predict(again).astype(str)
    )
    proba = pred[[f"proba.{c}" for c in logged.classes_]].to_numpy()
    np.testing.assert_array_equal(proba, in_memory.predict_proba(again))  # bit-identical
