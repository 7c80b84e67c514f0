"""Tests of aldmp_torch.recognition.classifiers: torch estimators, safe meta-estimators, factory."""

from __future__ import annotations

import pickle
import warnings

import numpy as np
import pytest
import torch
from sklearn.datasets import load_iris, make_blobs, make_circles
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import Pipeline
from sklearn.utils.estimator_checks import parametrize_with_checks

from aldmp_torch.errors import ConfigError, DataError
from aldmp_torch.recognition.classifiers import (
    CLASSIFIER_KINDS,
    SafeCalibratedClassifierCV,
    SafeGridSearchCV,
    TorchLogisticRegression,
    TorchMLPClassifier,
    make_classifier,
    resolve_device,
    resolve_dtype,
)

DTYPES = ["float32", "float64"]


@parametrize_with_checks(
    [
        TorchLogisticRegression(max_iter=50, random_state=0),
        TorchMLPClassifier(
            hidden_layer_sizes=(16,), max_iter=40, learning_rate=0.02, random_state=0
        ),
        TorchMLPClassifier(
            hidden_layer_sizes=(16, 8),
            dropout=0.1,
            early_stopping=True,
            max_iter=40,
            learning_rate=0.02,
            random_state=0,
        ),
    ]
)
def test_sklearn_estimator_checks(estimator, check):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        check(estimator)


def _iris():
    X, y = load_iris(return_X_y=True)
    return X, y


def test_logreg_matches_sklearn_objective():
    """Same objective as sklearn's multinomial LogisticRegression with C = 1 / (alpha n)."""
    X, y = _iris()
    alpha = 1e-2
    ours = TorchLogisticRegression(alpha=alpha, standardize=False, max_iter=500, tol=1e-10)
    ours.fit(X, y)
    ref = LogisticRegression(C=1.0 / (alpha * X.shape[0]), tol=1e-10, max_iter=5000).fit(X, y)
    np.testing.assert_allclose(ours.predict_proba(X), ref.predict_proba(X), atol=2e-4)
    # sklearn's multinomial coefficients are determined up to a shift shared by the classes;
    # the L2 penalty fixes it at zero mean, as in ours.
    np.testing.assert_allclose(ours.coef_, ref.coef_, atol=5e-3)


def test_logreg_standardisation_is_folded_into_coef():
    X, y = _iris()
    X = X * np.array([1.0, 100.0, 0.01, 10.0]) + 5.0
    model = TorchLogisticRegression(alpha=1e-3).fit(X, y)
    logits = X @ model.coef_.T + model.intercept_
    np.testing.assert_allclose(model.decision_function(X), logits, rtol=1e-10, atol=1e-10)
    Xs = (X - X.mean(0)) / X.std(0)
    plain = TorchLogisticRegression(alpha=1e-3, standardize=False).fit(Xs, y)
    np.testing.assert_allclose(model.predict_proba(X), plain.predict_proba(Xs), atol=1e-6)


@pytest.mark.parametrize("dtype", DTYPES)
def test_logreg_float32_and_float64_agree(dtype):
    X, y = _iris()
    model = TorchLogisticRegression(alpha=1e-3, dtype=dtype, tol=1e-5).fit(X, y)
    ref = TorchLogisticRegression(alpha=1e-3, dtype="float64", tol=1e-5).fit(X, y)
    assert model.coef_.dtype == np.float64
    assert model.score(X, y) > 0.95
    np.testing.assert_allclose(model.predict_proba(X), ref.predict_proba(X), atol=1e-3)


@pytest.mark.parametrize("dtype", DTYPES)
def test_mlp_trains_in_both_precisions(dtype):
    """Stochastic training drifts apart in float32, but both precisions learn the same classes."""
    X, y = _iris()
    params = {"random_state": 3, "max_iter": 300, "learning_rate": 0.01}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        model = TorchMLPClassifier(dtype=dtype, **params).fit(X, y)
        ref = TorchMLPClassifier(dtype="float64", **params).fit(X, y)
    assert model.score(X, y) > 0.93
    assert np.mean(model.predict(X) == ref.predict(X)) > 0.95
    again = TorchMLPClassifier(dtype=dtype, **params)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        again.fit(X, y)
    np.testing.assert_array_equal(again.predict_proba(X), model.predict_proba(X))


def test_mlp_seed_determinism_and_seed_effect():
    X, y = make_circles(200, noise=0.05, factor=0.5, random_state=0)
    params = {"hidden_layer_sizes": (32, 16), "dropout": 0.2, "max_iter": 30}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        a = TorchMLPClassifier(random_state=7, **params).fit(X, y)
        b = TorchMLPClassifier(random_state=7, **params).fit(X, y)
        c = TorchMLPClassifier(random_state=8, **params).fit(X, y)
    for wa, wb in zip(a.coefs_, b.coefs_, strict=True):
        np.testing.assert_array_equal(wa, wb)
    assert not np.allclose(a.coefs_[0], c.coefs_[0])


