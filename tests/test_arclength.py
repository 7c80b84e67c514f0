"""Arc length and speed of sampled trajectories (eqs. 5-7, 16-19)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from aldmp_torch.errors import ConfigError, InvalidTrajectoryError
from aldmp_torch.primitives import arc_length, sample_speed

METHODS = ["chord", "trapezoid"]

pytestmark = pytest.mark.usefixtures("single_thread")


def _chords(y: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(y, axis=0), axis=1)


@pytest.mark.parametrize("method", METHODS)
def test_straight_line_length_is_exact(method, dtype):
    """A line from a to b traversed at constant speed has L = ||b - a|| (both methods)."""
    a, b = np.array([0.5, -1.0, 2.0]), np.array([2.0, 1.0, -0.5])
    t = np.linspace(0.0, 2.0, 37)
    y = a + (b - a) * (t / 2.0)[:, None]
    pos = torch.tensor(y, dtype=dtype)[None]
    s, L = arc_length(pos, torch.tensor(t, dtype=dtype)[None], method=method)
    assert s.dtype == dtype and L.dtype == dtype and s.shape == (1, 37) and L.shape == (1,)
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    assert math.isclose(float(L), float(np.linalg.norm(b - a)), rel_tol=tol)
    expected_s = np.linalg.norm(b - a) * t / 2.0
    np.testing.assert_allclose(s[0].double().numpy(), expected_s, rtol=tol, atol=tol)


def test_chord_length_of_a_line_does_not_depend_on_the_spacing():
    """Uneven spacing along a line (any timing) still gives the exact length."""
    u = np.sort(np.random.default_rng(3).uniform(0, 1, 50))
    u[0], u[-1] = 0.0, 1.0
    y = np.stack([3 * u, -4 * u], -1)
    _, L = arc_length(torch.tensor(y)[None])
    assert math.isclose(float(L), 5.0, rel_tol=1e-13)


@pytest.mark.parametrize("n_segments", [10, 100, 1000])
def test_circle_arc_length(n_segments):
    """Chord length of an inscribed polygon: r theta (1 - (theta/n)^2 / 24) <= L <= r theta."""
    r, theta = 1.7, 2.5
    a = np.linspace(0.0, theta, n_segments + 1)
    y = r * np.stack([np.cos(a), np.sin(a)], -1)
    _, L = arc_length(torch.tensor(y)[None])
    exact = r * theta
    bound = exact * (theta / n_segments) ** 2 / 24.0
    assert float(L) <= exact * (1 + 1e-14)
    assert exact - float(L) <= bound * 1.0001


@pytest.mark.parametrize("path", ["curved_2d", "helix_3d"])
def test_chord_and_trapezoid_agree_on_dense_smooth_data(kit, path):
    """Uniform steps: the two differ by end terms of at most one chord; both near the true L."""
    demo = kit.make_demo(path, "minimum_jerk", n_samples=2000)
    pos, t = demo.batch()
    _, lc = arc_length(pos, t, method="chord")
    _, lt = arc_length(pos, t, method="trapezoid")
    assert abs(float(lt - lc)) <= _chords(demo.positions).max()
    true = kit.analytic_length(path)
    assert abs(float(lc) / true - 1) < 1e-5  # O(h^2) chord error
    assert abs(float(lt) / true - 1) < 1e-3


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(100, 1000))
def test_trapezoid_handles_non_uniform_timestamps(kit, seed, n):
    """Random sample times: the trapezoid of eq. (17) with the true time steps stays accurate.

    Bound: the total error is at most one (largest) chord, the resolution of the data.
    """
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, 1.0, n))
    t[0], t[-1] = 0.0, 1.0
    t = np.unique(t)
    y = kit.PATHS["curved_2d"](kit.bounded_speed(t))
    tt = torch.tensor(t)[None]
    _, lt = arc_length(torch.tensor(y)[None], tt, method="trapezoid")
    true = kit.analytic_length("curved_2d")
    assert abs(float(lt) - true) <= _chords(y).max()


def test_trapezoid_is_exact_for_constant_speed_with_uneven_steps():
    t = np.array([0.0, 0.01, 0.3, 0.31, 0.8, 1.5, 1.51, 2.0])
    y = np.stack([0.6 * t, 0.8 * t], -1)  # unit speed
    s, L = arc_length(torch.tensor(y)[None], torch.tensor(t)[None], method="trapezoid")
    np.testing.assert_allclose(s[0].numpy(), t, rtol=1e-12, atol=1e-14)
    assert math.isclose(float(L), 2.0, rel_tol=1e-12)


def test_chord_method_ignores_the_timing(kit, demo_2d):
    pos, t = demo_2d.batch()
    warped = torch.tensor(kit.paper_warp(demo_2d.times))[None]
    s1, l1 = arc_length(pos, t)
    s2, l2 = arc_length(pos, warped)
    torch.testing.assert_close(s1, s2, rtol=0, atol=0)
    torch.testing.assert_close(l1, l2, rtol=0, atol=0)


@pytest.mark.parametrize("method", METHODS)
def test_arc_length_is_monotone_and_starts_at_zero(demo_3d, method):
    pos, t = demo_3d.batch()
    s, L = arc_length(pos, t, method=method)
    assert float(s[0, 0]) == 0.0
    assert bool((s[0, 1:] >= s[0, :-1]).all())
    assert float(s[0, -1]) == float(L[0])


@pytest.mark.parametrize("method", METHODS)
def test_ragged_padding_is_ignored(kit, method, dtype):
    demos = [
        kit.make_demo("curved_2d", "minimum_jerk", n_samples=120),
        kit.make_demo("helix_3d", "bounded_speed", n_samples=80, duration=2.0),
        kit.make_demo("sharp_2d", "bounded_speed", n_samples=150),
    ]
    pos, t, lengths = kit.pad_batch(demos, k_max=170, dtype=dtype)  # NaN / -7 garbage
    s, L = arc_length(pos, t, lengths, method=method)
    assert bool(torch.isfinite(s).all()) and bool(torch.isfinite(L).all())
    for i, d in enumerate(demos):
        p1, t1 = d.batch(dtype)
        if p1.shape[-1] < pos.shape[-1]:
            p1 = torch.cat([p1, torch.zeros(1, p1.shape[1], 1, dtype=dtype)], -1)
        s1, l1 = arc_length(p1, t1, method=method)
        n = int(lengths[i])
        torch.testing.assert_close(s[i, :n], s1[0])
        torch.testing.assert_close(L[i], l1[0])
        torch.testing.assert_close(s[i, n:], L[i].expand(s.shape[1] - n))  # plateau at L


def test_uniform_time_step_default_equals_explicit_timestamps(demo_2d):
    pos, t = demo_2d.batch()
    s_default, l_default = arc_length(pos, method="trapezoid", dt=demo_2d.dt)
    s_explicit, l_explicit = arc_length(pos, t, method="trapezoid")
    torch.testing.assert_close(s_default, s_explicit)
    torch.testing.assert_close(l_default, l_explicit)


def test_sample_speed_is_the_forward_difference_of_eq_19(dtype):
    t = torch.tensor([[0.0, 0.5, 0.7, 1.5, 2.0]], dtype=dtype)
    y = torch.tensor([[[0.0, 0.0], [1.0, 0.0], [1.0, 0.4], [1.3, 0.0], [1.3, 0.0]]], dtype=dtype)
    lengths = torch.tensor([4])  # the last sample is padding
    sp = sample_speed(y, t, lengths)
    assert sp.shape == (1, 5) and sp.dtype == dtype
    expected = torch.tensor([2.0, 2.0, 0.5 / 0.8, 0.5 / 0.8, 0.5 / 0.8], dtype=dtype)
    # samples 0..2: forward; sample 3 (last valid): backward; padding repeats the last value
    torch.testing.assert_close(sp[0], expected)


def test_unknown_method_is_a_config_error(demo_2d):
    pos, _ = demo_2d.batch()
    with pytest.raises(ConfigError, match="method"):
        arc_length(pos, method="simpson")


@pytest.mark.parametrize("method", METHODS)
def test_non_finite_trajectory_is_not_given_a_made_up_length(demo_2d, method):
    """A NaN sample must give L = NaN (or an InvalidTrajectoryError naming index 1), never the
    length of something else; the good trajectory keeps its length."""
    pos, t = demo_2d.batch()
    pos = pos.repeat(2, 1, 1)
    pos[1, 50, 0] = float("nan")
    try:
        _, L = arc_length(pos, t.repeat(2, 1), method=method)
    except InvalidTrajectoryError as err:
        assert "index 1" in str(err)
        return
    assert math.isclose(float(L[0]), demo_2d.length, rel_tol=1e-3)
    assert not math.isfinite(float(L[1])), f"got L = {float(L[1])} for a NaN trajectory"


def test_chord_length_with_a_repeated_timestamp_is_still_the_chord_length(demo_2d):
    """The chord method is timing-independent: a bad timestamp must not change L (or, at the
    least, must raise an InvalidTrajectoryError naming index 1)."""
    pos, t = demo_2d.batch()
    pos, t = pos.repeat(2, 1, 1), t.repeat(2, 1)
    t[1, 40] = t[1, 39]
    try:
        _, L = arc_length(pos, t)
    except InvalidTrajectoryError as err:
        assert "index 1" in str(err)
        return
    assert math.isclose(float(L[1]), demo_2d.length, rel_tol=1e-12), float(L[1])
