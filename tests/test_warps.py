"""Time warps keep the spatial path and change only the timing (aldmp_torch.datasets.warps)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from aldmp_torch.datasets import warps as W
from aldmp_torch.datasets.trajectory_set import TrajectorySet
from aldmp_torch.errors import ConfigError, InvalidTrajectoryError

DT = 0.01
# cubic-spline interpolation of the 100 Hz samples of curve() is accurate to ~1e-8
PATH_TOL = 1e-6


def curve(t, duration):
    """A smooth 3-D reaching movement, minimum-jerk timing, shape (T, 3)."""
    u = np.clip(np.asarray(t) / duration, 0, 1)
    s = u**3 * (10 - 15 * u + 6 * u**2)
    return np.stack([0.3 * s, 0.1 * np.sin(math.pi * s), 0.05 * s**2], axis=-1)


def sample(duration=1.0, t0=0.0):
    t = np.arange(int(round(duration / DT)) + 1) * DT
    t[-1] = duration
    return curve(t, duration), t0 + t


def dense_path(duration=1.0, n=20001):
    return curve(np.linspace(0, duration, n), duration)


def distance_to_path(points, path):
    """Distance of each point to the polyline ``path`` (dense, so ~ distance to the curve)."""
    a, b = path[:-1], path[1:]
    ab = b - a
    out = []
    for p in points:
        w = np.clip(((p - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-300), 0, 1)
        out.append(np.linalg.norm(a + w[:, None] * ab - p, axis=1).min())
    return np.asarray(out)


def assert_on_path(pos, original, duration=1.0):
    np.testing.assert_array_equal(pos[0], original[0])
    np.testing.assert_array_equal(pos[-1], original[-1])
    assert distance_to_path(pos, dense_path(duration)).max() < PATH_TOL


# ------------------------------------------------------------------ retime


def test_identity_warp_reproduces_the_samples():
    pos, t = sample(1.0, t0=2.5)
    new_pos, new_t = W.retime(pos, t, lambda x: x)
    np.testing.assert_allclose(new_t, t, atol=1e-12, rtol=0)
    np.testing.assert_allclose(new_pos, pos, atol=1e-12, rtol=0)


@pytest.mark.parametrize("interpolation", ["cubic", "pchip", "linear"])
def test_retime_samples_the_warped_curve(interpolation):
    pos, t = sample(1.0)

    def sigma(x):
        return x**2 / 1.2

    new_pos, new_t = W.retime(pos, t, sigma, interpolation=interpolation)
    assert new_t[-1] == pytest.approx(math.sqrt(1.2), abs=1e-12)  # sigma(T') = T solved
    np.testing.assert_allclose(np.diff(new_t)[:-1], DT, atol=1e-12)
    assert DT / 2 <= new_t[-1] - new_t[-2] < 1.5 * DT
    tol = {"cubic": 1e-6, "pchip": 1e-4, "linear": 2e-4}[interpolation]
    np.testing.assert_allclose(new_pos, curve(sigma(new_t), 1.0), atol=tol, rtol=0)


def test_retime_rejects_bad_input():
    pos, t = sample(1.0)
    with pytest.raises(InvalidTrajectoryError, match="at least 2"):
        W.retime(pos[:1], t[:1], lambda x: x)
    t_bad = t.copy()
    t_bad[5] = t_bad[4]
    with pytest.raises(InvalidTrajectoryError, match="not strictly increasing"):
        W.retime(pos, t_bad, lambda x: x)
    with pytest.raises(ConfigError, match="non-decreasing"):
        W.retime(pos, t, lambda x: 1.0 - x, new_duration=1.0)
    with pytest.raises(ConfigError, match="interpolation"):
        W.retime(pos, t, lambda x: x, interpolation="spline")


def test_torch_in_torch_out_and_float32_kept():
    pos, t = sample(1.0)
    tp = torch.tensor(pos, dtype=torch.float32)
    tt = torch.tensor(t, dtype=torch.float64)
    new_pos, new_t = W.speed_up(tp, tt, 2.0)
    assert isinstance(new_pos, torch.Tensor) and new_pos.dtype == torch.float32
    assert new_t.dtype == torch.float64
    p32, _ = W.paper_warp(pos.astype(np.float32), t)
    assert p32.dtype == np.float32


# ------------------------------------------------------------------ the paper's warp


def test_paper_warp_duration_formula_and_figure_1():
    # Fig. 1: the faster movement lasts T = 0.5345 s
    old = float(W.paper_sigma(0.5345))
    assert old == pytest.approx(1.0579, abs=1e-4)
    assert float(W.paper_warp_duration(old)) == pytest.approx(0.5345, abs=1e-12)
    # sigma(T') = T for any T, sigma(0) = 0, and its derivative is the speed factor
    durations = np.array([0.2, 0.5, 1.0, 2.0, 5.0])
    np.testing.assert_allclose(W.paper_sigma(W.paper_warp_duration(durations)), durations)
    assert float(W.paper_sigma(0.0)) == 0.0
    x = np.linspace(0, 1.5, 31)
    h = 1e-6
    fd = (W.paper_sigma(x + h) - W.paper_sigma(x - h)) / (2 * h)
    np.testing.assert_allclose(fd, W.paper_speed_factor(x), rtol=1e-7)
    assert float(W.paper_speed_factor(0.0)) == pytest.approx(2 * math.exp(-1))


@pytest.mark.parametrize("duration", [0.6, 1.0, 1.0579, 2.0])
def test_paper_warp_keeps_the_path(duration):
    pos, t = sample(duration)
    new_pos, new_t = W.paper_warp(pos, t)
    assert new_t[-1] == pytest.approx(float(W.paper_warp_duration(duration)), abs=1e-12)
    assert new_t.size == int(round(new_t[-1] / DT)) + 1  # same time step, fewer samples
    assert_on_path(new_pos, pos, duration)
    np.testing.assert_allclose(new_pos, curve(W.paper_sigma(new_t), duration), atol=PATH_TOL)
    # the speed is multiplied by the paper's factor
    mid = slice(5, -5)
    v_new = np.linalg.norm(np.gradient(new_pos, new_t, axis=0), axis=1)[mid]
    old_t = W.paper_sigma(new_t)
    v_old = np.linalg.norm(np.gradient(curve(old_t, duration), old_t, axis=0), axis=1)[mid]
    np.testing.assert_allclose(v_new, v_old * W.paper_speed_factor(new_t[mid]), rtol=2e-2)


# ------------------------------------------------------------------ speed-ups and pauses


@pytest.mark.parametrize("factor", [0.5, 1.0, 2.0, 3.3])
def test_speed_up_is_uniform(factor):
    pos, t = sample(1.0)
    new_pos, new_t = W.speed_up(pos, t, factor)
    assert new_t[-1] == pytest.approx(1.0 / factor, abs=1e-12)
    assert_on_path(new_pos, pos)
    np.testing.assert_allclose(new_pos, curve(factor * new_t, 1.0), atol=PATH_TOL)
    with pytest.raises(ConfigError):
        W.speed_up(pos, t, 0.0)


@pytest.mark.parametrize("ramp", [0.0, 0.1])
@pytest.mark.parametrize("at", [0.3, 0.5])
def test_pause_stands_still_at_the_fraction_of_the_path(at, ramp):
    pos, t = sample(1.0)
    new_pos, new_t = W.insert_pause(pos, t, 0.25, at=at, ramp=ramp)
    assert new_t[-1] == pytest.approx(1.0 + 0.25 + ramp, abs=1e-12)
    assert_on_path(new_pos, pos)
    step = np.linalg.norm(np.diff(new_pos, axis=0), axis=1)
    still = np.flatnonzero(step == 0.0)
    # the standstill lasts the pause (within a sample) ...
    assert (still.size + 1) * DT == pytest.approx(0.25, abs=1.5 * DT)
    assert np.all(np.diff(still) == 1)
    # ... at the requested fraction of the arc length
    s = np.concatenate([[0.0], np.cumsum(step)])
    assert s[still[0]] / s[-1] == pytest.approx(at, abs=2e-3)
    if ramp > 0:  # smooth braking: no jump of the speed into the standstill
        assert step[still[0] - 1] < 0.05 * step.max()


def test_pause_parameters_are_checked():
    pos, t = sample(1.0)
    with pytest.raises(ConfigError):
        W.insert_pause(pos, t, -1.0)
    with pytest.raises(ConfigError):
        W.insert_pause(pos, t, 0.1, at=1.5)


# ------------------------------------------------------------------ random warps


@settings(max_examples=25, deadline=None)
@given(strength=st.floats(0.0, 2.0), seed=st.integers(0, 2**32 - 1), n_terms=st.integers(1, 8))
def test_random_warp_map_is_monotone_onto_unit_interval(strength, seed, n_terms):
    warp_map = W.random_warp_map(strength, seed, n_terms=n_terms)
    u = np.linspace(0.0, 1.0, 2001)
    s = warp_map(u)
    assert s[0] == 0.0
    assert s[-1] == pytest.approx(1.0, abs=1e-12)
    assert np.all(np.diff(s) > 0)


def test_random_warp_strength_zero_is_the_identity():
    pos, t = sample(1.0)
    new_pos, new_t = W.random_warp(pos, t, 0.0, 123)
    np.testing.assert_allclose(new_t, t, atol=1e-12, rtol=0)
    np.testing.assert_allclose(new_pos, pos, atol=1e-12, rtol=0)
    np.testing.assert_array_equal(
        W.random_warp_map(0.0, 5)(np.linspace(0, 1, 11)), np.linspace(0, 1, 11)
    )


@pytest.mark.parametrize("strength", [0.3, 1.0])
def test_random_warp_keeps_the_path_and_is_seeded(strength):
    pos, t = sample(1.0)
    a_pos, a_t = W.random_warp(pos, t, strength, 7)
    b_pos, b_t = W.random_warp(pos, t, strength, np.random.default_rng(7))
    c_pos, _ = W.random_warp(pos, t, strength, 8)
    np.testing.assert_array_equal(a_pos, b_pos)
    np.testing.assert_array_equal(a_t, b_t)
    assert a_pos.shape != c_pos.shape or not np.array_equal(a_pos, c_pos)
    assert a_t[-1] == pytest.approx(1.0, abs=1e-12)  # the overall duration is kept
    assert_on_path(a_pos, pos)
    # the timing changed: the half-way point of the path is passed at another time
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(a_pos, axis=0), axis=1))])
    assert abs(np.interp(0.5 * s[-1], s, a_t) - 0.5) > 1e-3


def test_random_warp_speed_range():
    pos, t = sample(1.0)
    _, new_t = W.random_warp(pos, t, 0.5, 3, speed_range=(2.0, 4.0))
    assert 0.25 <= new_t[-1] <= 0.5
    with pytest.raises(ConfigError):
        W.random_warp(pos, t, 0.5, 3, speed_range=(0.0, 1.0))
    with pytest.raises(ConfigError):
        W.random_warp_map(-1.0)


# ------------------------------------------------------------------ whole sets


def make_set(n=6):
    positions, times = [], []
    for i in range(n):
        p, t = sample(0.8 + 0.1 * i)
        positions.append(p)
        times.append(t)
    return TrajectorySet(
        positions,
        times,
        labels=[i % 2 for i in range(n)],
        queries=np.arange(2 * n, dtype=float).reshape(n, 2),
        ids=[f"traj-{i}" for i in range(n)],
        metadata={"source": "test"},
        name="toy",
    )


@pytest.mark.parametrize(
    "warp, params",
    [
        ("paper", {}),
        ("speed_up", {"factor": 1.5}),
        ("random", {"strength": 0.6}),
        ("pause", {"duration": 0.2, "at": 0.4}),
    ],
)
def test_warp_set_keeps_ids_labels_queries_and_paths(warp, params):
    ts = make_set()
    out = W.warp_set(ts, warp, seed=11, **params)
    assert out.ids.tolist() == ts.ids.tolist()
    assert out.labels.tolist() == ts.labels.tolist()
    np.testing.assert_array_equal(out.queries, ts.queries)
    assert out.name == ts.name and out.coord_names == ts.coord_names
    assert out.metadata["source"] == "test"
    assert out.metadata["warps"][-1]["kind"] == warp
    for (p, t), (op, ot) in zip(ts, out, strict=True):
        np.testing.assert_array_equal(op[[0, -1]], p[[0, -1]])
        assert distance_to_path(op, dense_path(t[-1])).max() < PATH_TOL
        assert ot[0] == t[0]
    twice = W.warp_set(out, "speed_up", factor=2.0)
    assert [w["kind"] for w in twice.metadata["warps"]] == [warp, "speed_up"]


def test_warp_set_random_is_reproducible_and_subset_invariant():
    ts = make_set()
    a = W.warp_set(ts, "random", seed=3, strength=0.8)
    b = W.warp_set(ts, "random", seed=3, strength=0.8)
    c = W.warp_set(ts, "random", seed=4, strength=0.8)
    assert a.fingerprint() == b.fingerprint()
    assert a.fingerprint() != c.fingerprint()
    part = W.warp_set(ts.subset([4, 1]), "random", seed=3, strength=0.8)
    assert part.fingerprint() == a.subset([4, 1]).fingerprint()


def test_warp_set_reports_bad_trajectories():
    ts = make_set(3)
    bad = ts.replace(
        positions=[ts.positions[0], ts.positions[1][:1], ts.positions[2]],
        timestamps=[ts.timestamps[0], ts.timestamps[1][:1], ts.timestamps[2]],
    )
    with pytest.raises(InvalidTrajectoryError, match="traj-1"):
        W.warp_set(bad, "paper")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = W.warp_set(bad, "paper", on_error="skip")
    assert out.ids.tolist() == ["traj-0", "traj-2"]
    assert out.metadata["skipped"][0].trajectory_id == "traj-1"
    assert any("skipped" in str(w.message) for w in caught)
    with pytest.raises(ConfigError, match="unknown warp"):
        W.warp_set(ts, "nope")


def test_warp_set_accepts_a_callable():
    ts = make_set(2)

    def slow_down(p, t, factor):
        return W.speed_up(p, t, 1.0 / factor)

    out = W.warp_set(ts, slow_down, factor=2.0)
    assert out.metadata["warps"][-1] == {"kind": "slow_down", "seed": None, "factor": 2.0}
    assert out.timestamps[0][-1] == pytest.approx(2 * ts.timestamps[0][-1])


def test_resample_shift_keeps_the_timing_and_samples_the_interpolant_between_samples():
    from aldmp_torch.datasets.warps import resample_shift

    t = np.arange(40) / 15.0
    clean = np.stack([np.sin(2 * t), np.cos(3 * t)], 1)
    pos, tim = resample_shift(clean, t)
    np.testing.assert_allclose(tim, t)
    np.testing.assert_allclose(pos[0], clean[0])
    np.testing.assert_allclose(pos[-1], clean[-1])
    mid = np.stack([np.sin(2 * (t + 0.5 / 15)), np.cos(3 * (t + 0.5 / 15))], 1)
    np.testing.assert_allclose(pos[1:-2], mid[1:-2], atol=1e-4)  # the smooth curve, half a step on
    # on noise the interpolation between samples averages: the variance drops
    noise = np.random.default_rng(0).normal(size=(400, 1))
    smoothed, _ = resample_shift(noise, np.arange(400) / 15.0)
    assert smoothed[1:-1].std() < 0.9 * noise.std()  # cubic midpoints: about 0.87
    with pytest.raises(ConfigError, match="shift"):
        resample_shift(clean, t, shift=1.5)
