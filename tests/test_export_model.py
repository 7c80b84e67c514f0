"""TrajectoryClassifier (raw trajectories in, labels and scores out) and pickle-free save / load."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import export_samples
import numpy as np
import pytest
from export_samples import CLASSES, long_frame

from aldmp_torch.datasets import TrajectorySet
from aldmp_torch.errors import ConfigError, InvalidTrajectoryError, ModelError
from aldmp_torch.export import TrajectoryClassifier, feature_spec
from aldmp_torch.export.mlflow_model import MODEL_FILE, load_model, save_model
from aldmp_torch.export.runtime import manifest_digest, sha256_file
from aldmp_torch.features import ALDMPFeatures, BSplineFeatures, DMPFeatures
from aldmp_torch.recognition import make_classifier


def tiny_set(n_per_class: int = 10, seed: int = 0, d: int = 2) -> TrajectorySet:
    """The shared set with hand coordinates in metres."""
    return export_samples.tiny_set(
        n_per_class,
        seed,
        d=d,
        names=["hand_x", "hand_y", "hand_z"][:d],
        z_slope=0.1,
        metadata={"units": "m"},
    )


@pytest.fixture(scope="module")
def train():
    return tiny_set()


@pytest.fixture(scope="module")
def test_set():
    return tiny_set(seed=1)


@pytest.fixture(scope="module")
def svm_model(train):
    return TrajectoryClassifier(DMPFeatures(n_basis=6), make_classifier("linear_svm")).fit(train)


# --------------------------------------------------------------------------------------------
# the estimator
# --------------------------------------------------------------------------------------------


def test_fit_records_input_and_features(svm_model, test_set):
    m = svm_model
    assert list(m.classes_) == sorted(CLASSES)
    assert m.n_dims_ == 2 and m.coord_names_ == ["hand_x", "hand_y"]
    assert m.input_units_ == "m"
    assert m.feature_params_["class"] == "DMPFeatures"
    assert m.feature_params_["params"]["n_basis"] == 6
    assert m.n_features_ == 12
    assert m.score_kind_ == "decision"
    pred = m.predict(test_set)
    assert (pred == test_set.labels).mean() > 0.9
    scores = m.decision_function(test_set)
    assert scores.shape == (len(test_set), 3)
    # the class with the highest per-class score is the predicted one
    assert np.array_equal(m.classes_[np.argmax(scores, axis=1)], pred)
    assert not hasattr(m, "predict_proba")


@pytest.mark.parametrize(
    "features", [ALDMPFeatures(n_basis=5), DMPFeatures(n_basis=5), BSplineFeatures(n_basis=5)]
)
def test_inputs_list_array_and_frame_agree(train, test_set, features):
    m = TrajectoryClassifier(features, make_classifier("logreg_torch")).fit(train)
    ref = m.predict_trajectories(test_set)
    assert ref.valid.all() and ref.score_kind == "proba"
    np.testing.assert_allclose(ref.scores.sum(axis=1), 1.0)
    # list of arrays with timestamps == TrajectorySet
    as_list = m.predict_trajectories(
        list(test_set.positions), timestamps=list(test_set.timestamps), ids=test_set.ids
    )
    np.testing.assert_array_equal(as_list.labels, ref.labels)
    np.testing.assert_allclose(as_list.scores, ref.scores, rtol=1e-12)
    # long-format DataFrame == TrajectorySet, one row per id in first-appearance order
    frame = m.predict_trajectories(long_frame(test_set))
    assert list(frame.ids) == list(test_set.ids)
    np.testing.assert_allclose(frame.scores, ref.scores, rtol=1e-12)


def test_equal_length_array_input(train):
    m = TrajectoryClassifier(ALDMPFeatures(n_basis=5), make_classifier("linear_svm"))
    X = np.stack([p[:25] for p in train.positions])
    m.fit(X, train.labels)
    assert m.coord_names_ == ["x0", "x1"]
    assert m.predict(X).shape == (len(train),)


def test_bad_trajectory_is_reported_and_others_unchanged(svm_model, test_set):
    positions = list(test_set.positions)
    positions[4] = positions[4].copy()
    positions[4][3] = np.nan
    positions.insert(0, np.zeros((10, 2)))  # never moves
    ids = ["still", *test_set.ids]
    result = svm_model.predict_trajectories(positions, timestamps=None, ids=ids)
    assert not result.valid[0] and not result.valid[5]
    assert result.valid.sum() == len(ids) - 2
    assert {p.trajectory_id for p in result.problems} == {"still", test_set.ids[4]}
    assert result.labels[0] is None and np.isnan(result.scores[0]).all()
    alone = svm_model.predict_trajectories(list(test_set.positions[:4]), ids=test_set.ids[:4])
    np.testing.assert_array_equal(result.scores[1:5], alone.scores)
    frame = result.to_frame()
    assert frame.loc[0, "problem"] and not frame.loc[0, "valid"]
    with pytest.raises(InvalidTrajectoryError, match="zero-length"):
        svm_model.predict(positions)
    skip = TrajectoryClassifier(svm_model.features, svm_model.classifier, on_error="skip").fit(
        test_set
    )
    with pytest.warns(UserWarning, match="could not be classified"):
        labels = skip.predict(positions)
    assert labels[0] is None and labels[1] is not None


def test_training_skips_bad_trajectories_on_request(train):
    positions = [p.copy() for p in train.positions]
    positions[0][2] = np.nan
    bad = train.replace(positions=positions)
    with pytest.raises(InvalidTrajectoryError, match=train.ids[0]):
        TrajectoryClassifier(BSplineFeatures(n_basis=5)).fit(bad)
    with pytest.warns(UserWarning, match="left out"):
        m = TrajectoryClassifier(BSplineFeatures(n_basis=5), on_error="skip").fit(bad)
    assert [p.trajectory_id for p in m.skipped_] == [train.ids[0]]


def test_dimension_mismatch_is_a_model_error(svm_model):
    three_d = tiny_set(n_per_class=2, d=3)
    with pytest.raises(ModelError, match="2-dimensional"):
        svm_model.predict_trajectories(three_d)
    frame = long_frame(tiny_set(n_per_class=2)).drop(columns=["hand_y"])
    with pytest.raises(ModelError, match="hand_y"):
        svm_model.predict_trajectories(frame)


def test_only_library_feature_transformers(train):
    from sklearn.preprocessing import FunctionTransformer

    with pytest.raises(ConfigError, match="ALDMPFeatures"):
        feature_spec(FunctionTransformer())
    with pytest.raises(ConfigError):
        TrajectoryClassifier(FunctionTransformer()).fit(train)


def test_from_fitted_checks_the_feature_count(train):
    features = DMPFeatures(n_basis=6).fit(train)
    X = features.transform(train)
    clf = make_classifier("linear_svm").fit(X, train.labels)
    model = TrajectoryClassifier.from_fitted(features, clf, coord_names=train.coord_names)
    np.testing.assert_array_equal(model.predict(train), clf.predict(X))
    with pytest.raises(ModelError, match="features"):
        TrajectoryClassifier.from_fitted(DMPFeatures(n_basis=5), clf, n_dims=2)


# --------------------------------------------------------------------------------------------
# save / load
# --------------------------------------------------------------------------------------------

KINDS = {
    "linear_svm": ("linear_svm", {}),
    "rbf_svm_proba_grid": ("rbf_svm", {"with_proba": True, "grid": {"C": [1.0, 10.0]}, "cv": 3}),
    "logreg_torch": ("logreg_torch", {}),
    "mlp_torch": ("mlp_torch", {"hidden_layer_sizes": [8], "max_iter": 30}),
}


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_save_load_round_trip(train, test_set, tmp_path, kind):
    name, options = KINDS[kind]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TrajectoryClassifier(
            ALDMPFeatures(n_basis=5, extra=("length",)), make_classifier(name, **options)
        ).fit(train)
    folder = save_model(model, tmp_path / "m", metadata={"dataset": "tiny"})
    files = {p.name for p in folder.iterdir()}
    assert MODEL_FILE in files and not any(f.endswith((".pkl", ".pickle")) for f in files)
    loaded = load_model(folder)
    a, b = model.predict_trajectories(test_set), loaded.predict_trajectories(test_set)
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.scores, b.scores)
    assert loaded.feature_params_ == model.feature_params_
    assert loaded.score_kind_ == model.score_kind_
    assert loaded.manifest_["metadata"] == {"dataset": "tiny"}


def _rewrite(folder: Path, change) -> None:
    path = folder / MODEL_FILE
    manifest = json.loads(path.read_text())
    change(manifest)
    manifest.pop("content_sha256")
    manifest["content_sha256"] = manifest_digest(manifest)
    path.write_text(json.dumps(manifest))


def test_tampered_model_folders_are_refused(svm_model, tmp_path):
    folder = save_model(svm_model, tmp_path / "m")
    # a changed classifier file
    data = folder / "classifier.skops"
    original = data.read_bytes()
    data.write_bytes(original + b"\0")
    with pytest.raises(ModelError, match="modified"):
        load_model(folder)
    data.write_bytes(original)
    # an edited manifest (without recomputing its digest)
    manifest = json.loads((folder / MODEL_FILE).read_text())
    manifest["features"]["params"]["n_basis"] = 7
    (folder / MODEL_FILE).write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match="modified"):
        load_model(folder)


def test_classifier_files_outside_the_folder_or_unlisted_are_refused(svm_model, tmp_path):
    """Issue 11: the manifest's classifier.file is opened only inside the folder and listed."""
    outside = tmp_path / "stolen.skops"
    base = save_model(svm_model, tmp_path / "base")
    outside.write_bytes((base / "classifier.skops").read_bytes())
    digest = sha256_file(outside)
    cases = {
        "absolute": (str(outside), "not inside the model folder"),
        "dotdot": ("../stolen.skops", "not inside the model folder"),
    }
    for name, (target, message) in cases.items():
        folder = save_model(svm_model, tmp_path / name)

        def change(m, target=target):
            m["classifier"]["file"] = target
            m["files"][target] = digest

        _rewrite(folder, change)
        with pytest.raises(ModelError, match=message) as info:
            load_model(folder)
        assert "tampered" in str(info.value)
    # listed nowhere: a file in the folder that the manifest does not vouch for
    folder = save_model(svm_model, tmp_path / "unlisted")
    (folder / "other.skops").write_bytes((folder / "classifier.skops").read_bytes())
    _rewrite(folder, lambda m: m["classifier"].update(file="other.skops"))
    with pytest.raises(ModelError, match="not listed with a checksum"):
        load_model(folder)
    # swapped: another model's classifier under the listed name
    other = save_model(svm_model, tmp_path / "other")
    folder = save_model(svm_model, tmp_path / "swapped")
    data = (other / "classifier.skops").read_bytes()
    (folder / "classifier.skops").write_bytes(data + b"\0")
    with pytest.raises(ModelError, match="modified"):
        load_model(folder)


