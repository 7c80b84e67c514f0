"""AL-DMP estimation (eqs. 9-28): speed invariance, the two derivative methods, batching, dtypes.

Tolerances, and where they come from:

* Speed invariance, 2 % relative change of ``w`` (issue 2). The weights of an AL-DMP depend on
  the path only; what changes under a re-timing is the discretisation (where the samples fall
  along the path), so the bound holds for paths that 200 samples resolve (max curvature x length
  up to ~11 here) and, for a sharply turning path, once the sampling is dense enough.
* ``method="adaptive"`` (eq. 20) is a first-order difference with an arc-length step between
  ``delta L`` and ``delta L`` plus one chord, so its weights carry an O(delta + h / L) error that
  moves when the samples move: bound 5 % (= 5 delta at the default delta = 0.01) under the warp and
  between the two methods.
* float32 against float64: the inputs are rounded to ~6e-8 relative; second derivatives over
  steps of ~L / 200 amplify that by ~(200)^2, i.e. ~2e-3 absolute on curvatures of order 1-10:
  bound 1e-3 relative on ``w``; quantities without second derivatives (``L``, ``v``, ``z0``) 1e-5.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from aldmp_torch.errors import ConfigError
from aldmp_torch.primitives import (
    ALDMPConfig,
    ALDMPParams,
    fit_aldmp,
    fit_bspline,
    fit_dmp,
)

FIELDS = (
    "weights",
    "speed_weights",
    "length",
    "goal",
    "start",
    "z0",
    "amplitude",
    "duration",
    "pause_duration",
)
SMOOTH_PATHS = ["curved_2d", "helix_3d"]

pytestmark = pytest.mark.usefixtures("single_thread")


def _fit(demo, method="uniform", dtype=torch.float64, **cfg):
    pos, t = demo.batch(dtype)
    return fit_aldmp(pos, t, config=ALDMPConfig(method=method, **cfg))


@pytest.fixture(scope="module")
def base(kit):
    """``base(path, method)`` -> (minimum-jerk demo of 200 samples, its fit), cached."""
    cache = {}

    def get(path: str, method: str = "uniform"):
        if (path, method) not in cache:
            demo = kit.make_demo(path, "minimum_jerk")
            cache[path, method] = (demo, _fit(demo, method))
        return cache[path, method]

    return get


# --- the paper's warp (Sec. 6.1, Figure 1) -------------------------------------------------------


def test_paper_warp_helpers_are_what_section_6_1_describes(kit, demo_2d):
    big_t = kit.paper_warp_duration(1.0)
    assert math.isclose(float(kit.paper_warp(big_t)), 1.0, rel_tol=1e-12)
    assert float(kit.paper_warp(0.0)) == 0.0
    # the speed factor sigma'(t') = 2 (t' + 1) exp((t' + 1)^2 - 2), by central differences
    for tp in (0.0, 0.25, big_t):
        h = 1e-6
        num = (kit.paper_warp(tp + h) - kit.paper_warp(tp - h)) / (2 * h)
        assert math.isclose(num, 2 * (tp + 1) * math.exp((tp + 1) ** 2 - 2), rel_tol=1e-6)
    warped = kit.warp_demo(demo_2d, kit.paper_warp, big_t)
    assert warped.dt <= demo_2d.dt + 1e-15 and warped.times[-1] == big_t
    exact = kit.PATHS["curved_2d"](kit.minimum_jerk(kit.paper_warp(warped.times)))
    assert np.abs(warped.positions - exact).max() < 1e-6  # the cubic re-timing is accurate


@pytest.mark.parametrize("path", SMOOTH_PATHS)
def test_paper_warp_keeps_aldmp_weights_while_dmp_and_bspline_change(kit, base, path):
    """Figure 1: the warp changes DMP and B-spline parameters, not the AL-DMP weights."""
    demo, ref = base(path)
    warped = kit.warp_demo(demo, kit.paper_warp, kit.paper_warp_duration(demo.duration))
    pos, t = demo.batch()
    wpos, wt = warped.batch()
    d_aldmp = kit.rel_change(fit_aldmp(wpos, wt).weights, ref.weights)
    d_dmp = kit.rel_change(fit_dmp(wpos, wt).weights, fit_dmp(pos, t).weights)
    d_bspline = kit.rel_change(
        fit_bspline(wpos, wt).control_points, fit_bspline(pos, t).control_points
    )
    assert d_aldmp < 0.02
    assert d_dmp > 10 * d_aldmp and d_dmp > 0.2, (d_dmp, d_aldmp)
    assert d_bspline > 10 * d_aldmp and d_bspline > 0.1, (d_bspline, d_aldmp)


@pytest.mark.parametrize("path", SMOOTH_PATHS)
def test_paper_warp_with_the_adaptive_method_of_eq_20(kit, base, path):
    """Eq. (20): O(delta + h / L) error that moves with the samples; bound 5 %."""
    demo, ref = base(path, "adaptive")
    warped = kit.warp_demo(demo, kit.paper_warp, kit.paper_warp_duration(demo.duration))
    assert kit.rel_change(_fit(warped, "adaptive").weights, ref.weights) < 0.05


def test_sharp_turn_is_invariant_once_densely_sampled(kit):
    """A tight turn (curvature x length ~37) is resolved less well by 200 samples; the change
    caused by the warp is a discretisation error, so it must not grow with density, and the
    2 % bound must hold at 800 samples."""
    changes = []
    for n in (200, 800):
        demo = kit.make_demo("sharp_2d", "minimum_jerk", n_samples=n)
        warped = kit.warp_demo(demo, kit.paper_warp, kit.paper_warp_duration(1.0))
        changes.append(kit.rel_change(_fit(warped).weights, _fit(demo).weights))
    assert changes[1] < 0.02
    assert changes[1] <= 1.1 * changes[0], changes


# --- random smooth monotone warps (hypothesis) ---------------------------------------------------


@settings(max_examples=25, deadline=None)
@given(
    path=st.sampled_from(SMOOTH_PATHS),
    amplitudes=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
    phases=st.lists(st.floats(0.0, 2 * math.pi), min_size=3, max_size=3),
    log_scale=st.floats(math.log(0.5), math.log(2.0)),
)
def test_random_time_warps_keep_aldmp_weights(kit, base, path, amplitudes, phases, log_scale):
    """Speed multiplied by a random smooth factor in [0.5 e^-1.5, 2 e^1.5], sampled at the
    original time step: the AL-DMP weights move by less than 2 %."""
    demo, ref = base(path)
    sigma, new_duration = kit.random_speed_warp(
        amplitudes, phases, math.exp(log_scale), demo.duration
    )
    warped = kit.warp_demo(demo, sigma, new_duration)
    params = _fit(warped)
    assert bool(params.valid.all())
    assert kit.rel_change(params.weights, ref.weights) < 0.02
    # L is the chord length of the samples: a polyline falls short of the arc by ~(kappa h)^2 / 24
    # per chord, up to ~1 % where the warp spreads the samples of the tighter bends
    assert math.isclose(float(params.length), float(ref.length), rel_tol=1e-2)


@settings(max_examples=20, deadline=None)
@given(
    scale=st.floats(0.2, 5.0),
    shift=st.floats(-10.0, 10.0),
    method=st.sampled_from(["uniform", "adaptive"]),
)
def test_uniform_time_scaling_and_shift_leave_weights_unchanged(base, scale, shift, method):
    """Same samples, timestamps a t + b: w depends on the path only, T scales by a."""
    demo, ref = base("curved_2d", method)
    pos, t = demo.batch()
    p = fit_aldmp(pos, scale * t + shift, config=ALDMPConfig(method=method))
    torch.testing.assert_close(p.weights, ref.weights, rtol=1e-9, atol=1e-9)
    torch.testing.assert_close(p.length, ref.length, rtol=1e-12, atol=0)
    torch.testing.assert_close(p.duration, scale * ref.duration, rtol=1e-9, atol=0)


# --- the two derivative methods ------------------------------------------------------------------


@pytest.mark.parametrize("path", SMOOTH_PATHS)
def test_uniform_and_adaptive_methods_agree_on_smooth_data(kit, base, path):
    """200 samples, delta = 0.01: the two estimates differ by O(delta); bound 5 %."""
    _, uniform = base(path, "uniform")
    _, adaptive = base(path, "adaptive")
    assert kit.rel_change(adaptive.weights, uniform.weights) < 0.05
    # L (eq. 18) and the speed profile (eqs. 27-28) involve no arc-length derivative
    torch.testing.assert_close(adaptive.length, uniform.length, rtol=1e-12, atol=0)
    torch.testing.assert_close(adaptive.speed_weights, uniform.speed_weights, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("path", SMOOTH_PATHS)
def test_method_difference_shrinks_with_denser_data_and_smaller_delta(kit, path):
    """Samples x2 and delta / 2 per step: the O(delta) difference must not grow, and over a
    4x smaller delta it must at least drop by a quarter (first order would give 1/4)."""
    diffs = []
    for n, delta in ((200, 0.01), (400, 0.005), (800, 0.0025)):
        demo = kit.make_demo(path, "minimum_jerk", n_samples=n)
        diffs.append(
            kit.rel_change(_fit(demo, "adaptive", delta=delta).weights, _fit(demo).weights)
        )
    assert diffs[1] <= 1.1 * diffs[0] and diffs[2] <= 1.1 * diffs[1], diffs
    assert diffs[2] <= 0.75 * diffs[0], diffs


# --- geometric invariances -----------------------------------------------------------------------


def _rotation(a: float, b: float, c: float) -> torch.Tensor:
    ca, sa, cb, sb, cc, sc = (
        math.cos(a),
        math.sin(a),
        math.cos(b),
        math.sin(b),
        math.cos(c),
        math.sin(c),
    )
    rx = torch.tensor([[1, 0, 0], [0, ca, -sa], [0, sa, ca]], dtype=torch.float64)
    ry = torch.tensor([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]], dtype=torch.float64)
    rz = torch.tensor([[cc, -sc, 0], [sc, cc, 0], [0, 0, 1]], dtype=torch.float64)
    return rz @ ry @ rx


@settings(max_examples=20, deadline=None)
@given(
    angles=st.lists(st.floats(-math.pi, math.pi), min_size=3, max_size=3),
    scale=st.floats(0.1, 10.0),
    offset=st.lists(st.floats(-5.0, 5.0), min_size=3, max_size=3),
    method=st.sampled_from(["uniform", "adaptive"]),
)
def test_rigid_motion_and_scaling_of_the_path(kit, base, angles, scale, offset, method):
    """scaling='length': y -> c R y + o gives L -> c L and w_i -> R w_i (eqs. 9-10, 23)."""
    demo, ref = base("helix_3d", method)
    rot = _rotation(*angles)
    pos, t = demo.batch()
    moved = scale * pos @ rot.T + torch.tensor(offset, dtype=torch.float64)
    p = fit_aldmp(moved, t, config=ALDMPConfig(method=method))
    expected = torch.einsum("ij,bjn->bin", rot, ref.weights)
    assert kit.rel_change(p.weights, expected) < 1e-6
    torch.testing.assert_close(p.length, scale * ref.length, rtol=1e-10, atol=0)


def test_scalings_differ_only_by_the_diagonal_amplitude(demo_3d):
    """F(x) is the same for every scaling: w_goal (g - y0) = w_length L = w_none (eq. 4)."""
    fits = {s: _fit(demo_3d, scaling=s) for s in ("length", "goal", "none")}
    f_len = fits["length"].weights * fits["length"].amplitude.unsqueeze(-1)
    f_goal = fits["goal"].weights * fits["goal"].amplitude.unsqueeze(-1)
    torch.testing.assert_close(f_goal, f_len, rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(fits["none"].weights, f_len, rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(
        fits["goal"].amplitude, fits["goal"].goal - fits["goal"].start, rtol=0, atol=0
    )
    torch.testing.assert_close(
        fits["length"].amplitude, fits["length"].length.expand(1, 3), rtol=0, atol=0
    )


# --- fitted quantities ---------------------------------------------------------------------------


def test_fitted_constants_of_a_demonstration(demo_bounded_2d):
    p = _fit(demo_bounded_2d)
    pos, _ = demo_bounded_2d.batch()
    torch.testing.assert_close(p.start, pos[:, 0])
    torch.testing.assert_close(p.goal, pos[:, -1])
    assert math.isclose(float(p.length), demo_bounded_2d.length, rel_tol=1e-12)
    assert math.isclose(float(p.duration), 1.0, rel_tol=1e-12)
    assert float(p.pause_duration) == 0.0
    # z = L y' and y' is the unit tangent (eq. 8): ||z0|| = L, along the first chord
    z0 = p.z0[0].numpy()
    assert math.isclose(np.linalg.norm(z0), float(p.length), rel_tol=1e-2)
    first = demo_bounded_2d.positions[1] - demo_bounded_2d.positions[0]
    cos = float(z0 @ first / (np.linalg.norm(z0) * np.linalg.norm(first)))
    assert cos > 0.999


@pytest.mark.parametrize("method", ["uniform", "adaptive"])
def test_goal_and_start_are_the_end_samples_of_a_point_to_point_demo(demo_2d, method):
    """Minimum-jerk demo: the still ends are skipped for the derivatives, but g and y0 are
    still the demonstration's last and first positions (up to rounding)."""
    p = _fit(demo_2d, method)
    pos, _ = demo_2d.batch()
    torch.testing.assert_close(p.start, pos[:, 0], rtol=0, atol=1e-12)
    torch.testing.assert_close(p.goal, pos[:, -1], rtol=0, atol=1e-12)


