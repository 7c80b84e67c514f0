"""Degenerate input (issue 2, point 6): each case gives a correct result or a project exception
that names the trajectory index and the problem, and a bad trajectory never changes the others.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest
import torch

from aldmp_torch.errors import ALDMPError, ConfigError, InvalidTrajectoryError
from aldmp_torch.primitives import (
    ALDMPConfig,
    BSplineConfig,
    DMPConfig,
    aldmp_to_dmp,
    fit_aldmp,
    fit_bspline,
    fit_dmp,
    rollout_aldmp,
    rollout_dmp,
)

pytestmark = pytest.mark.usefixtures("single_thread")

FITS = {
    "aldmp": (fit_aldmp, ALDMPConfig),  # the fused CPU kernel (backend="auto" on CPUs)
    "aldmp_torch": (functools.partial(fit_aldmp, backend="torch"), ALDMPConfig),
    "aldmp_adaptive": (fit_aldmp, lambda **kw: ALDMPConfig(method="adaptive", **kw)),
    "dmp": (fit_dmp, DMPConfig),
    "bspline": (fit_bspline, BSplineConfig),
}


def _float_fields(params) -> list[str]:
    """Names of the floating-point tensor fields of a parameter dataclass."""
    names = [f.name for f in dataclasses.fields(params)]
    return [n for n in names if torch.is_tensor(v := getattr(params, n)) and v.is_floating_point()]


# --- one bad trajectory in a batch ---------------------------------------------------------------

# kind -> (reason keyword in the message, sample named or None, fits it is bad for, config kw)
KINDS = {
    "nan_position": ("NaN or Inf", 50, ("aldmp", "aldmp_adaptive", "dmp", "bspline"), {}),
    "inf_position": ("NaN or Inf", 10, ("aldmp", "aldmp_adaptive", "dmp", "bspline"), {}),
    "nan_timestamp": ("NaN or Inf", 30, ("aldmp", "aldmp_adaptive", "dmp", "bspline"), {}),
    "repeated_timestamp": ("not strictly increasing", 40, ("aldmp", "dmp", "bspline"), {}),
    "decreasing_timestamp": ("not strictly increasing", 40, ("aldmp", "dmp", "bspline"), {}),
    "too_few_samples": ("too few samples", None, ("aldmp", "aldmp_adaptive", "dmp", "bspline"), {}),
    "zero_length": ("zero-length", None, ("aldmp", "aldmp_adaptive", "dmp"), {}),
    "start_equals_goal": (
        "coincide",
        None,
        ("aldmp", "aldmp_adaptive", "dmp"),
        {"scaling": "goal"},
    ),
    "only_two_moving_samples": ("only 2 samples move", None, ("aldmp", "aldmp_adaptive"), {}),
}
# The uniform method's torch reference gets every case of its fused CPU kernel.
KINDS = {
    kind: (kw, sample, fits + ("aldmp_torch",) * ("aldmp" in fits), cfg)
    for kind, (kw, sample, fits, cfg) in KINDS.items()
}
CASES = [(kind, fit) for kind, (_, _, fits, _) in KINDS.items() for fit in fits]


def _batch_with_bad(kit, kind: str):
    """Three 2-D demos of 200 samples; index 1 is spoilt as ``kind`` says."""
    demos = [
        kit.make_demo("curved_2d", "minimum_jerk"),
        kit.make_demo("sharp_2d", "minimum_jerk", duration=1.3),
        kit.make_demo("curved_2d", "bounded_speed", duration=0.8),
    ]
    pos, t, lengths = kit.pad_batch(demos)
    if kind == "nan_position":
        pos[1, 50, 0] = float("nan")
    elif kind == "inf_position":
        pos[1, 10, 1] = float("inf")
    elif kind == "nan_timestamp":
        t[1, 30] = float("nan")
    elif kind == "repeated_timestamp":
        t[1, 40] = t[1, 39]
    elif kind == "decreasing_timestamp":
        t[1, 40] = t[1, 38]
    elif kind == "too_few_samples":
        lengths[1] = 2
    elif kind == "zero_length":
        pos[1] = torch.tensor([0.3, -0.2], dtype=pos.dtype)
    elif kind == "start_equals_goal":
        bump = kit.make_demo("bump_2d", "minimum_jerk")
        pos[1] = torch.tensor(bump.positions)
    elif kind == "only_two_moving_samples":  # one jump: 2 samples span the whole path
        pos[1, :100] = torch.tensor([0.0, 0.0], dtype=pos.dtype)
        pos[1, 100:] = torch.tensor([1.0, 0.5], dtype=pos.dtype)
    else:  # pragma: no cover
        raise AssertionError(kind)
    return pos, t, lengths


@pytest.mark.parametrize(("kind", "fit_name"), CASES, ids=[f"{k}-{f}" for k, f in CASES])
def test_raise_names_the_trajectory_and_the_problem(kit, kind, fit_name):
    fit, cfg_cls = FITS[fit_name]
    keyword, sample, _, cfg_kw = KINDS[kind]
    pos, t, lengths = _batch_with_bad(kit, kind)
    with pytest.raises(InvalidTrajectoryError) as info:
        fit(pos, t, lengths, cfg_cls(**cfg_kw))
    err = info.value
    assert isinstance(err, ALDMPError) and isinstance(err, ValueError)
    assert [p.index for p in err.problems] == [1]
    assert "index 1" in str(err) and keyword in str(err)
    if sample is not None:
        assert err.problems[0].sample == sample
        assert f"sample {sample}" in str(err)


@pytest.mark.parametrize(("kind", "fit_name"), CASES, ids=[f"{k}-{f}" for k, f in CASES])
def test_skip_leaves_the_good_trajectories_untouched(kit, kind, fit_name):
    """Results of 0 and 2 equal the fit of the batch without 1; 1 is NaN and invalid."""
    fit, cfg_cls = FITS[fit_name]
    keyword, _, _, cfg_kw = KINDS[kind]
    cfg = cfg_cls(**cfg_kw)
    pos, t, lengths = _batch_with_bad(kit, kind)
    out = fit(pos, t, lengths, cfg, on_error="skip")
    assert out.valid.tolist() == [True, False, True]
    assert [p.index for p in out.problems] == [1] and keyword in out.problems[0].reason
    keep = [0, 2]
    ref = fit(pos[keep], t[keep], lengths[keep], cfg)
    for name in _float_fields(out):
        value = getattr(out, name)
        torch.testing.assert_close(value[keep], getattr(ref, name), rtol=1e-10, atol=1e-10)
        assert bool(torch.isnan(value[1]).all()), name


def test_raise_lists_every_bad_trajectory(kit):
    pos, t, lengths = _batch_with_bad(kit, "nan_position")
    pos = torch.cat([pos, pos[:1]], 0)
    t = torch.cat([t, t[:1]], 0)
    lengths = torch.cat([lengths, torch.tensor([2])])
    with pytest.raises(InvalidTrajectoryError) as info:
        fit_aldmp(pos, t, lengths)
    assert [p.index for p in info.value.problems] == [1, 3]
    assert "index 1" in str(info.value) and "index 3" in str(info.value)


@pytest.mark.parametrize("fit_name", ["aldmp", "aldmp_torch", "dmp", "bspline"])
def test_chunked_fits_report_problems_with_their_batch_index(kit, fit_name):
    """Chunks of 2: the bad trajectory at batch index 4 (in the third chunk) is reported as
    index 4, with on_error="skip" and "raise" alike."""
    fit, cfg_cls = FITS[fit_name]
    pos, t, lengths = _batch_with_bad(kit, "nan_position")
    pos = torch.cat([pos, pos], 0)
    t = torch.cat([t, t], 0)
    lengths = torch.cat([lengths, lengths])
    pos[1] = pos[0]  # only index 4 (the copy of 1) stays bad
    t[1] = t[0]
    out = fit(pos, t, lengths, cfg_cls(), on_error="skip", chunk_size=2)
    assert out.valid.tolist() == [True, True, True, True, False, True]
    assert [p.index for p in out.problems] == [4]
    with pytest.raises(InvalidTrajectoryError, match="index 4"):
        fit(pos, t, lengths, cfg_cls(), chunk_size=2)


def test_on_error_must_be_raise_or_skip(demo_2d):
    with pytest.raises(ConfigError, match="on_error"):
        fit_aldmp(*demo_2d.batch(), on_error="ignore")


def test_subset_renumbers_the_problems(kit):
    pos, t, lengths = _batch_with_bad(kit, "nan_position")
    out = fit_aldmp(pos, t, lengths, on_error="skip")
    sub = out.subset([1, 2])
    assert [p.index for p in sub.problems] == [0]
    assert sub.valid.tolist() == [False, True]
    assert out.subset([0, 2]).problems == []


def test_rollouts_of_a_batch_with_a_skipped_trajectory(kit):
    """Invalid primitives are integrated too and stay NaN; the others are as alone."""
    pos, t, lengths = _batch_with_bad(kit, "nan_position")
    params = fit_aldmp(pos, t, lengths, on_error="skip")
    roll = rollout_aldmp(params, 1e-3)
    assert bool(torch.isnan(roll.positions[1]).all())
    for b in (0, 2):
        single = rollout_aldmp(params.subset([b]), 1e-3)
        n = int(single.lengths[0])
        assert int(roll.lengths[b]) == n
        torch.testing.assert_close(roll.positions[b, :n], single.positions[0, :n])
    dmp = aldmp_to_dmp(params)
    assert dmp.valid.tolist() == [True, False, True]
    droll = rollout_dmp(dmp, 1e-3)
    assert bool(torch.isfinite(droll.positions[[0, 2]]).all())


# --- start == goal in some dimension --------------------------------------------------------------


@pytest.mark.parametrize("fit", [fit_aldmp, fit_dmp])
def test_goal_scaling_refuses_start_equal_goal_and_names_the_dimension(kit, fit):
    bump = kit.make_demo("bump_2d", "minimum_jerk")
    cfg = ALDMPConfig(scaling="goal") if fit is fit_aldmp else DMPConfig(scaling="goal")
    with pytest.raises(InvalidTrajectoryError, match="index 0") as info:
        fit(*bump.batch(), config=cfg)
    if fit is fit_aldmp:
        assert "dimension(s) [1]" in str(info.value)


@pytest.mark.parametrize("path", ["bump_2d", "circle_2d"])
def test_default_length_scaling_handles_start_equal_goal(kit, path):
    """Start == goal in one (arch) or all (closed circle) dimensions: fit and reproduce."""
    demo = kit.make_demo(path, "minimum_jerk")
    params = fit_aldmp(*demo.batch())
    assert params.config.scaling == "length" and bool(params.valid.all())
    assert bool(torch.isfinite(params.weights).all())
    _, y = kit.rollout_piece(rollout_aldmp(params))
    q = np.linspace(0.0, 1.0, 501)
    err = np.linalg.norm(
        kit.at_arc_fractions(y, q) - kit.at_arc_fractions(demo.positions, q), axis=1
    )
    big_l = float(params.length)
    assert err.max() < 0.005 * big_l
    assert np.linalg.norm(y[-1] - demo.positions[-1]) < 0.005 * big_l
    dmp = fit_dmp(*demo.batch())
    t_d, y_d = kit.rollout_piece(rollout_dmp(dmp))
    err_d = np.linalg.norm(kit.at_times(t_d, y_d, demo.times) - demo.positions, axis=1)
    assert err_d.max() < 0.005 * big_l


# --- stationary samples and pauses ------------------------------------------------------------------


@pytest.mark.parametrize("method", ["uniform", "adaptive"])
@pytest.mark.parametrize("timing", ["minimum_jerk", "bounded_speed"])
def test_a_pause_inside_does_not_change_the_weights(kit, method, timing):
    """Inserting 0.3 s of standstill keeps the path, so w, L, g, y0 stay; ``pause_duration``
    grows by exactly the inserted time.

    Bound: up to rounding when the demo never slows down. For a minimum-jerk demo the
    near-duplicate samples at its still ends are dropped by a threshold relative to the mean
    chord, which the pause's zero chords lower; which of them are kept may change. They lie
    within ~0.2 % of L of the ends, so the weights may move by a discretisation error far below
    the 2 % of the speed-invariance bound: 1 %.
    """
    demo = kit.make_demo("curved_2d", timing)
    paused = kit.insert_pause(demo, 100, 0.3)
    inserted = len(paused.times) - len(demo.times)
    assert inserted == 60
    cfg = ALDMPConfig(method=method)
    a = fit_aldmp(*demo.batch(), config=cfg)
    b = fit_aldmp(*paused.batch(), config=cfg)
    if timing == "bounded_speed":
        assert kit.rel_change(b.weights, a.weights) < 1e-9
        for name in ("length", "goal", "start", "z0"):
            torch.testing.assert_close(getattr(b, name), getattr(a, name), rtol=1e-9, atol=1e-12)
        added = float(b.pause_duration - a.pause_duration)
        assert math.isclose(added, inserted * demo.dt, rel_tol=1e-9)
    else:
        assert kit.rel_change(b.weights, a.weights) < 0.01
        torch.testing.assert_close(b.length, a.length, rtol=1e-3, atol=0)
        added = float(b.pause_duration - a.pause_duration)
        # the pause itself, plus or minus a few end samples: within 10 samples of 0.3 s
        assert abs(added - inserted * demo.dt) <= 10 * demo.dt
    assert math.isclose(float(b.duration), paused.duration, rel_tol=1e-12)


def test_a_pause_with_sensor_jitter_is_still_a_pause(kit, demo_bounded_2d):
    """Jitter of 1e-8 L during the standstill is far below 3 % of the mean speed."""
    paused = kit.insert_pause(demo_bounded_2d, 100, 0.3)
    rng = np.random.default_rng(0)
    pos = paused.positions.copy()
    pos[101:161] += 1e-8 * demo_bounded_2d.length * rng.standard_normal((60, 2))
    jittered = kit.Demo(paused.times, pos)
    a = fit_aldmp(*demo_bounded_2d.batch())
    b = fit_aldmp(*jittered.batch())
    assert kit.rel_change(b.weights, a.weights) < 1e-6
    assert math.isclose(float(b.pause_duration), 0.3, abs_tol=demo_bounded_2d.dt)


def test_still_ends_do_not_change_the_weights(kit, demo_bounded_2d):
    """0.2 s of standstill before and after the movement."""
    d = demo_bounded_2d
    m = int(round(0.2 / d.dt))
    pos = np.concatenate(
        [np.repeat(d.positions[:1], m, 0), d.positions, np.repeat(d.positions[-1:], m, 0)]
    )
    held = kit.Demo(np.arange(len(pos)) * d.dt, pos)
    a = fit_aldmp(*d.batch())
    b = fit_aldmp(*held.batch())
    assert kit.rel_change(b.weights, a.weights) < 1e-9
    torch.testing.assert_close(b.start, a.start)
    torch.testing.assert_close(b.goal, a.goal)
    assert math.isclose(float(b.pause_duration - a.pause_duration), 2 * m * d.dt, rel_tol=1e-9)
    assert math.isclose(float(b.duration), held.duration, rel_tol=1e-12)


def test_a_paused_demo_is_reproduced_in_space(kit, demo_2d):
    paused = kit.insert_pause(demo_2d, 80, 0.3)
    params = fit_aldmp(*paused.batch())
    _, y = kit.rollout_piece(rollout_aldmp(params))
    q = np.linspace(0.0, 1.0, 501)
    err = np.linalg.norm(
        kit.at_arc_fractions(y, q) - kit.at_arc_fractions(demo_2d.positions, q), axis=1
    )
    assert err.max() < 0.005 * float(params.length)


# --- too few samples ------------------------------------------------------------------------------


@pytest.mark.parametrize("fit_name", list(FITS))
@pytest.mark.parametrize("n_samples", [0, 1, 2])
def test_a_batch_of_too_short_trajectories(fit_name, n_samples):
    """K < 3 for the whole batch: the error names every index; skip gives all-NaN, invalid."""
    fit, cfg_cls = FITS[fit_name]
    pos = torch.rand(2, n_samples, 2, dtype=torch.float64)
    with pytest.raises(InvalidTrajectoryError, match="too few samples") as info:
        fit(pos, config=cfg_cls())
    assert [p.index for p in info.value.problems] == [0, 1]
    out = fit(pos, config=cfg_cls(), on_error="skip")
    assert out.valid.tolist() == [False, False]
    for name in _float_fields(out):
        assert bool(torch.isnan(getattr(out, name)).all()), name


@pytest.mark.parametrize("fit_name", list(FITS))
def test_min_samples_is_configurable(kit, fit_name):
    fit, cfg_cls = FITS[fit_name]
    demo = kit.make_demo("curved_2d", "bounded_speed", n_samples=8)
    assert bool(fit(*demo.batch(), config=cfg_cls()).valid.all())
    with pytest.raises(InvalidTrajectoryError, match="need at least 10"):
        fit(*demo.batch(), config=cfg_cls(min_samples=10))


def test_three_samples_are_enough(kit):
    demo = kit.make_demo("curved_2d", "bounded_speed", n_samples=3)
    for fit, _ in FITS.values():
        out = fit(*demo.batch())
        assert bool(out.valid.all())
        assert all(bool(torch.isfinite(getattr(out, n)).all()) for n in _float_fields(out))


# --- zero-length paths ------------------------------------------------------------------------------


def test_zero_length_path_has_correct_spline_and_unscaled_dmp():
    """A trajectory that never moves is a constant: the B-spline gives the constant and the
    DMP without scaling has zero forcing (its rollout stays put); AL-DMP has no L to use."""
    pos = torch.full((1, 50, 2), 0.25, dtype=torch.float64)
    spline = fit_bspline(pos)
    torch.testing.assert_close(
        spline.control_points, torch.full((1, 2, 20), 0.25, dtype=torch.float64)
    )
    dmp = fit_dmp(pos, config=DMPConfig(scaling="none"))
    assert float(dmp.weights.abs().max()) < 1e-9
    roll = rollout_dmp(dmp)
    torch.testing.assert_close(roll.positions, torch.full_like(roll.positions, 0.25))
    with pytest.raises(InvalidTrajectoryError, match="zero-length"):
        fit_aldmp(pos)


@pytest.mark.parametrize("backend", ["auto", "torch"])
def test_a_path_below_the_coordinate_rounding_says_how_to_fix_it(kit, backend):
    """A 1 m movement at 10^6 m from the origin in float32 (resolution 0.06 m) is reported as
    what it is, with the remedy, not as a trajectory that never moves."""
    pos, t = kit.make_demo("curved_2d", "minimum_jerk").batch(torch.float32)
    with pytest.raises(InvalidTrajectoryError, match="centre the data") as info:
        fit_aldmp(pos + 1e6, t, backend=backend)
    assert "rounding level of torch.float32" in str(info.value)
    assert bool(fit_aldmp(pos.double() + 1e6, t.double(), backend=backend).valid.all())


def test_nan_in_padding_is_not_a_problem(kit):
    demos = [
        kit.make_demo("curved_2d", "minimum_jerk", 120),
        kit.make_demo("sharp_2d", "minimum_jerk", 90),
    ]
    pos, t, lengths = kit.pad_batch(demos, k_max=150)  # NaN positions, t = -7 in the padding
    for fit, _ in FITS.values():
        out = fit(pos, t, lengths)
        assert bool(out.valid.all()) and out.problems == []