def test_mlp_learns_nonlinear_boundary_logreg_cannot():
    X, y = make_circles(300, noise=0.05, factor=0.4, random_state=1)
    mlp = TorchMLPClassifier(
        hidden_layer_sizes=(32,), learning_rate=0.01, max_iter=300, random_state=0
    ).fit(X, y)
    lin = TorchLogisticRegression().fit(X, y)
    assert mlp.score(X, y) > 0.95
    assert lin.score(X, y) < 0.75


def test_mlp_early_stopping_stops_and_keeps_best():
    X, y = make_blobs(300, centers=3, cluster_std=0.6, random_state=0)
    model = TorchMLPClassifier(
        early_stopping=True, learning_rate=0.01, max_iter=500, n_iter_no_change=5, random_state=0
    ).fit(X, y)
    assert model.n_iter_ < 500
    assert len(model.validation_loss_curve_) == model.n_iter_ == len(model.loss_curve_)
    assert model.best_loss_ == pytest.approx(min(model.validation_loss_curve_))
    assert model.score(X, y) > 0.95


def test_logreg_adam_close_to_lbfgs():
    X, y = _iris()
    a = TorchLogisticRegression(alpha=1e-2).fit(X, y)
    b = TorchLogisticRegression(
        alpha=1e-2, solver="adam", learning_rate=0.1, max_iter=1000, tol=1e-9, n_iter_no_change=50
    ).fit(X, y)
    assert b.loss_ == pytest.approx(a.loss_, rel=1e-3)
    np.testing.assert_allclose(a.predict_proba(X), b.predict_proba(X), atol=2e-2)


@pytest.mark.parametrize("cls", [TorchLogisticRegression, TorchMLPClassifier])
@pytest.mark.parametrize(
    "labels",
    [
        np.array(["walk", "run", "jump"]),
        np.array([30, -1, 7]),
        np.array(["x", "y", "z"], dtype=object),
    ],
)
def test_any_label_type_and_binary_decision(cls, labels):
    X, yi = make_blobs(90, centers=3, random_state=2)
    y = labels[yi]
    params = {"learning_rate": 0.05} if cls is TorchMLPClassifier else {}
    model = cls(random_state=0, max_iter=100, **params).fit(X, y)
    assert model.classes_.dtype == y.dtype
    assert set(model.predict(X)) <= set(labels)
    assert model.decision_function(X).shape == (90, 3)
    binary = cls(random_state=0, max_iter=100, **params).fit(X[yi < 2], y[yi < 2])
    dec = binary.decision_function(X[yi < 2])
    assert dec.shape == (int((yi < 2).sum()),)
    np.testing.assert_array_equal(binary.classes_[(dec > 0).astype(int)], binary.predict(X[yi < 2]))