def test_mlflow_data_folder_must_be_inside(svm_model, tmp_path):
    import yaml

    save_model(svm_model, tmp_path / "outside_model")
    mlflow_dir = tmp_path / "mlflow_model"
    mlflow_dir.mkdir()
    conf = {
        "flavors": {
            "python_function": {
                "loader_module": "aldmp_torch.export.mlflow_model",
                "data": "../outside_model",
            }
        }
    }
    (mlflow_dir / "MLmodel").write_text(yaml.safe_dump(conf))
    with pytest.raises(ModelError, match="not inside the MLflow model"):
        load_model(mlflow_dir)


def test_skops_file_with_foreign_types_is_refused(svm_model, tmp_path):
    import skops.io as sio
    from sklearn.preprocessing import FunctionTransformer

    folder = save_model(svm_model, tmp_path / "m")
    # an attacker who replaces the classifier and recomputes every checksum
    sio.dump(FunctionTransformer(func=print), folder / "classifier.skops")
    digest = sha256_file(folder / "classifier.skops")
    _rewrite(folder, lambda m: m["files"].update({"classifier.skops": digest}))
    with pytest.raises(ModelError, match="builtins.print"):
        load_model(folder)


def test_unknown_feature_parameters_are_a_model_error(svm_model, tmp_path):
    folder = save_model(svm_model, tmp_path / "m")
    _rewrite(folder, lambda m: m["features"]["params"].update({"warp_mode": "future"}))
    with pytest.raises(ModelError, match="warp_mode"):
        load_model(folder)
    folder2 = save_model(svm_model, tmp_path / "m2")
    _rewrite(folder2, lambda m: m["features"]["params"].update({"n_basis": 7}))
    with pytest.raises(ModelError, match="features"):
        load_model(folder2)
    folder3 = save_model(svm_model, tmp_path / "m3")
    _rewrite(folder3, lambda m: m.update({"format_version": 99}))
    with pytest.raises(ModelError, match="newer"):
        load_model(folder3)


def test_save_refuses_a_non_empty_folder(svm_model, tmp_path):
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "x").write_text("x")
    with pytest.raises(ConfigError, match="not empty"):
        save_model(svm_model, tmp_path / "m")
    with pytest.raises(ModelError, match="no aldmp_torch model"):
        load_model(tmp_path / "m")