def test_params_shapes_and_container_api(kit):
    demos = [kit.make_demo("helix_3d", "minimum_jerk", n) for n in (90, 120, 150)]
    pos, t, lengths = kit.pad_batch(demos)
    cfg = ALDMPConfig(n_basis=12, n_speed_basis=7)
    p = fit_aldmp(pos, t, lengths, cfg)
    assert isinstance(p, ALDMPParams) and p.config == cfg
    assert p.batch_size == 3 and p.dim == 3
    assert p.weights.shape == (3, 3, 12) and p.speed_weights.shape == (3, 7)
    for name in ("length", "duration", "pause_duration", "valid"):
        assert getattr(p, name).shape == (3,)
    for name in ("goal", "start", "z0", "amplitude"):
        assert getattr(p, name).shape == (3, 3)
    flat = p.flat_weights()
    assert flat.shape == (3, 36)
    torch.testing.assert_close(flat[:, 12:24], p.weights[:, 1, :])  # dimension-major
    sub = p.subset([2, 0])
    torch.testing.assert_close(sub.weights, p.weights[[2, 0]])
    p32 = p.to(torch.float32)
    assert p32.weights.dtype == torch.float32 and p32.valid.dtype == torch.bool


def test_missing_timestamps_mean_uniform_steps_of_dt(demo_2d):
    pos, t = demo_2d.batch()
    a = fit_aldmp(pos, dt=demo_2d.dt)
    b = fit_aldmp(pos, t)
    for name in FIELDS:
        torch.testing.assert_close(getattr(a, name), getattr(b, name))


