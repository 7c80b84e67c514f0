"""Reproduction: Algorithm 1 (AL-DMP at a constant time step), DMP integration, AL-DMP -> DMP.

Error bounds (all as a fraction of the path length L, maximum over the trajectory):

* In space, at matched arc-length fractions: 0.5 %. Euler with ~1000 steps of ~L / 1000 in arc
  length is first order, O(1e-3); the fit residual of 20 basis functions is smaller.
* In time, at the demo's timestamps: 0.5 % for a demo whose speed stays in [0.5, 1.5] x mean
  (the speed profile of eq. 27 fits it well); 8 % for a minimum-jerk demo. Its speed grows like
  s^(2/3) from zero at both ends, which the Gaussians of eq. (27) cannot follow, so the
  reproduction leaves the start too early and runs ~3-4 % short in time (bound 5 %); measured
  5-5.7 % of L.
* Goal at the end of the phase (x = exp(-alpha_x)): 0.5 %.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from aldmp_torch.errors import ConfigError
from aldmp_torch.primitives import (
    ALDMPConfig,
    DMPConfig,
    aldmp_to_dmp,
    fit_aldmp,
    fit_dmp,
    rollout_aldmp,
    rollout_dmp,
)

CASES = [
    ("curved_2d", "minimum_jerk"),
    ("helix_3d", "minimum_jerk"),
    ("curved_2d", "bounded_speed"),
    ("helix_3d", "bounded_speed"),
]
IDS = [f"{p}-{t}" for p, t in CASES]
TIME_BOUND = {"minimum_jerk": 0.08, "bounded_speed": 0.005}
DURATION_BOUND = {"minimum_jerk": 0.05, "bounded_speed": 0.01}

pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.fixture(scope="module")
def fitted(kit):
    """``fitted(path, timing)`` -> (demo, AL-DMP params, rollout with the fitted speed)."""
    cache = {}

    def get(path: str, timing: str):
        if (path, timing) not in cache:
            demo = kit.make_demo(path, timing)
            params = fit_aldmp(*demo.batch())
            cache[path, timing] = (demo, params, rollout_aldmp(params))
        return cache[path, timing]

    return get


def _max_dist(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b, axis=1).max())


# --- Algorithm 1 ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("path", "timing"), CASES, ids=IDS)
def test_reproduction_in_space(kit, fitted, path, timing):
    demo, params, roll = fitted(path, timing)
    _, y = kit.rollout_piece(roll)
    q = np.linspace(0.0, 1.0, 501)
    err = _max_dist(kit.at_arc_fractions(y, q), kit.at_arc_fractions(demo.positions, q))
    big_l = float(params.length)
    assert err < 0.005 * big_l
    assert abs(np.linalg.norm(np.diff(y, axis=0), axis=1).sum() / big_l - 1) < 0.005


@pytest.mark.parametrize(("path", "timing"), CASES, ids=IDS)
def test_reproduction_in_time(kit, fitted, path, timing):
    demo, params, roll = fitted(path, timing)
    t, y = kit.rollout_piece(roll)
    err = _max_dist(kit.at_times(t, y, demo.times), demo.positions)
    assert err < TIME_BOUND[timing] * float(params.length)
    assert abs(t[-1] / demo.duration - 1) < DURATION_BOUND[timing]


@pytest.mark.parametrize(("path", "timing"), CASES, ids=IDS)
def test_goal_is_reached_at_the_end_of_the_phase(kit, fitted, path, timing):
    demo, params, roll = fitted(path, timing)
    n = int(roll.lengths[0])
    x_end = math.exp(-params.config.alpha_x)
    assert float(roll.phase[0, n - 1]) <= x_end < float(roll.phase[0, n - 2])
    assert float(roll.phase[0, 0]) == 1.0
    end = roll.positions[0, n - 1]
    assert float(torch.linalg.vector_norm(end - params.goal[0])) < 0.005 * float(params.length)
    gap_demo = np.linalg.norm(end.numpy() - demo.positions[-1])  # the demonstrated final position
    assert gap_demo < 0.005 * float(params.length)


def test_euler_steps_of_algorithm_1(fitted):
    """Constant step dt; y_{i+1} = y_i + y_dot_i dt with y_dot the returned robot velocity."""
    _, params, _ = fitted("helix_3d", "bounded_speed")
    dt = 2e-3
    roll = rollout_aldmp(params, dt)
    n = int(roll.lengths[0])
    times = roll.times[0, :n]
    torch.testing.assert_close(times, dt * torch.arange(n, dtype=torch.float64))
    y, v = roll.positions[0, :n], roll.velocities[0, :n]
    torch.testing.assert_close(y[1:], y[:-1] + v[:-1] * dt, rtol=1e-12, atol=1e-12)
    assert bool((roll.phase[0, 1:n] < roll.phase[0, : n - 1]).all())
    assert roll.positions.shape[:2] == roll.velocities.shape[:2] == roll.times.shape


@pytest.mark.parametrize("speed", [1.0, 0.25, "callable"])
def test_spatial_course_does_not_depend_on_the_speed(kit, fitted, speed):
    """Eqs. (37)-(39): every equation is multiplied by s_dot, the path stays the same.

    With a constant speed c the duration is L / c (for c = 1, dt equals the arc-length step).
    """
    _, params, roll = fitted("curved_2d", "minimum_jerk")
    big_l = float(params.length)
    if speed == "callable":
        speed_arg = lambda x: 0.3 + 2.0 * x * (1.0 - x)  # noqa: E731
    else:
        speed_arg = speed
    step = big_l / 1000 / (speed if isinstance(speed, float) else 1.0)  # ~L / 1000 per step
    other = rollout_aldmp(params, step, speed=speed_arg)
    _, y_ref = kit.rollout_piece(roll)
    t, y = kit.rollout_piece(other)
    q = np.linspace(0.0, 1.0, 501)
    err = _max_dist(kit.at_arc_fractions(y, q), kit.at_arc_fractions(y_ref, q))
    assert err < 0.005 * big_l
    if speed != "callable":
        assert abs(t[-1] * speed / big_l - 1) < 0.01


def test_tensor_speed_and_step_per_trajectory(kit):
    demos = [
        kit.make_demo("curved_2d", "bounded_speed"),
        kit.make_demo("sharp_2d", "bounded_speed"),
    ]
    pos, t, lengths = kit.pad_batch(demos)
    params = fit_aldmp(pos, t, lengths)
    speed = torch.tensor([1.0, 2.0], dtype=torch.float64)
    roll = rollout_aldmp(params, torch.tensor([1e-3, 2e-3], dtype=torch.float64), speed=speed)
    for b in range(2):
        tb, _ = kit.rollout_piece(roll, b)
        assert abs(tb[-1] * float(speed[b]) / float(params.length[b]) - 1) < 0.01


def test_fixed_duration_runs_for_that_long(fitted):
    _, params, _ = fitted("curved_2d", "bounded_speed")
    roll = rollout_aldmp(params, 1e-3, duration=0.5)
    n = int(roll.lengths[0])
    assert math.isclose(float(roll.times[0, n - 1]), 0.5, abs_tol=1e-3)


def test_batched_rollout_equals_one_at_a_time(kit):
    demos = [
        kit.make_demo("curved_2d", "minimum_jerk", n_samples=200),
        kit.make_demo("helix_3d", "bounded_speed", n_samples=150, duration=1.5),
        kit.make_demo("sharp_2d", "bounded_speed", n_samples=120, duration=0.7),
    ]
    pos, t, lengths = kit.pad_batch(demos)
    params = fit_aldmp(pos, t, lengths)
    roll = rollout_aldmp(params)
    for b in range(3):
        single = rollout_aldmp(params.subset([b]))
        n = int(single.lengths[0])
        assert int(roll.lengths[b]) == n
        torch.testing.assert_close(roll.positions[b, :n], single.positions[0, :n])
        torch.testing.assert_close(roll.times[b, :n], single.times[0, :n])
        # padding repeats the final state
        rest = roll.positions[b, n:]
        torch.testing.assert_close(rest, single.positions[0, n - 1].expand_as(rest))


def test_rollout_follows_the_dtype(kit, demo_bounded_2d, dtype):
    """float32 integration of ~1000 Euler steps: rounding accumulates to ~1e-4 L at most."""
    p64 = fit_aldmp(*demo_bounded_2d.batch())
    p = fit_aldmp(*demo_bounded_2d.batch(dtype))
    roll = rollout_aldmp(p)
    assert roll.positions.dtype == dtype and roll.times.dtype == dtype
    ref = rollout_aldmp(p64)
    q = np.linspace(0.0, 1.0, 201)
    a = kit.at_arc_fractions(kit.rollout_piece(roll)[1], q)
    b = kit.at_arc_fractions(kit.rollout_piece(ref)[1], q)
    assert _max_dist(a, b) < 1e-3 * float(p64.length)


def test_round_trip_fit_of_the_reproduction(fitted):
    """Fitting the reproduced trajectory gives back the weights: O(1e-3) trajectory error
    through two derivatives: bound 2 % on w, 5 % on v (v comes from first differences at the
    1000 rollout samples, whose ends are slow)."""
    for case in CASES:
        _, params, roll = fitted(*case)
        n = int(roll.lengths[0])
        again = fit_aldmp(roll.positions[:, :n], roll.times[:, :n])
        num = torch.linalg.vector_norm(again.weights - params.weights)
        assert float(num / torch.linalg.vector_norm(params.weights)) < 0.02, case
        num_v = torch.linalg.vector_norm(again.speed_weights - params.speed_weights)
        assert float(num_v / torch.linalg.vector_norm(params.speed_weights)) < 0.05, case


@pytest.mark.parametrize("bad", [{"dt": -1e-3}, {"speed": -1.0}, {"dt": torch.ones(3)}])
def test_invalid_rollout_arguments_are_config_errors(fitted, bad):
    _, params, _ = fitted("curved_2d", "bounded_speed")
    with pytest.raises(ConfigError):
        rollout_aldmp(params, **bad)


# --- standard DMP ------------------------------------------------------------------------------


@pytest.mark.parametrize(("path", "timing"), CASES, ids=IDS)
def test_rollout_dmp_reproduces_the_dmp_fit(kit, path, timing):
    """DMP in time, Euler with tau / 1000: 0.5 % of L at the demo's timestamps."""
    demo = kit.make_demo(path, timing)
    params = fit_dmp(*demo.batch())
    roll = rollout_dmp(params)
    t, y = kit.rollout_piece(roll)
    big_l = float(params.length)
    assert math.isclose(t[-1], float(params.tau), rel_tol=1e-6)
    assert _max_dist(kit.at_times(t, y, demo.times), demo.positions) < 0.005 * big_l
    assert np.linalg.norm(y[-1] - demo.positions[-1]) < 0.005 * big_l
    n = int(roll.lengths[0])
    assert math.isclose(float(roll.phase[0, n - 1]), math.exp(-2.0), rel_tol=0.005)


