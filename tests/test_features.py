"""Tests of the scikit-learn feature transformers."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from sklearn.utils.estimator_checks import parametrize_with_checks

from aldmp_torch.errors import ConfigError, InvalidTrajectoryError, ShapeError
from aldmp_torch.features import ALDMPFeatures, BSplineFeatures, DMPFeatures

TRANSFORMERS = [ALDMPFeatures, DMPFeatures, BSplineFeatures]


def _random_walks(n=12, seed=0, d=3, lo=25, hi=60):
    rng = np.random.default_rng(seed)
    return [np.cumsum(rng.normal(size=(int(rng.integers(lo, hi)), d)), 0) for _ in range(n)]


def _curve(n_samples=120, scale=1.0, offset=0.0):
    u = np.linspace(0, 1, n_samples)
    p = 10 * u**3 - 15 * u**4 + 6 * u**5
    return scale * np.stack([p, np.sin(np.pi * p), 0.3 * p**2], -1) + offset


@pytest.mark.parametrize("cls", TRANSFORMERS)
def test_shapes_and_names(cls):
    X = _random_walks()
    f = cls().fit(X)
    F = f.transform(X)
    assert F.shape == (len(X), 3 * 20)
    assert F.dtype == np.float64
    names = f.get_feature_names_out()
    assert len(names) == F.shape[1] and len(set(names)) == len(names)
    assert np.isfinite(F).all()


def test_extra_descriptors_and_names():
    X = _random_walks()
    f = ALDMPFeatures(n_basis=10, n_speed_basis=5, extra=("speed", "length", "displacement")).fit(X)
    F = f.transform(X)
    assert F.shape == (len(X), 3 * 10 + 5 + 1 + 3)
    names = list(f.get_feature_names_out())
    assert names[30:35] == [f"v_{i:02d}" for i in range(5)] and names[35] == "L"
    # The length column is the path length of each trajectory.
    lengths = [np.linalg.norm(np.diff(x, axis=0), axis=1).sum() for x in X]
    np.testing.assert_allclose(F[:, 35], lengths, rtol=1e-4)


@pytest.mark.parametrize("cls", TRANSFORMERS)
def test_list_equals_3d_array_equals_one_at_a_time(cls):
    X = np.stack([x[:25] for x in _random_walks()])
    f = cls(dtype="float64").fit(X)
    a = f.transform(X)
    b = f.transform(list(X))
    c = np.concatenate([f.transform(X[i : i + 1]) for i in range(len(X))])
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(a, c, rtol=1e-12, atol=1e-10)


@pytest.mark.parametrize("cls", TRANSFORMERS)
def test_ragged_list_equals_individual_trajectories(cls):
    X = _random_walks()
    f = cls(dtype="float64").fit(X)
    a = f.transform(X)
    c = np.concatenate([f.transform([x]) for x in X])
    np.testing.assert_allclose(a, c, rtol=1e-10, atol=1e-8)


@pytest.mark.parametrize("cls", TRANSFORMERS)
def test_float32_close_to_float64(cls):
    X = [_curve(150, scale=s) for s in (0.5, 1.0, 2.0)]
    a = cls(dtype="float32").fit(X).transform(X)
    b = cls(dtype="float64").fit(X).transform(X)
    np.testing.assert_allclose(a, b, rtol=2e-3, atol=2e-3 * np.abs(b).max())


def test_chunking_does_not_change_results():
    X = _random_walks(n=25)
    a = ALDMPFeatures(dtype="float64").fit_transform(X)
    b = ALDMPFeatures(dtype="float64", chunk_size=4, progress=True).fit_transform(X)
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-10)


def test_aldmp_features_are_scale_and_translation_invariant_by_default():
    base = _curve()
    X = [base, 3.0 * base + 5.0]
    F = ALDMPFeatures(dtype="float64").fit_transform(X)
    np.testing.assert_allclose(F[0], F[1], rtol=1e-6, atol=1e-6 * np.abs(F[0]).max())


def test_bspline_translation_normalisation():
    base = _curve()
    X = [base, base + 2.0]
    plain = BSplineFeatures(dtype="float64").fit_transform(X)
    assert not np.allclose(plain[0], plain[1])
    norm = BSplineFeatures(dtype="float64", normalize="translation").fit_transform(X)
    # Equal up to the ridge term (1e-8 relative), which shrinks control points towards 0.
    np.testing.assert_allclose(norm[0], norm[1], atol=1e-6)


def test_timestamps_of_trajectory_set_are_used():
    from aldmp_torch.datasets import TrajectorySet

    y = _curve(100)
    t_uniform = np.linspace(0, 1, 100)
    t_warped = t_uniform**2  # same samples, different timing
    ts = TrajectorySet([y, y], [t_uniform, t_warped])
    dmp = DMPFeatures(dtype="float64").fit(ts).transform(ts)
    assert np.linalg.norm(dmp[0] - dmp[1]) > 0.1 * np.linalg.norm(dmp[0])
    aldmp = ALDMPFeatures(dtype="float64").fit(ts).transform(ts)
    np.testing.assert_allclose(aldmp[0], aldmp[1], rtol=1e-9, atol=1e-9)


def test_bad_trajectory_policy():
    X = _random_walks(n=5)
    X[2] = X[2].copy()
    X[2][4] = np.nan
    f = ALDMPFeatures().fit(X[:2])
    with pytest.raises(InvalidTrajectoryError, match="index 2"):
        f.transform(X)
    g = ALDMPFeatures(on_error="nan").fit(X[:2])
    with pytest.warns(UserWarning, match="index 2"):
        F = g.transform(X)
    assert np.isnan(F[2]).all() and np.isfinite(np.delete(F, 2, axis=0)).all()
    good = ALDMPFeatures().fit(X[:2]).transform([X[i] for i in (0, 1, 3, 4)])
    np.testing.assert_allclose(np.delete(F, 2, axis=0), good, rtol=1e-6)
    _, valid, problems = g.extract(X)
    assert valid.tolist() == [True, True, False, True, True]
    assert problems[0].index == 2 and problems[0].sample == 4


def test_configuration_errors():
    X = _random_walks(n=3)
    with pytest.raises(ConfigError, match="scaling"):
        ALDMPFeatures(scaling="bogus").fit(X)
    with pytest.raises(ConfigError, match="extra"):
        ALDMPFeatures(extra=("nope",)).fit(X)
    with pytest.raises(ConfigError, match="normalize"):
        DMPFeatures(normalize="x").fit(X)
    with pytest.raises(ShapeError, match="dimensions"):
        ALDMPFeatures().fit(X).transform([x[:, :2] for x in X])
    with pytest.raises(ShapeError):
        ALDMPFeatures().fit(np.zeros((3, 4, 2, 1)))


def test_device_follows_parameter():
    if not torch.cuda.is_available():
        pytest.skip("no CUDA device")
    X = _random_walks()
    a = ALDMPFeatures(dtype="float64").fit_transform(X)
    b = ALDMPFeatures(dtype="float64", device="cuda").fit_transform(X)
    np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-8)


# scikit-learn's common checks feed 2-D tabular data; the transformers read an (n, T) array as n
# one-dimensional trajectories of T samples. The checks below assume tabular semantics or feed
# random rows that are not regular curves (AL-DMP rejects them by design); the properties they
# guard (subset/order invariance, dtype handling) are tested on real trajectories above.
_NOT_TABULAR = {
    "check_n_features_in": "features are defined per trajectory; there is no n_features_in_",
    "check_n_features_in_after_fitting": "features are defined per trajectory",
    "check_fit2d_predict1d": "a 1-D input is one trajectory, not a row",
    "check_transformer_data_not_an_array": "inputs are arrays, lists or TrajectorySets",
    "check_fit_idempotent": "feeds 2-sample trajectories, rejected as too short",
}
_RANDOM_ROWS = "random tabular rows contain non-regular curves, rejected by on_error='raise'"
_EXPECTED = {
    "ALDMPFeatures": {
        **_NOT_TABULAR,
        **{
            name: _RANDOM_ROWS
            for name in (
                "check_dict_unchanged",
                "check_estimators_dtypes",
                "check_f_contiguous_array_estimator",
                "check_methods_sample_order_invariance",
                "check_methods_subset_invariance",
                "check_transformer_general",
                "check_transformer_preserve_dtypes",
                "check_fit_score_takes_y",
            )
        },
    },
    "DMPFeatures": {**_NOT_TABULAR, "check_estimators_dtypes": _RANDOM_ROWS},
    "BSplineFeatures": dict(_NOT_TABULAR),
}


def _expected_failed(estimator):
    return _EXPECTED[type(estimator).__name__]


@parametrize_with_checks(
    [
        ALDMPFeatures(dtype="float64"),
        DMPFeatures(dtype="float64"),
        BSplineFeatures(dtype="float64"),
    ],
    expected_failed_checks=_expected_failed,
)
def test_sklearn_compatible(estimator, check):
    check(estimator)
