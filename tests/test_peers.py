"""Tests of aldmp_torch.recognition.peers: DTW 1-NN and MiniRocket on raw ragged trajectories."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import torch

from aldmp_torch.errors import ConfigError, InvalidTrajectoryError
from aldmp_torch.recognition.peers import (
    DTW1NNClassifier,
    MiniRocketClassifier,
    as_trajectory_list,
    check_trajectories,
    normalize_trajectories,
    to_fixed_length,
)

pytest.importorskip("aeon")
pytest.importorskip("tslearn")

SHAPES = ("sine", "circle", "line")


def _shape(kind: str, u: np.ndarray) -> np.ndarray:
    if kind == "sine":
        return np.stack([u, np.sin(2 * np.pi * u), 0.3 * u], axis=1)
    if kind == "circle":
        return np.stack([np.cos(2 * np.pi * u), np.sin(2 * np.pi * u), 0.2 * np.sin(np.pi * u)], 1)
    return np.stack([u, 0.5 * u, -u], axis=1)


def shape_set(n_per_class: int, seed: int, offset: float = 0.0):
    """Noisy 3-D sine / circle / line trajectories, ragged (20-60 samples), randomly time-warped."""
    rng = np.random.default_rng(seed)
    X, y = [], []
    for i in range(n_per_class * len(SHAPES)):
        kind = SHAPES[i % len(SHAPES)]
        n = int(rng.integers(20, 61))
        u = np.linspace(0.0, 1.0, n) ** rng.uniform(0.6, 1.6)
        traj = _shape(kind, u) + rng.normal(0.0, 0.05, (n, 3)) + offset * rng.normal(size=3)
        X.append(traj)
        y.append(kind)
    return X, np.array(y)


@pytest.fixture(scope="module")
def shapes():
    return shape_set(10, seed=0), shape_set(10, seed=1)


def test_dtw_learns_ragged_shapes(shapes):
    (X, y), (Xt, yt) = shapes
    model = DTW1NNClassifier().fit(X, y)
    assert model.backend_ == "aeon"  # preferred when installed
    assert model.score(Xt, yt) > 0.9  # chance: 1/3
    assert model.fit_time_ >= 0.0 and model.predict_time_ > 0.0
    assert set(model.classes_) == set(SHAPES)


def test_dtw_backends_agree(shapes):
    """Same multivariate DTW in both libraries, so the same nearest neighbours (tslearn: ~15 s
    of numba compilation per process)."""
    (X, y), (Xt, yt) = shapes
    a = DTW1NNClassifier(backend="aeon").fit(X, y).predict(Xt)
    slow = DTW1NNClassifier(backend="tslearn").fit(X, y)
    b = slow.predict(Xt)
    np.testing.assert_array_equal(a, b)
    assert slow.model_ is not None and slow.predict_time_ > 0.0
    assert np.mean(b == yt) > 0.9


@pytest.mark.slow
def test_tslearn_sakoe_chiba_band(shapes):
    (X, y), (Xt, yt) = shapes
    banded = DTW1NNClassifier(window=0.2, backend="tslearn", resample=40).fit(X, y)
    assert banded.model_.metric_params["sakoe_chiba_radius"] == 8
    assert banded.score(Xt, yt) > 0.9


def test_dtw_window_and_resample(shapes):
    (X, y), (Xt, yt) = shapes
    banded = DTW1NNClassifier(window=0.2).fit(X, y)
    assert banded.score(Xt, yt) > 0.9
    resampled = DTW1NNClassifier(window=0.2, resample=40).fit(X, y)
    assert resampled.score(Xt, yt) > 0.9
    with pytest.raises(ConfigError, match="window"):
        DTW1NNClassifier(window=2.0).fit(X, y)
    with pytest.raises(ConfigError, match="resample"):
        DTW1NNClassifier(resample=1).fit(X, y)
    with pytest.raises(ConfigError, match="backend"):
        DTW1NNClassifier(backend="cuda").fit(X, y)


def test_start_normalisation_gives_translation_invariance(shapes):
    (X, y), (Xt, yt) = shapes
    far = [x + np.array([5.0, -3.0, 2.0]) for x in Xt]
    model = DTW1NNClassifier(normalize="start").fit(X, y)
    np.testing.assert_array_equal(model.predict(far), model.predict(Xt))
    assert model.score(far, yt) > 0.9
    raw = DTW1NNClassifier().fit(X, y)
    assert raw.score(far, yt) < 0.9  # without it, a shifted test set is lost


def test_minirocket_learns_ragged_shapes_and_is_seeded(shapes):
    (X, y), (Xt, yt) = shapes
    model = MiniRocketClassifier(n_kernels=840, random_state=0).fit(X, y)
    assert model.length_ == max(9, int(round(float(np.median([len(x) for x in X])))))  # issue 12
    assert model.score(Xt, yt) > 0.9
    assert model.fit_time_ > 0.0 and model.predict_time_ > 0.0
    again = MiniRocketClassifier(n_kernels=840, random_state=0).fit(X, y)
    np.testing.assert_array_equal(again.predict(Xt), model.predict(Xt))
    padded = MiniRocketClassifier(n_kernels=840, ragged="pad", length=64, random_state=0)
    assert padded.fit(X, y).score(Xt, yt) > 0.8
    with pytest.raises(ConfigError, match="length"):
        MiniRocketClassifier(length=5).fit(X, y)
    with pytest.raises(ConfigError, match="ragged"):
        MiniRocketClassifier(ragged="crop").fit(X, y)


def test_accepted_input_forms(shapes):
    (X, y), _ = shapes
    same = [x[:20] for x in X]
    as_array = np.stack(same)

    class Holder:  # a TrajectorySet-like object
        positions = same

    model = DTW1NNClassifier().fit(same, y)
    expected = model.predict(same)
    np.testing.assert_array_equal(model.predict(as_array), expected)
    np.testing.assert_array_equal(model.predict(Holder()), expected)
    np.testing.assert_array_equal(model.predict([torch.as_tensor(x) for x in same]), expected)
    np.testing.assert_array_equal(model.predict(torch.as_tensor(as_array)), expected)
    assert as_trajectory_list([np.arange(5.0)])[0].shape == (5, 1)
    with pytest.raises(Exception, match="3-D"):
        as_trajectory_list(np.zeros((4, 5)))


def test_integer_labels_round_trip(shapes):
    (X, y), (Xt, yt) = shapes
    codes = {"sine": 7, "circle": -2, "line": 40}
    yi = np.array([codes[v] for v in y])
    pred = DTW1NNClassifier().fit(X, yi).predict(Xt)
    assert pred.dtype == yi.dtype and set(pred) <= set(codes.values())


def test_bad_trajectories_raise_or_are_skipped(shapes):
    (X, y), (Xt, _) = shapes
    X = list(X)
    X[3] = X[3].copy()
    X[3][5, 1] = np.nan
    X[7] = X[7][:, :2]
    with pytest.raises(InvalidTrajectoryError) as info:
        DTW1NNClassifier().fit(X, y)
    assert [p.index for p in info.value.problems] == [3, 7]
    assert info.value.problems[0].sample == 5
    model = MiniRocketClassifier(n_kernels=840, on_error="skip", random_state=0).fit(X, y)
    assert [p.index for p in model.skipped_] == [3, 7]
    assert model.predict(Xt).shape == (len(Xt),)
    with pytest.raises(InvalidTrajectoryError, match="index 1"):
        model.predict([Xt[0], Xt[1][:, :2]])
    with pytest.raises(ConfigError, match="on_error"):
        DTW1NNClassifier(on_error="ignore").fit(X, y)


def test_missing_optional_dependency_is_named(shapes, monkeypatch):
    (X, y), _ = shapes
    monkeypatch.setitem(sys.modules, "aeon.transformations.collection.convolution_based", None)
    with pytest.raises(ConfigError, match="optional dependency 'aeon'.*pip install aeon"):
        MiniRocketClassifier().fit(X, y)
    monkeypatch.setitem(sys.modules, "tslearn.neighbors", None)
    with pytest.raises(ConfigError, match="optional dependency 'tslearn'"):
        DTW1NNClassifier(backend="tslearn").fit(X, y)
    monkeypatch.setitem(sys.modules, "aeon", None)
    monkeypatch.setitem(sys.modules, "tslearn", None)
    with pytest.raises(ConfigError, match="'aeon' or 'tslearn'"):
        DTW1NNClassifier().fit(X, y)


def test_helpers():
    x = np.stack([np.linspace(0, 1, 5), np.linspace(2, 4, 5)], axis=1)
    fixed = to_fixed_length([x, x[:3]], 9, "resample")
    assert fixed.shape == (2, 9, 2)
    np.testing.assert_allclose(fixed[0, [0, -1]], x[[0, -1]])
    np.testing.assert_allclose(fixed[0, :, 0], np.linspace(0, 1, 9))
    padded = to_fixed_length([x[:3]], 6, "pad")
    np.testing.assert_array_equal(padded[0, 3:], np.repeat(x[2:3], 3, axis=0))
    start = normalize_trajectories([x], "start")[0]
    np.testing.assert_array_equal(start[0], [0.0, 0.0])
    z = normalize_trajectories([x], "zscore")[0]
    np.testing.assert_allclose(z.mean(0), 0.0, atol=1e-12)
    np.testing.assert_allclose(z.std(0), 1.0)
    with pytest.raises(ConfigError, match="normalize"):
        normalize_trajectories([x], "minmax")
    assert check_trajectories([x, x[:1]], min_samples=2)[0].index == 1


def test_minirocket_default_length_ignores_one_overlong_trajectory():
    # issue 12: one mislabelled 534-sample segment made every fit and prediction 13x slower
    rng = np.random.default_rng(0)
    X = [rng.normal(size=(30, 2)) for _ in range(9)] + [rng.normal(size=(534, 2))]
    y = np.repeat([0, 1], 5)
    model = MiniRocketClassifier(n_kernels=84, random_state=0).fit(X, y)
    assert model.length_ == 30
    assert model.decision_function(X).shape == (10, 2)


def test_trajectories_of_the_target_length_are_taken_as_they_are():
    # the fast path (arc-length views are already n_samples long) equals the interpolation at
    # the nodes it replaces, to the last bit
    rng = np.random.default_rng(0)
    X = [rng.normal(size=(64, 5)) * 10.0 ** rng.uniform(-5, 5) for _ in range(20)]
    nodes = np.linspace(0.0, 1.0, 64)
    interpolated = np.stack(
        [np.stack([np.interp(nodes, nodes, x[:, j]) for j in range(5)], axis=1) for x in X]
    )
    for mode in ("resample", "pad"):
        out = to_fixed_length(X, 64, mode)
        np.testing.assert_array_equal(out, np.stack(X))
        np.testing.assert_array_equal(out, interpolated)


@pytest.mark.parametrize("normalize", ["none", "start"])
def test_minirocket_on_a_fixed_length_array_scores_as_on_the_list(shapes, normalize):
    # an (n, length_, d) array (arc-length views) takes the vectorised path: the same scores to
    # the bit as the general path of the same trajectories as a list, and bad rows still named
    (X, y), (Xt, _) = shapes
    model = MiniRocketClassifier(n_kernels=840, length=32, normalize=normalize, random_state=0).fit(
        X, y
    )
    panel = to_fixed_length(as_trajectory_list(Xt), 32).astype(np.float32)
    np.testing.assert_array_equal(
        model.decision_function(panel), model.decision_function(list(panel))
    )
    panel[2, 4, 1] = np.inf
    with pytest.raises(InvalidTrajectoryError, match="index 2"):
        model.decision_function(panel)
