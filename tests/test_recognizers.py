"""Speed-invariant recognizers: view ensembles, the 1-D CNN and the recommended recognizer."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import make_pipeline

from aldmp_torch.datasets.trajectory_set import TrajectorySet
from aldmp_torch.datasets.warps import warp_set
from aldmp_torch.errors import ConfigError
from aldmp_torch.features.views import ArcLengthResampler
from aldmp_torch.recognition.cnn import TorchCNN1DClassifier
from aldmp_torch.recognition.ensemble import ViewEnsembleClassifier, inner_folds
from aldmp_torch.recognition.recognizers import arc_length_classifier, recommended_classifier


def _shapes(n_per_class=8, n_subjects=4, seed=0) -> TrajectorySet:
    """Three classes of 2-joint paths (6-D), random lengths, one subject a repetition."""
    rng = np.random.default_rng(seed)
    positions, labels, groups = [], [], []
    for c in range(3):
        for i in range(n_per_class):
            n = int(rng.integers(25, 60))
            u = np.linspace(0, 1, n) ** rng.uniform(0.6, 1.6)  # varying speed profile
            hand = np.stack([np.cos((c + 1) * np.pi * u), np.sin((c + 1) * np.pi * u), u], 1)
            body = 0.1 * np.stack([u, 0 * u, 0 * u], 1)
            x = np.concatenate([body, body + hand], 1) + rng.normal(scale=0.02, size=(n, 6))
            positions.append(x)
            labels.append(c)
            groups.append(i % n_subjects)
    times = [np.arange(len(p)) / 15.0 for p in positions]
    return TrajectorySet(positions, times, labels=labels, groups=groups, name="shapes")


class _Flat(LogisticRegression):
    def fit(self, X, y):
        return super().fit(np.asarray(X).reshape(len(X), -1), y)

    def decision_function(self, X):
        return super().decision_function(np.asarray(X).reshape(len(X), -1))


def _view(**kw):
    return make_pipeline(ArcLengthResampler(16, **kw), _Flat(max_iter=500))


def test_inner_folds_group_by_subject():
    y = np.repeat([0, 1], 8)
    groups = np.tile(np.arange(4), 4)
    for train, test in inner_folds(y, groups, 5):
        assert not set(groups[train]) & set(groups[test])
    assert len(inner_folds(y, groups, 5)) == 4
    assert len(inner_folds(y, None, 3)) == 3


def test_soft_voting_selection_and_calibration():
    ts = _shapes()
    y = np.asarray(ts.labels)
    model = ViewEnsembleClassifier(
        [("all", _view()), ("hand", _view(joints=[1])), ("centred", _view(centre=0))],
        select="cv",
        cv=4,
    ).fit(ts, y)
    assert set(model.selected_) <= {"all", "hand", "centred"} and model.selected_
    assert model.calibrated_ and model.temperature_ > 0
    p = model.predict_proba(ts)
    np.testing.assert_allclose(p.sum(1), 1.0)
    np.testing.assert_array_equal(model.classes_[p.argmax(1)], model.predict(ts))
    assert model.score(ts, y) > 0.9
    assert set(model.oof_accuracy_) == {"all", "hand", "centred", "ensemble"}
    stacked = ViewEnsembleClassifier([("a", _view()), ("h", _view(joints=[1]))], voting="stack")
    stacked.fit(list(ts.positions), y, groups=ts.groups)
    assert stacked.meta_ is not None and stacked.score(list(ts.positions), y) > 0.9
    with pytest.raises(ConfigError, match="unique"):
        ViewEnsembleClassifier([("a", _view()), ("a", _view())]).fit(ts, y)


def test_cnn_is_seeded_and_learns():
    ts = _shapes()
    y = np.asarray(ts.labels)
    panel = ArcLengthResampler(24).fit_transform(ts)
    a = TorchCNN1DClassifier(channels=16, epochs=60, learning_rate=3e-3, random_state=3).fit(
        panel, y
    )
    b = TorchCNN1DClassifier(channels=16, epochs=60, learning_rate=3e-3, random_state=3).fit(
        panel, y
    )
    np.testing.assert_allclose(a.decision_function(panel), b.decision_function(panel))
    assert a.score(panel, y) > 0.9
    assert TorchCNN1DClassifier(channels=4, epochs=2).fit(ts, y).length_ > 0  # ragged input
    with pytest.raises(ConfigError, match="odd"):
        TorchCNN1DClassifier(kernel_size=4).fit(panel, y)


@pytest.mark.slow
def test_recommended_classifier_is_speed_invariant_on_raw_input():
    ts = _shapes(n_per_class=10, seed=1)
    y = np.asarray(ts.labels)
    train = np.flatnonzero(np.asarray(ts.groups) != 3)
    test = np.flatnonzero(np.asarray(ts.groups) == 3)
    model = recommended_classifier(n_samples=32, n_kernels=500, cv=3)
    model.fit(ts.subset(train), y[train])
    original = model.predict(ts.subset(test))
    warped = warp_set(ts.subset(test), "speed_up", factor=2.0)
    assert (model.predict(warped) == original).mean() >= 0.9
    assert (original == y[test]).mean() >= 0.9
    # the same model takes a list of arrays and an (n, T, d) array
    equal = np.stack([p[:25] for p in ts.subset(test).positions])
    assert model.predict(equal).shape == (test.size,)
    assert (
        arc_length_classifier("dtw").fit(ts.subset(train), y[train]).score(ts.subset(test), y[test])
        > 0.8
    )


def test_cost_tolerance_prefers_the_cheaper_subset():
    ts = _shapes()
    y = np.asarray(ts.labels)
    views = [("all", _view()), ("hand", _view(joints=[1])), ("centred", _view(centre=0))]
    exact = ViewEnsembleClassifier(views, select="cv", cv=4).fit(ts, y)
    loose = ViewEnsembleClassifier(views, select="cv", cv=4, cost_tolerance=0.5).fit(ts, y)
    assert set(exact.view_cost_) == {"all", "hand", "centred"}
    cost = sum(loose.view_cost_[n] for n in loose.selected_)
    assert len(loose.selected_) == 1 and cost == min(loose.view_cost_.values())
    assert loose.oof_accuracy_["ensemble"] >= max(exact.oof_accuracy_.values()) - 0.5


def test_recommended_classifier_sums_position_and_tangent_views_by_default():
    model = recommended_classifier()
    assert model.select == "all" and model.voting == "soft"
    outputs = [view.named_steps["resample"].output for _, view in model.views]
    assert outputs.count("tangent") == outputs.count("position") == 4
    ts = _shapes()
    y = np.asarray(ts.labels)
    small = recommended_classifier(
        views={"body": {}, "body_tangent": {"output": "tangent"}}, n_samples=16, n_kernels=84, cv=3
    ).fit(ts, y)
    assert small.selected_ == ["body", "body_tangent"] and small.calibrated_
    assert small.score(ts, y) > 0.9


def test_ensemble_hands_its_resampler_views_the_trajectories_packed_once():
    # the arc-length views get the trajectories converted and checked once (PackedTrajectories),
    # another view gets X itself; scores are those of every view on X
    from aldmp_torch.errors import InvalidTrajectoryError
    from aldmp_torch.features.views import PackedTrajectories, pack_trajectories
    from aldmp_torch.recognition.ensemble import normalized_scores

    ts = _shapes()
    y = np.asarray(ts.labels)
    seen = []

    class _Spy(_Flat):
        def decision_function(self, X):
            seen.append(type(X))
            return super().decision_function(
                ArcLengthResampler(16).fit(ts).transform(X).reshape(len(X), -1)
            )

        def fit(self, X, y):
            return super().fit(ArcLengthResampler(16).fit(ts).transform(X), y)

    views = [("all", _view()), ("hand", _view(joints=[1], output="tangent")), ("spy", _Spy())]
    model = ViewEnsembleClassifier(views, cv=3).fit(ts, y)
    seen.clear()
    scores = model.view_scores(ts)
    assert seen == [TrajectorySet]
    for name, view in model.estimators_.items():
        np.testing.assert_array_equal(scores[name], normalized_scores(view, ts, model.classes_))
    packed = pack_trajectories(ts)
    assert isinstance(packed, PackedTrajectories) and len(packed) == len(ts)
    np.testing.assert_array_equal(packed[2], ts.positions[2])
    resampler = model.estimators_["hand"].named_steps["arclengthresampler"]
    np.testing.assert_array_equal(resampler.transform(packed), resampler.transform(ts))
    bad = list(ts.positions)
    bad[4] = bad[4].copy()
    bad[4][2, 0] = np.nan
    with pytest.raises(InvalidTrajectoryError, match="index 4"):
        model.predict(bad)
    assert pack_trajectories([np.zeros((3, 2)), np.zeros((4, 3))]) is None