@pytest.mark.parametrize(
    "bad",
    [
        {"scaling": "unit"},
        {"method": "spline"},
        {"delta": 0.0},
        {"delta": 1.5},
        {"n_basis": 0},
        {"alpha_x": -1.0},
        {"min_samples": 2},
        {"n_resample": 3},
        {"regularization": -1.0},
    ],
)
def test_invalid_configuration_is_a_config_error(demo_2d, bad):
    pos, _ = demo_2d.batch()
    with pytest.raises(ConfigError):
        fit_aldmp(pos, config=ALDMPConfig(**bad))


# --- batching, ragged batches, dtype and device ----------------------------------------------------


@pytest.mark.parametrize(
    ("method", "backend"), [("uniform", "auto"), ("uniform", "torch"), ("adaptive", "auto")]
)
def test_ragged_batch_equals_its_unpadded_pieces(kit, method, backend, dtype):
    demos = [
        kit.make_demo("curved_2d", "minimum_jerk", n_samples=200),
        kit.make_demo("helix_3d", "bounded_speed", n_samples=150, duration=2.0),
        kit.make_demo("sharp_2d", "minimum_jerk", n_samples=97, duration=0.5),
        kit.make_demo("helix_3d", "minimum_jerk", n_samples=180),
    ]
    pos, t, lengths = kit.pad_batch(demos, k_max=230, dtype=dtype)  # garbage padding
    batch = fit_aldmp(pos, t, lengths, ALDMPConfig(method=method), backend=backend)
    assert bool(batch.valid.all())
    tol = dict(rtol=1e-9, atol=1e-9) if dtype == torch.float64 else dict(rtol=1e-4, atol=1e-4)
    for i, d in enumerate(demos):
        n = len(d.times)
        single = fit_aldmp(
            pos[i : i + 1, :n], t[i : i + 1, :n], config=ALDMPConfig(method=method), backend=backend
        )
        for name in FIELDS:
            torch.testing.assert_close(getattr(batch, name)[i], getattr(single, name)[0], **tol)


