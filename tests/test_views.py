"""Arc-length views of multi-joint trajectories (aldmp_torch.features.views)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aldmp_torch.errors import ConfigError, InvalidTrajectoryError, ShapeError
from aldmp_torch.features.views import (
    ArcLengthResampler,
    arc_length_resample,
    body_centred,
    most_moving_joints,
    select_joints,
    unit_tangents,
)


def _skeleton(n_frames=30, n_joints=4, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n_frames)[:, None]
    base = rng.normal(size=(1, n_joints * 3))
    motion = np.sin(2 * np.pi * t * (1 + np.arange(n_joints * 3)) / 3)
    motion[:, 3:6] *= 4.0  # joint 1 moves most
    return base + motion


def _refine(x: np.ndarray, repeats: np.ndarray) -> np.ndarray:
    """Re-time a polyline without leaving it: insert points on its segments (and pauses)."""
    out = [x[:1]]
    for k in range(1, len(x)):
        r = int(repeats[k - 1])
        w = np.linspace(0, 1, r + 1)[1:, None]
        out.append(x[k - 1] * (1 - w) + x[k] * w)
    return np.concatenate(out)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 1000), st.lists(st.integers(1, 4), min_size=29, max_size=29))
def test_resampling_is_invariant_to_retiming_along_the_path(seed, repeats):
    x = _skeleton(seed=seed)
    retimed = _refine(x, np.asarray(repeats))
    a = arc_length_resample(x, 40)
    b = arc_length_resample(retimed, 40)
    np.testing.assert_allclose(a, b, atol=1e-10)


def test_resampling_is_uniform_in_arc_length_and_keeps_end_points():
    x = _skeleton()
    out = arc_length_resample(x, 50)
    chords = np.linalg.norm(np.diff(out, axis=0), axis=1)
    np.testing.assert_allclose(out[0], x[0])
    np.testing.assert_allclose(out[-1], x[-1])
    # chords of a resampled polyline are at most the arc step, and equal on straight parts
    total = np.linalg.norm(np.diff(x, axis=0), axis=1).sum()
    assert (chords <= total / 49 + 1e-12).all()
    still = np.repeat(x[:1], 5, axis=0)
    np.testing.assert_allclose(arc_length_resample(still, 7), np.repeat(x[:1], 7, axis=0))


def test_per_joint_arc_length_resamples_every_joint_by_its_own_length():
    x = _skeleton()
    per = arc_length_resample(x, 20, arc_length="per_joint", joint_dim=3)
    for j in range(4):
        np.testing.assert_allclose(
            per[:, 3 * j : 3 * j + 3], arc_length_resample(x[:, 3 * j : 3 * j + 3], 20)
        )
    with pytest.raises(ConfigError, match="arc_length"):
        arc_length_resample(x, 20, arc_length="both")


def test_body_centred_needs_no_layout():
    x = _skeleton()
    c = body_centred(x, 3)
    np.testing.assert_allclose(c.reshape(len(x), 4, 3).mean(axis=1), 0.0, atol=1e-12)
    r = body_centred(x, 3, centre=2, keep_root=True)
    assert r.shape == (len(x), 15)
    np.testing.assert_allclose(r[:, 6:9], 0.0)
    np.testing.assert_allclose(r[:, 12:], x[:, 6:9])
    s = body_centred(x, 3, scale=True)
    assert np.isclose(np.sqrt((s.reshape(len(x), 4, 3) ** 2).sum(axis=2).mean()), 1.0)
    # translation of the whole body does not change centred coordinates
    np.testing.assert_allclose(body_centred(x + 5.0, 3), c)
    with pytest.raises(ShapeError, match="joint_dim"):
        body_centred(x[:, :7], 3)


def test_joint_selection_and_most_moving():
    x = _skeleton()
    assert most_moving_joints([x, x], 1) == [1]
    np.testing.assert_array_equal(select_joints(x, [1], 3), x[:, 3:6])
    with pytest.raises(ConfigError, match="out of range"):
        select_joints(x, [4], 3)


def test_transformer_views_and_shapes():
    X = [_skeleton(n, seed=i) for i, n in enumerate((20, 35, 50))]
    panel = ArcLengthResampler(16).fit_transform(X)
    assert panel.shape == (3, 16, 12)
    np.testing.assert_allclose(panel[:, 0], 0.0)  # normalize="start"
    hand = ArcLengthResampler(16, joints=1).fit(X)
    assert hand.joints_ == [1] and hand.transform(X).shape == (3, 16, 3)
    rooted = ArcLengthResampler(8, centre="centroid", keep_root=True, flatten=True).fit(X)
    out = rooted.transform(X)
    assert out.shape == (3, 8 * 15) and len(rooted.get_feature_names_out()) == out.shape[1]
    two_d = ArcLengthResampler(8, joints=1).fit([x[:, :2] for x in X])
    assert two_d.transform([x[:, :2] for x in X]).shape == (3, 8, 2)  # one joint of 2 dims
    with pytest.raises(ConfigError, match="keep_root"):
        ArcLengthResampler(keep_root=True).fit(X)
    with pytest.raises(ShapeError, match="fitted on 12"):
        hand.transform([x[:, :6] for x in X])
    np.testing.assert_allclose(
        ArcLengthResampler(16).fit_transform(np.stack([X[0], X[0]])),
        ArcLengthResampler(16).fit_transform([X[0], X[0]]),
    )


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 1000), st.lists(st.integers(1, 4), min_size=29, max_size=29))
def test_tangent_view_is_unit_and_invariant_to_retiming(seed, repeats):
    x = _skeleton(seed=seed)
    retimed = _refine(x, np.asarray(repeats))
    view = ArcLengthResampler(24, output="tangent").fit([x])
    a, b = view.transform([x])[0], view.transform([retimed])[0]
    assert a.shape == (24, 12)
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0)
    np.testing.assert_allclose(a, b, atol=1e-9)
    # the steps of the (n + 1)-point resampled path, each divided by its length
    path = arc_length_resample(x, 25)
    steps = np.diff(path, axis=0)
    np.testing.assert_allclose(a, steps / np.linalg.norm(steps, axis=1, keepdims=True))


def test_tangent_view_is_invariant_to_translation_and_scale_and_per_joint_unit():
    x = _skeleton()
    view = ArcLengthResampler(16, output="tangent").fit([x])
    np.testing.assert_allclose(view.transform([3.0 * x + 5.0]), view.transform([x]), atol=1e-12)
    per = ArcLengthResampler(16, output="tangent", arc_length="per_joint").fit([x])
    out = per.transform([x])[0].reshape(16, 4, 3)
    np.testing.assert_allclose(np.linalg.norm(out, axis=2), 1.0)
    assert per.get_feature_names_out()[0] == "t000_c0"
    # a path that never moves has zero tangents, not NaN
    np.testing.assert_array_equal(unit_tangents(np.zeros((5, 3))), np.zeros((4, 3)))
    with pytest.raises(ConfigError, match="output"):
        ArcLengthResampler(16, output="velocity").fit([x])


@settings(max_examples=20, deadline=None)
@given(
    st.integers(0, 10_000),
    st.sampled_from(["joint", "per_joint"]),
    st.sampled_from(["position", "tangent"]),
    st.booleans(),
    st.sampled_from([None, "centroid", 1]),
)
def test_batched_transform_equals_the_one_trajectory_reference(
    seed, arc_length, output, scale, centre
):
    # ragged lengths (padding inside a batch), pauses (repeated samples), a still trajectory
    rng = np.random.default_rng(seed)
    xs = []
    for k in range(7):
        x = _skeleton(n_frames=int(rng.integers(2, 40)), seed=seed + k)
        if k == 3:
            x = np.repeat(x, rng.integers(1, 4, size=len(x)), axis=0)
        xs.append(x)
    xs.append(np.repeat(xs[0][:1], 5, axis=0))
    view = ArcLengthResampler(
        12,
        joints=2,
        centre=centre,
        scale=scale and centre is not None,
        keep_root=centre is not None,
        arc_length=arc_length,
        output=output,
    ).fit(xs)
    tangent = output == "tangent"
    for x, got in zip(xs, view.transform(xs), strict=True):
        path = arc_length_resample(view.view(x), 13 if tangent else 12, arc_length=arc_length)
        if tangent:
            want = unit_tangents(path, 3 if arc_length == "per_joint" else None)
        else:
            want = path - path[:1]
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_transform_of_ragged_trajectories_keeps_their_order_and_body_sizes():
    xs = [_skeleton(n_frames=n, seed=n) for n in (30, 5, 17, 1, 40, 9, 23)]
    view = ArcLengthResampler(10, centre="centroid", scale=True).fit(xs)
    whole = view.transform(xs)
    for x, row in zip(xs, whole, strict=True):
        path = arc_length_resample(view.view(x), 10)
        np.testing.assert_allclose(row, path - path[:1], atol=1e-12)
        np.testing.assert_allclose(row, view.transform([x])[0], atol=1e-12)


def test_transform_names_every_bad_trajectory():
    xs = [_skeleton(n_frames=n, seed=n) for n in (12, 9, 15)]
    view = ArcLengthResampler(8, centre="centroid", keep_root=True).fit(xs)
    bad = [xs[0], xs[1].copy(), xs[2][:0]]
    bad[1][3, 4] = np.nan
    with pytest.raises(InvalidTrajectoryError) as info:
        view.transform(bad)
    assert [p.index for p in info.value.problems] == [1, 2]