def test_dmp_converges_to_the_goal_beyond_tau(demo_bounded_2d):
    """Eqs. (1)-(3) have a unique attractor y = g: after 6 tau (x ~ 6e-6) y sits on g."""
    params = fit_dmp(*demo_bounded_2d.batch())
    roll = rollout_dmp(params, 3e-3, duration=6.0)
    n = int(roll.lengths[0])
    gap = float(torch.linalg.vector_norm(roll.positions[0, n - 1] - params.goal[0]))
    assert gap < 1e-3 * float(params.length)


def test_batched_dmp_rollout_equals_one_at_a_time(kit):
    demos = [
        kit.make_demo("curved_2d", "minimum_jerk", n_samples=200, duration=1.0),
        kit.make_demo("sharp_2d", "bounded_speed", n_samples=150, duration=0.6),
    ]
    pos, t, lengths = kit.pad_batch(demos)
    params = fit_dmp(pos, t, lengths)
    roll = rollout_dmp(params, 1e-3)
    for b in range(2):
        single = rollout_dmp(params.subset([b]), 1e-3)
        n = int(single.lengths[0])
        assert int(roll.lengths[b]) == n
        torch.testing.assert_close(roll.positions[b, :n], single.positions[0, :n])


def test_round_trip_dmp_fit_of_its_reproduction(kit):
    for case in CASES:
        demo = kit.make_demo(*case)
        params = fit_dmp(*demo.batch())
        roll = rollout_dmp(params)
        n = int(roll.lengths[0])
        again = fit_dmp(roll.positions[:, :n], roll.times[:, :n])
        num = torch.linalg.vector_norm(again.weights - params.weights)
        assert float(num / torch.linalg.vector_norm(params.weights)) < 0.02, case