def test_fitted_model_pickles():
    X, y = _iris()
    model = TorchMLPClassifier(max_iter=50, random_state=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        model.fit(X, y)
    clone = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(clone.predict_proba(X), model.predict_proba(X))


def test_bad_parameters_and_data_raise_project_errors():
    X, y = _iris()
    with pytest.raises(ConfigError, match="solver"):
        TorchLogisticRegression(solver="sgd").fit(X, y)
    with pytest.raises(ConfigError, match="dropout"):
        TorchMLPClassifier(dropout=1.0).fit(X, y)
    with pytest.raises(ConfigError, match="hidden_layer_sizes"):
        TorchMLPClassifier(hidden_layer_sizes=[]).fit(X, y)
    with pytest.raises(ConfigError, match="dtype"):
        TorchLogisticRegression(dtype="int8").fit(X, y)
    with pytest.raises(ConfigError, match="device"):
        TorchLogisticRegression(device="tpu").fit(X, y)
    with pytest.raises(DataError, match="one class"):
        TorchLogisticRegression().fit(X[:10], y[:10])


def test_resolve_device_and_dtype():
    assert resolve_device("cpu").type == "cpu"
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    if not torch.cuda.is_available():
        with pytest.raises(ConfigError, match="CUDA is not available"):
            resolve_device("cuda")
    assert resolve_dtype("float32") is torch.float32
    assert resolve_dtype(np.float64) is torch.float64
    assert resolve_dtype(torch.float32) is torch.float32


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("cls", [TorchLogisticRegression, TorchMLPClassifier])
def test_cuda_matches_cpu(cls):
    X, y = _iris()
    cpu = cls(random_state=0, max_iter=100).fit(X, y)
    gpu = cls(random_state=0, max_iter=100, device="cuda").fit(X, y)
    np.testing.assert_allclose(gpu.predict_proba(X), cpu.predict_proba(X), atol=1e-4)


# --------------------------------------------------------------------------------------------
# factory and meta-estimators
# --------------------------------------------------------------------------------------------


def _features(n_per_class=12, n_classes=4, seed=0):
    X, y = make_blobs(
        n_per_class * n_classes, centers=n_classes, n_features=6, cluster_std=1.5, random_state=seed
    )
    return X, np.array([f"class {c}" for c in y])


@pytest.mark.parametrize("kind", CLASSIFIER_KINDS)
def test_make_classifier_every_kind_learns(kind):
    X, y = _features()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        model = make_classifier(kind, random_state=0).fit(X, y)
    assert model.score(X, y) > 0.9
    assert list(model.classes_) == sorted(set(y))


def test_svms_are_scaled_one_vs_one():
    model = make_classifier("linear_svm", C=0.5)
    assert isinstance(model, Pipeline)
    assert [name for name, _ in model.steps] == ["scaler", "svc"]
    svc = model.named_steps["svc"]
    assert (svc.kernel, svc.C, svc.decision_function_shape) == ("linear", 0.5, "ovo")
    rbf = make_classifier("rbf_svm", scale=False).named_steps["svc"]
    assert (rbf.kernel, rbf.gamma) == ("rbf", "scale")
    X, y = _features(n_classes=4)
    assert model.fit(X, y).decision_function(X).shape == (len(y), 6)  # 4 * 3 / 2 pairs


def test_unknown_kind_and_parameter():
    with pytest.raises(ConfigError, match="linear_svm, rbf_svm, logreg_torch, mlp_torch"):
        make_classifier("random_forest")
    with pytest.raises(ConfigError, match="no parameter 'hidden'.*hidden_layer_sizes"):
        make_classifier("mlp_torch", hidden=(3,))
    with pytest.raises(ConfigError, match="no parameter 'Cc'"):
        make_classifier("linear_svm", grid={"Cc": [1, 2]})


def test_grid_search_on_training_part():
    X, y = _features(n_per_class=10)
    model = make_classifier("rbf_svm", grid={"C": [0.01, 1.0, 100.0]}, cv=3)
    assert isinstance(model, SafeGridSearchCV)
    model.fit(X, y)
    assert model.n_splits_ == 3
    assert set(model.best_params_) == {"svc__C"}
    assert model.estimator_.named_steps["svc"].C == model.best_params_["svc__C"]
    assert len(model.cv_results_["params"]) == 3


def test_grid_search_over_torch_parameters():
    X, y = _features(n_per_class=8)
    model = make_classifier("logreg_torch", grid={"alpha": [1e-4, 10.0]}, cv=2).fit(X, y)
    assert set(model.best_params_) == {"alpha"}
    assert model.estimator_.alpha == model.best_params_["alpha"]
    assert model.predict_proba(X).shape == (len(y), 4)


def test_grid_search_reduces_folds_or_skips_for_tiny_classes():
    X, y = _features(n_per_class=6)
    keep = np.r_[np.flatnonzero(y == "class 0")[:2], np.flatnonzero(y != "class 0")]
    with pytest.warns(UserWarning, match="using 2 folds instead of 5"):
        model = make_classifier("linear_svm", grid={"C": [0.1, 1.0]}).fit(X[keep], y[keep])
    assert model.n_splits_ == 2
    keep = np.r_[np.flatnonzero(y == "class 0")[:1], np.flatnonzero(y != "class 0")]
    with pytest.warns(UserWarning, match="skipping the grid search"):
        model = make_classifier("linear_svm", grid={"C": [0.1, 1.0]}).fit(X[keep], y[keep])
    assert model.n_splits_ == 0 and model.best_params_ == {}
    assert model.predict(X).shape == (len(y),)


def test_probabilities_by_calibration():
    X, y = _features(n_per_class=15)
    model = make_classifier("linear_svm", with_proba=True, cv=3)
    assert isinstance(model, SafeCalibratedClassifierCV)
    model.fit(X, y)
    p = model.predict_proba(X)
    assert model.calibrated_ and model.n_splits_ == 3
    assert p.shape == (len(y), 4)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert np.mean(model.classes_[p.argmax(1)] == y) > 0.9
    # torch classifiers have probabilities natively and are not wrapped
    assert isinstance(make_classifier("logreg_torch", with_proba=True), TorchLogisticRegression)


def test_calibration_falls_back_for_single_sample_class():
    X, y = _features(n_per_class=8)
    keep = np.r_[np.flatnonzero(y == "class 0")[:1], np.flatnonzero(y != "class 0")]
    model = make_classifier("rbf_svm", with_proba=True, grid={"C": [1.0, 10.0]})
    with warnings.catch_warnings(), pytest.warns(UserWarning, match="cannot be calibrated"):
        warnings.filterwarnings("ignore", message=".*skipping the grid search")
        model.fit(X[keep], y[keep])
    assert not model.calibrated_
    p = model.predict_proba(X)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    np.testing.assert_array_equal(model.classes_[p.argmax(1)], model.predict(X))


def test_torch_params_pass_through_factory():
    model = make_classifier(
        "mlp_torch", hidden_layer_sizes=[8, 4], device="cpu", dtype="float32", random_state=5
    )
    assert isinstance(model, TorchMLPClassifier)
    assert model.get_params()["hidden_layer_sizes"] == [8, 4]
    assert model.random_state == 5 and model.dtype == "float32"
    assert make_classifier("logreg_torch", scale=False).standardize is False


# --------------------------------------------------------------------------------------------
# any scikit-learn classifier by _target_
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "target,params",
    [
        ("sklearn.linear_model.SGDClassifier", {"alpha": 1e-3, "max_iter": 200}),
        ("sklearn.svm.LinearSVC", {"C": 0.5}),
    ],
)
def test_target_classifier_is_built_scaled_and_searched(target, params):
    X, y = make_blobs(n_samples=90, centers=3, n_features=5, random_state=0)
    searched = "C" if "SVC" in target else "alpha"
    clf = make_classifier(target, grid={searched: [0.1, 1.0]}, **params)
    clf.fit(X, y)
    assert clf.score(X, y) > 0.9
    pipe = clf.estimator_
    assert isinstance(pipe, Pipeline) and [n for n, _ in pipe.steps] == ["scaler", "clf"]
    assert type(pipe.named_steps["clf"]).__name__ == target.rsplit(".", 1)[1]
    chosen = pipe.named_steps["clf"].get_params()
    assert chosen[searched] in (0.1, 1.0)
    assert all(chosen[k] == v for k, v in params.items() if k != searched)
    proba = make_classifier(target, with_proba=True, scale=False, **params).fit(X, y)
    assert proba.predict_proba(X).shape == (90, 3)


