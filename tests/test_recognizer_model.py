"""Tests of recognition.recognizer_model and export.components: raw-trajectory recognizers
saved pickle-free, reloaded, served by aldmp-predict, refused by aldmp-export (issue 12)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from sklearn.base import BaseEstimator, ClassifierMixin

from aldmp_torch.datasets import TrajectorySet
from aldmp_torch.errors import ConfigError, ModelError
from aldmp_torch.export.components import Writer, component_types, encode_component
from aldmp_torch.export.model_file import MODEL_FILE, load_model_folder, save_model
from aldmp_torch.export.runtime import manifest_digest
from aldmp_torch.recognition import arc_length_classifier, recommended_classifier
from aldmp_torch.recognition.peers import DTW1NNClassifier, MiniRocketClassifier
from aldmp_torch.recognition.recognizer_model import RecognizerModel

pytest.importorskip("aeon")

NAMES = [f"j{j}_{c}" for j in range(4) for c in "xyz"]


def joint_set(n: int, seed: int) -> TrajectorySet:
    """3 classes of 4-joint movements (12 columns), ragged, re-timed, 4 subjects."""
    rng = np.random.default_rng(seed)
    positions, labels, groups = [], [], []
    for i in range(n):
        c = i % 3
        k = int(rng.integers(30, 60))
        u = np.linspace(0.0, 1.0, k) ** rng.uniform(0.7, 1.4)
        path = np.stack([np.cos((c + 1) * 3 * u), np.sin((c + 1) * 2 * u), u], axis=1)
        joints = [path * (j + 1) + rng.normal(0.0, 0.03, (k, 3)) for j in range(4)]
        positions.append(np.concatenate(joints, axis=1))
        labels.append(f"c{c}")
        groups.append(f"s{i % 4}")
    return TrajectorySet(
        positions,
        labels=labels,
        groups=groups,
        ids=[f"t{seed}_{i}" for i in range(n)],
        coord_names=NAMES,
        metadata={"units": "m"},
    )


RECOGNIZERS = {
    "recommended": lambda: recommended_classifier(n_kernels=168),
    "stacked": lambda: recommended_classifier(
        n_kernels=168, voting="stack", select="all", views={"body": {}, "hand": {"joints": 1}}
    ),
    "al_minirocket": lambda: arc_length_classifier("minirocket", n_kernels=168),
    "al_dtw": lambda: arc_length_classifier("dtw", n_samples=16),
    "al_cnn": lambda: arc_length_classifier("cnn", n_samples=16, channels=8, epochs=3),
    "minirocket": lambda: MiniRocketClassifier(n_kernels=168, random_state=0),
    "dtw_1nn": lambda: DTW1NNClassifier(window=0.2, normalize="start"),
}


@pytest.fixture(scope="module")
def data():
    return joint_set(48, 0), joint_set(15, 1)


@pytest.fixture(scope="module")
def fitted(data):
    train, _ = data
    return {name: RecognizerModel(make()).fit(train) for name, make in RECOGNIZERS.items()}


@pytest.mark.parametrize("name", list(RECOGNIZERS))
def test_saved_recognizer_predicts_bit_identically(name, fitted, data, tmp_path):
    _, test = data
    model = fitted[name]
    folder = save_model(model, tmp_path / "model")
    assert sorted(p.name for p in folder.iterdir()) == [MODEL_FILE, "recognizer.npz"]
    manifest = json.loads((folder / MODEL_FILE).read_text())
    assert manifest["format_version"] == 2 and "features" not in manifest
    back = load_model_folder(folder)
    assert isinstance(back, RecognizerModel)
    assert back.coord_names_ == NAMES and back.input_units_ == "m"
    # the in-memory estimator, the wrapper and the reloaded model: same labels, same scores
    in_memory = model.recognizer_.predict(test)
    ours = model.predict_trajectories(test).to_frame()
    again = back.predict_trajectories(test).to_frame()
    pd.testing.assert_frame_equal(ours, again, check_exact=True)
    np.testing.assert_array_equal(again["label"].to_numpy(), in_memory)
    scores = (
        model.recognizer_.predict_proba(test)
        if model.score_kind_ == "proba"
        else model.recognizer_.decision_function(test)
    )
    columns = [f"{model.score_kind_}.{c}" for c in model.classes_]
    np.testing.assert_array_equal(again[columns].to_numpy(), scores)
    # a long-format frame (what aldmp-predict reads) gives the same rows
    frame = pd.DataFrame(test.to_long_columns()).drop(columns=["subject", "label"], errors="ignore")
    from_frame = back.predict_trajectories(frame).to_frame()
    np.testing.assert_array_equal(from_frame["label"].to_numpy(), in_memory)


def test_score_kinds(fitted):
    assert fitted["recommended"].score_kind_ == "proba"  # calibrated probabilities
    assert fitted["al_cnn"].score_kind_ == "proba"
    assert fitted["al_minirocket"].score_kind_ == "decision"
    assert fitted["dtw_1nn"].score_kind_ == "decision"


def test_dtw_decision_is_minus_the_nearest_distance_of_each_class(fitted, data):
    _, test = data
    dtw = fitted["dtw_1nn"].recognizer_
    scores = dtw.decision_function(test)
    assert (scores <= 0).all()
    np.testing.assert_array_equal(dtw.classes_[scores.argmax(axis=1)], dtw.predict(test))


def test_bad_trajectories_are_reported_and_the_rest_classified(fitted, data, tmp_path):
    _, test = data
    back = load_model_folder(save_model(fitted["recommended"], tmp_path / "m"))
    positions = [p.copy() for p in test.positions]
    positions[2][5, 1] = np.nan
    positions[4] = positions[4][:1]
    result = back.predict_trajectories(positions)
    assert list(np.flatnonzero(~result.valid)) == [2, 4]
    assert result.labels[2] is None and np.isnan(result.scores[2]).all()
    good = [i for i in range(len(positions)) if i not in (2, 4)]
    expected = back.recognizer_.predict([positions[i] for i in good])
    np.testing.assert_array_equal(result.labels[good].astype(str), expected)
    with pytest.raises(ModelError, match="12-dimensional"):
        back.predict_trajectories([p[:, :6] for p in positions])


def test_tampered_or_unknown_recognizer_files_are_refused(fitted, tmp_path):
    folder = save_model(fitted["al_minirocket"], tmp_path / "m")
    arrays = folder / "recognizer.npz"
    data = bytearray(arrays.read_bytes())
    data[-40] ^= 1
    arrays.write_bytes(bytes(data))
    with pytest.raises(ModelError, match="sha256|modified"):
        load_model_folder(folder)
    folder = save_model(fitted["al_minirocket"], tmp_path / "m2")
    manifest = json.loads((folder / MODEL_FILE).read_text())
    manifest["recognizer"]["steps"][1][1]["type"] = "rocket9000"
    manifest.pop("content_sha256")
    manifest["content_sha256"] = manifest_digest(manifest)
    (folder / MODEL_FILE).write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match="rocket9000"):
        load_model_folder(folder)


class NearestMean(ClassifierMixin, BaseEstimator):
    """A classifier of this test module: no writer is registered for it."""

    def fit(self, X, y):
        X = np.asarray(X)
        self.classes_ = np.unique(y)
        self.means_ = np.stack([X[np.asarray(y) == c].mean(axis=0) for c in self.classes_])
        return self

    def decision_function(self, X):
        return -np.linalg.norm(np.asarray(X)[:, None] - self.means_[None], axis=2)

    def predict(self, X):
        return self.classes_[self.decision_function(X).argmax(axis=1)]


def test_a_component_without_a_writer_is_refused_before_any_file(data, tmp_path):
    from sklearn.pipeline import Pipeline

    from aldmp_torch.features.views import ArcLengthResampler

    train, _ = data
    odd = Pipeline(
        [("resample", ArcLengthResampler(n_samples=8, flatten=True)), ("mean", NearestMean())]
    ).fit(train, train.labels)
    with pytest.raises(ConfigError, match="NearestMean.*no writer"):
        save_model(RecognizerModel.from_fitted(odd, n_dims=12), tmp_path / "odd")
    assert not (tmp_path / "odd").exists()
    assert {"pipeline", "arc_length_resampler", "minirocket", "view_ensemble", "sklearn"} <= set(
        component_types()
    )
    with pytest.raises(ConfigError, match="no writer"):
        encode_component(object(), Writer())


def test_ensemble_with_an_aldmp_weights_view_round_trips(data, tmp_path):
    # a view on AL-DMP weights + an SVM (issue 12, item 4): a registered feature transformer and
    # scikit-learn estimators (skops, trusted types only) are components too
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    from aldmp_torch.features import ALDMPFeatures
    from aldmp_torch.recognition import ViewEnsembleClassifier

    train, test = data
    weights_view = Pipeline(
        [
            ("features", ALDMPFeatures(n_basis=6)),
            ("scale", StandardScaler()),
            ("svm", SVC(decision_function_shape="ovr")),
        ]
    )
    from aldmp_torch.recognition import TorchLogisticRegression

    torch_view = Pipeline(
        [("features", ALDMPFeatures(n_basis=6)), ("logreg", TorchLogisticRegression(max_iter=50))]
    )
    views = [
        ("path", arc_length_classifier("minirocket", n_kernels=84)),
        ("aldmp", weights_view),
        ("torch", torch_view),
    ]
    model = RecognizerModel(ViewEnsembleClassifier(views, cv=2)).fit(train)
    back = load_model_folder(save_model(model, tmp_path / "m"))
    pd.testing.assert_frame_equal(
        model.predict_trajectories(test).to_frame(),
        back.predict_trajectories(test).to_frame(),
        check_exact=True,
    )
    node = json.loads((tmp_path / "m" / MODEL_FILE).read_text())["recognizer"]
    kinds = [step[1]["type"] for step in node["views"][1]["steps"]]
    assert kinds == ["feature_transformer", "sklearn", "sklearn"]
    assert [step[1]["type"] for step in node["views"][2]["steps"]] == [
        "feature_transformer",
        "torch_logreg",
    ]


def test_aldmp_predict_and_aldmp_export_on_a_saved_recognizer(fitted, data, tmp_path, capsys):
    from aldmp_torch.export.predict import main as predict_main
    from aldmp_torch.export.standalone import main as export_main

    _, test = data
    model = fitted["recommended"]
    folder = save_model(model, tmp_path / "model")
    frame = pd.DataFrame(test.to_long_columns()).drop(columns=["subject"], errors="ignore")
    frame.to_csv(tmp_path / "test.csv", index=False)
    out = tmp_path / "pred.csv"
    assert (
        predict_main([str(tmp_path / "test.csv"), "--model", str(folder), "--output", str(out)])
        == 0
    )
    pred = pd.read_csv(out)
    np.testing.assert_array_equal(pred["label"].astype(str), model.recognizer_.predict(test))
    capsys.readouterr()
    assert export_main([str(folder), str(tmp_path / "export")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "no ONNX graph" in err[0]
    assert "aldmp-predict" in err[0]
    assert not (tmp_path / "export").exists()


def test_saved_cnn_on_cuda_loads_on_the_cpu(fitted, tmp_path):
    folder = save_model(fitted["al_cnn"], tmp_path / "m")
    manifest = json.loads((folder / MODEL_FILE).read_text())
    manifest["recognizer"]["steps"][1][1]["params"]["device"] = "cuda"
    manifest.pop("content_sha256")
    manifest["content_sha256"] = manifest_digest(manifest)
    (folder / MODEL_FILE).write_text(json.dumps(manifest))
    back = load_model_folder(folder)
    import torch

    expected = "cuda" if torch.cuda.is_available() else "cpu"
    assert back.recognizer_.steps[1][1].device == expected
    assert Path(folder).is_dir()


def test_ensemble_labels_and_probabilities_from_one_pass(fitted, data):
    _, test = data
    for name in ("recommended", "stacked"):
        est = fitted[name].recognizer_
        labels, proba = est.predict_with_proba(test)
        np.testing.assert_array_equal(labels, est.predict(test))
        np.testing.assert_array_equal(proba, est.predict_proba(test))


def test_recognizer_names_and_tags(fitted):
    from aldmp_torch.export.model_file import describe, model_tags
    from aldmp_torch.recognition.recognizer_model import recognizer_name

    al = fitted["al_minirocket"]
    assert recognizer_name(al.recognizer_) == "Pipeline(ArcLengthResampler, MiniRocketClassifier)"
    ensemble = fitted["recommended"].recognizer_
    assert recognizer_name(ensemble) == f"ViewEnsembleClassifier({', '.join(ensemble.selected_)})"
    tags = model_tags(al)
    assert tags["aldmp.recognizer"].startswith("Pipeline(") and "aldmp.features.class" not in tags
    assert tags["aldmp.input.coord_names"] == json.dumps(NAMES)
    assert describe(al)["recognizer"] == tags["aldmp.recognizer"]