def test_equal_length_batch_equals_one_at_a_time(kit):
    demos = [kit.make_demo(p, tm) for p in SMOOTH_PATHS for tm in kit.TIMINGS]
    demos = [kit.Demo(d.times, d.positions[:, :2]) for d in demos]
    pos = torch.stack([torch.tensor(d.positions) for d in demos])
    t = torch.stack([torch.tensor(d.times) for d in demos])
    batch = fit_aldmp(pos, t)
    for i in range(len(demos)):
        single = fit_aldmp(pos[i : i + 1], t[i : i + 1])
        for name in FIELDS:
            torch.testing.assert_close(getattr(batch, name)[i], getattr(single, name)[0])


def test_outputs_follow_the_input_dtype(demo_3d, dtype):
    pos, t = demo_3d.batch(dtype)
    p = fit_aldmp(pos, t)
    for name in FIELDS:
        assert getattr(p, name).dtype == dtype, name
    assert p.valid.dtype == torch.bool


def test_the_torch_backend_is_differentiable(kit):
    """Gradients of w and v with respect to the samples, checked against finite differences
    (the sample selection is piecewise constant and does not change over the tiny steps)."""
    pos, t = kit.make_demo("curved_2d", "bounded_speed", n_samples=15).batch()
    cfg = ALDMPConfig(n_basis=4, n_speed_basis=3)

    def fit(p):
        params = fit_aldmp(p, t, config=cfg)  # "auto" takes torch for inputs that need grad
        return params.weights, params.speed_weights

    pos = pos.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(fit, (pos,), eps=1e-6, atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("method", ["uniform", "adaptive"])
def test_float32_is_close_to_float64_for_a_demo_that_never_stops(kit, demo_bounded_2d, method):
    p64 = _fit(demo_bounded_2d, method, torch.float64)
    p32 = _fit(demo_bounded_2d, method, torch.float32)
    assert kit.rel_change(p32.weights, p64.weights) < 1e-3
    for name in ("speed_weights", "length", "z0", "goal"):
        assert kit.rel_change(getattr(p32, name), getattr(p64, name)) < 1e-5, name
    torch.testing.assert_close(p32.start.double(), p64.start, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("method", ["uniform", "adaptive"])
def test_float32_is_close_to_float64_for_a_minimum_jerk_demo(kit, demo_2d, method):
    """Point-to-point demo (speed -> 0 at both ends): same float32 bound as above."""
    p64 = _fit(demo_2d, method, torch.float64)
    p32 = _fit(demo_2d, method, torch.float32)
    assert kit.rel_change(p32.weights, p64.weights) < 1e-3


@pytest.mark.parametrize(
    "method",
    [
        "uniform",
        "adaptive",
    ],
)
def test_tiny_measurement_noise_barely_moves_the_weights(kit, demo_2d, method):
    """Noise of 1e-6 L on a minimum-jerk demo. Differences over an arc-length step of at least
    L / 100 (eq. 20's delta, or the uniform method's grid) turn it into a curvature error of
    ~2e-6 / (L / 100)^2 ~ 1e-2, tiny next to curvatures of order 1-10: bound 1 % on w."""
    p0 = _fit(demo_2d, method)
    g = torch.Generator().manual_seed(0)
    pos, t = demo_2d.batch()
    noisy = pos + 1e-6 * demo_2d.length * torch.randn(pos.shape, generator=g, dtype=pos.dtype)
    p1 = fit_aldmp(noisy, t, config=ALDMPConfig(method=method))
    assert kit.rel_change(p1.weights, p0.weights) < 0.01


@pytest.mark.parametrize("method", ["uniform", "adaptive"])
def test_results_do_not_depend_on_the_chunk_size(kit, method):
    demos = [kit.make_demo(p, "minimum_jerk", n) for p in SMOOTH_PATHS for n in (120, 200, 77)]
    pos, t, lengths = kit.pad_batch(demos)
    cfg = ALDMPConfig(method=method)
    whole = fit_aldmp(pos, t, lengths, cfg)
    chunked = fit_aldmp(pos, t, lengths, cfg, chunk_size=4)
    for name in FIELDS:
        torch.testing.assert_close(getattr(chunked, name), getattr(whole, name))
    torch.testing.assert_close(chunked.valid, whole.valid)


def test_speed_fit_can_be_left_out(demo_2d):
    full = fit_aldmp(*demo_2d.batch())
    bare = fit_aldmp(*demo_2d.batch(), fit_speed=False)
    assert bool(torch.isnan(bare.speed_weights).all())
    torch.testing.assert_close(bare.weights, full.weights)


def test_integer_positions_are_accepted():
    y = torch.stack([torch.arange(20), torch.arange(20) ** 2 // 4], -1)[None]
    p = fit_aldmp(y)
    assert p.weights.is_floating_point() and bool(p.valid.all())


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("method", ["uniform", "adaptive"])
def test_device_follows_the_input(demo_3d, method):
    pos, t = demo_3d.batch()
    cpu = fit_aldmp(pos, t, config=ALDMPConfig(method=method))
    gpu = fit_aldmp(pos.cuda(), t.cuda(), config=ALDMPConfig(method=method))
    for name in FIELDS:
        value, ref = getattr(gpu, name), getattr(cpu, name)
        assert value.device.type == "cuda", name
        # other kernels, same float64 math; the ridge solves have condition numbers up to ~1e8
        scale = 1e-6 * (1.0 + float(ref.abs().max()))
        torch.testing.assert_close(value.cpu(), ref, rtol=1e-6, atol=scale)
    assert gpu.valid.device.type == "cuda"


# --------------------------------------------------------------------------------------------
# issue 11: dtypes that cannot hold the fit, clock times, conditioning of scaling="goal"
# --------------------------------------------------------------------------------------------


def _curve(k: int = 60, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    u = torch.linspace(0.0, 1.0, k, dtype=torch.float64)
    y = torch.stack([torch.sin(3 * u) + 0.5 * u, torch.cos(2 * u) - u * u], -1)
    return (y + 1e-4 * torch.randn(k, 2, generator=g, dtype=torch.float64))[None]


def _rel(a, b) -> float:
    a, b = a.double().flatten(), b.double().flatten()
    return float((a - b).norm() / b.norm())


@pytest.mark.parametrize("backend", ["auto", "torch"])
@pytest.mark.parametrize("magnitude", [1e30, 1e-25])
def test_float32_coordinates_whose_squared_chords_overflow_or_underflow_are_fitted(
    backend, magnitude
):
    # 1e30**2 overflows float32 ("only 1 samples move" before), 1e-25**2 underflows ("never
    # moves"): such trajectories are fitted in float64, as the fused kernel does.
    pos = _curve()
    ref = fit_aldmp(pos, backend="torch")
    p = fit_aldmp((pos * magnitude).float(), backend=backend)
    assert bool(p.valid.all()) and p.weights.dtype == torch.float32
    assert _rel(p.weights, ref.weights) < 1e-3  # scaling="length": invariant to the magnitude
    torch.testing.assert_close(p.length.double(), ref.length * magnitude, rtol=1e-5, atol=0)


@pytest.mark.parametrize("backend", ["auto", "torch"])
def test_results_beyond_the_float32_range_are_reported(backend):
    pos = (_curve() / _curve().abs().max() * 3e38).float()  # the path is longer than 3.4e38
    good = _curve(seed=1).float()
    p = fit_aldmp(torch.cat([pos, good]), backend=backend, on_error="skip")
    assert p.valid.tolist() == [False, True]
    (problem,) = p.problems
    assert problem.index == 0 and "exceed the range of torch.float32" in problem.reason
    assert "use float64 or rescale the data" in problem.reason
    torch.testing.assert_close(p.weights[1:], fit_aldmp(good, backend=backend).weights)


def test_a_path_below_the_float32_rounding_is_still_reported_as_such():
    pos = (1e4 + 1e-2 * _curve()).float()  # moves by a few roundings of 1e4 in float32
    p = fit_aldmp(pos, on_error="skip")
    assert not bool(p.valid[0])
    assert "rounding level" in p.problems[0].reason and "float64" in p.problems[0].reason


@pytest.mark.parametrize("half", [torch.float16, torch.bfloat16])
def test_half_precision_input_is_fitted_in_float32_and_returned_in_its_dtype(half):
    pos = _curve().to(half)
    p = fit_aldmp(pos, on_error="skip")
    ref = fit_aldmp(pos.float())
    assert p.weights.dtype == half
    assert bool(p.valid.all()) and torch.isfinite(p.weights.float()).all()
    torch.testing.assert_close(p.weights.float(), ref.weights.to(half).float())


def test_half_precision_results_beyond_its_range_are_reported():
    pos = (_curve() * 3e4).to(torch.float16)  # L and z0 exceed 65504
    p = fit_aldmp(pos, on_error="skip")
    assert not bool(p.valid[0]) and "exceed the range of torch.float16" in p.problems[0].reason


@settings(max_examples=10, deadline=None)
@given(offset=st.sampled_from([1e4, 3e4, 1e5, 1.7e9]), backend=st.sampled_from(["auto", "torch"]))
def test_float64_clock_times_do_not_change_float32_fits(offset, backend):
    # Timestamps are made relative in float64 before the positions' float32 applies: before,
    # offsets of 1e4-1e5 s changed float32 DMP features by 9-57 %.
    pos = _curve().float()
    t = (torch.arange(60, dtype=torch.float64) / 30.0)[None]
    ref = fit_aldmp(pos, t, backend=backend)
    p = fit_aldmp(pos, t + offset, backend=backend)
    tol = 1e-4 if offset > 1e6 else 1e-6  # float64 rounds 1.7e9 s to 2e-7 s
    assert _rel(p.speed_weights, ref.speed_weights) < tol
    assert _rel(p.weights, ref.weights) == 0.0  # the path does not depend on the timing
    torch.testing.assert_close(p.duration, ref.duration)


@pytest.mark.parametrize("t_dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("first", [0.0, -0.0, "mixed"])
def test_relative_times_are_the_subtraction_to_the_bit(t_dtype, dtype, first):
    """Times that start at +0 skip the subtraction (x - 0.0 is x): the same bits as
    ``(t - t[:, :1]).to(dtype)``; -0.0 and other starts subtract; always a fresh tensor."""
    from aldmp_torch.primitives._batch import coerce_inputs

    g = torch.Generator().manual_seed(4)
    t = torch.cumsum(torch.rand(16, 30, dtype=torch.float64, generator=g), 1).to(t_dtype)
    t[:, 0] = 0.0 if first == "mixed" else first
    if first == "mixed":
        t[3, 0] = 0.5
    t[2, 5], t[4, 7], t[5, 0] = math.nan, -math.inf, -0.0 if first == -0.0 else t[5, 0]
    pos = torch.zeros(16, 30, 2, dtype=dtype)
    t0 = t[:, :1]
    expected = (t - torch.where(torch.isfinite(t0), t0, torch.zeros_like(t0))).to(dtype)
    _, got, _ = coerce_inputs(pos, t, None, relative_time=True)
    assert got.dtype == dtype and got.data_ptr() != t.data_ptr()
    assert torch.equal(torch.signbit(got), torch.signbit(expected))
    torch.testing.assert_close(got, expected, rtol=0, atol=0, equal_nan=True)


@pytest.mark.parametrize("backend", ["auto", "torch"])
def test_float32_epoch_times_collapsed_before_the_call_are_reported_with_the_remedy(backend):
    t = (1.7e9 + torch.arange(60, dtype=torch.float64) / 30.0).float()[None]
    p = fit_aldmp(_curve().float(), t, backend=backend, on_error="skip")
    (problem,) = p.problems
    assert "not strictly increasing" in problem.reason and "torch.float32" in problem.reason
    assert "1.7e+09" in problem.reason and "subtract the start time" in problem.reason


@pytest.mark.parametrize("fit", [fit_aldmp, fit_dmp])
def test_goal_scaling_warns_when_start_and_goal_nearly_coincide(fit):
    from aldmp_torch.primitives import DMPConfig, IllConditionedWarning

    u = torch.linspace(0.0, 1.0, 80, dtype=torch.float64)
    loop = torch.stack([torch.sin(2 * math.pi * u), 1 - torch.cos(2 * math.pi * u)], -1)
    near = loop + 1e-4 * torch.stack([u, u], -1)  # |g - y0| = 1e-4, L about 6.3
    far = torch.stack([u, u * u], -1)
    cfg = ALDMPConfig(scaling="goal") if fit is fit_aldmp else DMPConfig(scaling="goal")
    with pytest.warns(IllConditionedWarning, match=r"1 trajectory \(index \[0\]\).*index 0"):
        p = fit(torch.stack([near, far]), config=cfg)
    assert bool(p.valid.all())  # valid, but warned: the weights are amplified ~6e4 times
    assert float(p.weights[0].abs().max()) > 1e3 * float(p.weights[1].abs().max())
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", IllConditionedWarning)
        fit(far[None], config=cfg)


# --------------------------------------------------------------------------------------------
# issue 12: the penalised least-squares spline (interpolation="penalized")
# --------------------------------------------------------------------------------------------

PENALIZED = {"interpolation": "penalized"}


@pytest.mark.parametrize("path", SMOOTH_PATHS)
def test_penalized_keeps_the_paper_warp_bound(kit, path):
    demo = kit.make_demo(path, "minimum_jerk")
    warped = kit.warp_demo(demo, kit.paper_warp, kit.paper_warp_duration(demo.duration))
    ref = _fit(demo, **PENALIZED)
    assert kit.rel_change(_fit(warped, **PENALIZED).weights, ref.weights) < 0.02


@settings(max_examples=15, deadline=None)
@given(
    path=st.sampled_from(SMOOTH_PATHS),
    amplitudes=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
    phases=st.lists(st.floats(0.0, 2 * math.pi), min_size=3, max_size=3),
    log_scale=st.floats(math.log(0.5), math.log(2.0)),
)
def test_penalized_keeps_the_random_warp_bound(kit, path, amplitudes, phases, log_scale):
    demo = kit.make_demo(path, "minimum_jerk")
    sigma, new_duration = kit.random_speed_warp(
        amplitudes, phases, math.exp(log_scale), demo.duration
    )
    warped = kit.warp_demo(demo, sigma, new_duration)
    ref = _fit(demo, **PENALIZED)
    assert kit.rel_change(_fit(warped, **PENALIZED).weights, ref.weights) < 0.02


@pytest.mark.parametrize("path", SMOOTH_PATHS)
def test_penalized_agrees_with_the_interpolant_on_smooth_data(kit, path):
    # The penalty flattens features narrower than the bandwidth (2 % of L): a bias of a few
    # percent against the C2 interpolant on noise-free paths that turn as fast as the helix.
    demo = kit.make_demo(path, "minimum_jerk")
    interpolant = _fit(demo).weights
    wide = kit.rel_change(_fit(demo, **PENALIZED).weights, interpolant)
    narrow = _fit(demo, interpolation="penalized", spline_bandwidth=0.005)
    assert wide < 0.06
    assert kit.rel_change(narrow.weights, interpolant) < min(0.02, 0.5 * wide)


def _noisy_reach(seed: int, k: int = 70) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    u = torch.linspace(0.0, 1.0, k, dtype=torch.float64)
    s = 10 * u**3 - 15 * u**4 + 6 * u**5  # minimum jerk: still ends, as recorded reaches
    y = torch.stack([torch.sin(2.5 * s), s - s * s, 0.3 * s], -1)
    return y + 2e-3 * torch.randn(k, 3, generator=g, dtype=torch.float64)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), nudge=st.floats(0.001, 0.1))
def test_penalized_weights_do_not_jump_when_the_selection_thresholds_move(seed, nudge):
    # With the interpolant the weights of such noisy reaches jump by tens of percent when the
    # thinning keeps other samples (scripts/selection_sensitivity.py); the penalised spline
    # weights every sample continuously and does not thin.
    pos = _noisy_reach(seed)[None]
    cfg = ALDMPConfig(**PENALIZED)
    moved = ALDMPConfig(**PENALIZED, stationary_threshold=0.03 * (1 + nudge))
    w0 = fit_aldmp(pos, config=cfg).weights
    w1 = fit_aldmp(pos, config=moved).weights
    assert float((w1 - w0).norm() / w0.norm()) < 0.02


def test_penalized_weights_move_continuously_with_the_samples():
    pos = _noisy_reach(1)[None]
    cfg = ALDMPConfig(**PENALIZED)
    w0 = fit_aldmp(pos, config=cfg).weights
    g = torch.Generator().manual_seed(5)
    step = torch.randn(pos.shape, generator=g, dtype=torch.float64)
    changes = [
        float((fit_aldmp(pos + e * step, config=cfg).weights - w0).norm() / w0.norm())
        for e in (1e-9, 1e-7, 1e-5)
    ]
    # linear in the perturbation: no decision flips however the samples move
    assert changes[1] == pytest.approx(100 * changes[0], rel=0.05)
    assert changes[2] == pytest.approx(100 * changes[1], rel=0.05)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_penalized_auto_backend_is_the_torch_reference_and_numba_is_refused(dtype):
    pos = torch.stack([_noisy_reach(i) for i in range(4)]).to(dtype)
    t, lengths = None, torch.tensor([70, 50, 64, 31])
    cfg = ALDMPConfig(**PENALIZED)
    auto = fit_aldmp(pos, t, lengths, cfg, backend="auto")
    ref = fit_aldmp(pos, t, lengths, cfg, backend="torch")
    for name in FIELDS:
        torch.testing.assert_close(getattr(auto, name), getattr(ref, name), rtol=0, atol=0)
    with pytest.raises(ConfigError, match="penalized"):
        fit_aldmp(pos, t, lengths, cfg, backend="numba")


def test_penalized_ragged_batch_equals_its_pieces():
    pos = torch.stack([_noisy_reach(i) for i in range(3)])
    lengths = torch.tensor([70, 41, 55])
    cfg = ALDMPConfig(**PENALIZED)
    batch = fit_aldmp(pos, lengths=lengths, config=cfg)
    for i, n in enumerate(lengths.tolist()):
        one = fit_aldmp(pos[i : i + 1, :n], config=cfg)
        for name in FIELDS:
            torch.testing.assert_close(getattr(batch, name)[i : i + 1], getattr(one, name))


def test_penalized_float32_is_close_to_float64():
    pos = torch.stack([_noisy_reach(i) for i in range(3)])
    cfg = ALDMPConfig(**PENALIZED)
    p64 = fit_aldmp(pos, config=cfg)
    p32 = fit_aldmp(pos.float(), config=cfg)
    rel = (p32.weights.double() - p64.weights).flatten(1).norm(dim=1) / p64.weights.flatten(1).norm(
        dim=1
    )
    assert float(rel.max()) < 1e-4  # no 1 / h^2 amplification of the rounding any more


def test_penalized_is_invariant_to_rigid_motion_and_scaling():
    pos = _noisy_reach(3)[None]
    q, _ = torch.linalg.qr(
        torch.randn(3, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    )
    cfg = ALDMPConfig(**PENALIZED)
    ref = fit_aldmp(pos, config=cfg)
    moved = fit_aldmp(2.5 * pos @ q.T + torch.tensor([1.0, -2.0, 3.0]), config=cfg)
    # w rotates with the path (the forcing term is a vector) and is scale invariant (L scaling)
    torch.testing.assert_close(moved.weights, torch.einsum("ij,bjn->bin", q, ref.weights))