@pytest.mark.parametrize(
    "target,params,match",
    [
        ("sklearn.linear_model.SGDClassifier", {"C": 1.0}, "no parameter 'C'"),
        ("sklearn.preprocessing.StandardScaler", {}, "is not a scikit-learn classifier"),
        ("sklearn.nowhere.Thing", {}, "cannot import"),
    ],
)
def test_target_classifier_errors(target, params, match):
    with pytest.raises(ConfigError, match=match):
        make_classifier(target, **params)


def test_calibrated_predictions_come_from_the_model_trained_on_all_data():
    # issue 12: with_proba used to predict with the argmax of fold models' calibrated scores
    X, y = _features(n_per_class=15)
    calibrated = make_classifier("rbf_svm", with_proba=True, cv=3).fit(X, y)
    plain = make_classifier("rbf_svm", with_proba=False).fit(X, y)
    Xq = X + np.random.default_rng(3).normal(scale=1.0, size=X.shape)
    np.testing.assert_array_equal(calibrated.predict(Xq), plain.predict(Xq))
    assert calibrated.full_estimator_ is calibrated.estimator_.calibrated_classifiers_[0].estimator
    with pytest.raises(ConfigError, match="ensemble=False"):
        SafeCalibratedClassifierCV(plain, ensemble=True).fit(X, y)


def test_inner_folds_are_grouped_by_subject_when_groups_are_given():
    X, y = _features(n_per_class=12)
    groups = np.arange(len(y)) % 4
    model = make_classifier("linear_svm", grid={"C": [0.1, 1.0]}, cv=5).fit(X, y, groups=groups)
    assert model.grouped_ and model.n_splits_ == 4
    # one inner fold a subject (GroupKFold), not 5 stratified folds
    assert "split3_test_score" in model.cv_results_
    assert "split4_test_score" not in model.cv_results_
    calibrated = make_classifier("linear_svm", with_proba=True, cv=3)
    calibrated.fit(X, y, groups=groups)
    assert calibrated.calibrated_ and calibrated.n_splits_ == 3


def test_groups_reach_the_grid_search_inside_the_calibration():
    # issue 12: with a grid and with_proba, the subjects reached the calibration folds but not
    # the inner grid search, which then used stratified folds that ignore subjects
    X, y = _features(n_per_class=12)
    groups = np.arange(len(y)) % 4
    model = make_classifier("linear_svm", grid={"C": [0.1, 1.0]}, with_proba=True, cv=3)
    model.fit(X, y, groups=groups)
    assert model.calibrated_ and model.n_splits_ == 3
    full = model.full_estimator_  # the grid search fitted on all data
    assert isinstance(full, SafeGridSearchCV)
    assert full.grouped_ and full.n_splits_ == 3  # 4 subjects, cv=3 -> 3 grouped folds