# --- AL-DMP -> DMP (Sec. 7) ----------------------------------------------------------------------


@pytest.mark.parametrize(("path", "timing"), CASES[1:3], ids=IDS[1:3])
def test_aldmp_to_dmp_reproduces_the_aldmp(kit, fitted, path, timing):
    _, params, roll = fitted(path, timing)
    dmp = aldmp_to_dmp(params)
    assert isinstance(dmp.config, DMPConfig)
    assert dmp.config.n_basis == params.config.n_basis
    assert dmp.config.alpha_z == params.config.alpha_z
    assert bool(dmp.valid.all())
    t_al, y_al = kit.rollout_piece(roll)
    assert math.isclose(float(dmp.tau), t_al[-1], rel_tol=0.01)
    t_d, y_d = kit.rollout_piece(rollout_dmp(dmp))
    err = _max_dist(kit.at_times(t_d, y_d, t_al), y_al)
    assert err < 0.005 * float(params.length)


def test_aldmp_to_dmp_respects_a_given_configuration(fitted):
    _, params, _ = fitted("curved_2d", "bounded_speed")
    dmp = aldmp_to_dmp(params, dmp_config=DMPConfig(n_basis=12, scaling="none"))
    assert dmp.weights.shape == (1, 2, 12)
    assert dmp.config.scaling == "none"


@pytest.mark.parametrize("scaling", ["goal", "none"])
def test_other_scalings_reproduce_the_same_path(kit, fitted, scaling):
    demo, params, roll = fitted("helix_3d", "bounded_speed")
    other = fit_aldmp(*demo.batch(), config=ALDMPConfig(scaling=scaling))
    _, y = kit.rollout_piece(rollout_aldmp(other))
    _, y_ref = kit.rollout_piece(roll)
    q = np.linspace(0.0, 1.0, 201)
    err = _max_dist(kit.at_arc_fractions(y, q), kit.at_arc_fractions(y_ref, q))
    assert err < 1e-3 * float(params.length)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_rollouts_follow_the_device(fitted):
    _, params, roll = fitted("curved_2d", "bounded_speed")
    gpu = rollout_aldmp(params.to("cuda"))
    assert gpu.positions.device.type == "cuda"
    torch.testing.assert_close(gpu.positions.cpu(), roll.positions, rtol=1e-8, atol=1e-10)
    d = aldmp_to_dmp(params.to("cuda"))
    assert rollout_dmp(d).positions.device.type == "cuda"


def test_small_rollouts_run_on_one_thread_and_restore_the_setting():
    """The step loop of a small batch runs on one intra-op thread; the setting is restored and
    the result is the same as with the caller's thread count."""
    from aldmp_torch.primitives import fit_aldmp, rollout_aldmp
    from aldmp_torch.primitives._threads import intra_op_threads, threads_for

    assert threads_for(10) == 1 and threads_for(10**6) is None
    u = torch.linspace(0, 1, 60, dtype=torch.float64)
    pos = torch.stack([u, torch.sin(3 * u), u**2], -1).unsqueeze(0).repeat(3, 1, 1)
    pos = pos + 0.01 * torch.arange(3, dtype=torch.float64).view(3, 1, 1)
    params = fit_aldmp(pos)
    before = torch.get_num_threads()
    one = rollout_aldmp(params)
    assert torch.get_num_threads() == before
    with intra_op_threads(1):
        ref = rollout_aldmp(params)
    assert torch.equal(one.positions, ref.positions) and torch.equal(one.lengths, ref.lengths)
