"""Standard DMP estimation in time (eqs. 1-4, tau = duration of the demonstration).

Reproduction by ``rollout_dmp`` is tested in ``test_rollout.py``; the comparison with AL-DMPs
under the paper's warp in ``test_aldmp.py``.
"""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from aldmp_torch.errors import ConfigError
from aldmp_torch.primitives import DMPConfig, DMPParams, fit_dmp

FIELDS = ("weights", "goal", "start", "z0", "tau", "amplitude", "length")

pytestmark = pytest.mark.usefixtures("single_thread")


def _fit(demo, dtype=torch.float64, **cfg):
    pos, t = demo.batch(dtype)
    return fit_dmp(pos, t, config=DMPConfig(**cfg))


def test_fitted_constants(demo_bounded_2d):
    p = _fit(demo_bounded_2d)
    pos, _ = demo_bounded_2d.batch()
    assert isinstance(p, DMPParams) and p.batch_size == 1 and p.dim == 2
    assert p.weights.shape == (1, 2, 20)
    torch.testing.assert_close(p.start, pos[:, 0])
    torch.testing.assert_close(p.goal, pos[:, -1])
    assert math.isclose(float(p.tau), 1.0, rel_tol=1e-12)
    assert math.isclose(float(p.length), demo_bounded_2d.length, rel_tol=1e-12)
    # z = tau y_dot (eq. 2): the initial velocity of the demo, by a one-sided difference
    y = demo_bounded_2d.positions
    v0 = (-3 * y[0] + 4 * y[1] - y[2]) / (2 * demo_bounded_2d.dt)
    torch.testing.assert_close(p.z0[0], torch.tensor(v0), rtol=1e-3, atol=1e-3)


@settings(max_examples=20, deadline=None)
@given(scale=st.floats(0.2, 5.0), shift=st.floats(-10.0, 10.0))
def test_linear_time_scaling_leaves_dmp_weights_unchanged(demo_2d, scale, shift):
    """tau = duration absorbs a linear re-timing (which is why the paper warps nonlinearly)."""
    pos, t = demo_2d.batch()
    base = fit_dmp(pos, t)
    p = fit_dmp(pos, scale * t + shift)
    torch.testing.assert_close(p.weights, base.weights, rtol=1e-9, atol=1e-9)
    torch.testing.assert_close(p.tau, scale * base.tau, rtol=1e-9, atol=0)
    torch.testing.assert_close(p.z0, base.z0, rtol=1e-9, atol=1e-12)


def test_nonlinear_warp_changes_dmp_weights(kit, demo_3d):
    """DMP weights encode the timing: the paper's warp moves them by far more than 2 %."""
    warped = kit.warp_demo(demo_3d, kit.paper_warp, kit.paper_warp_duration(1.0))
    assert kit.rel_change(_fit(warped).weights, _fit(demo_3d).weights) > 0.2


def test_scalings_differ_only_by_the_diagonal_amplitude(demo_3d):
    fits = {s: _fit(demo_3d, scaling=s) for s in ("length", "goal", "none")}
    f_len = fits["length"].weights * fits["length"].amplitude.unsqueeze(-1)
    f_goal = fits["goal"].weights * fits["goal"].amplitude.unsqueeze(-1)
    torch.testing.assert_close(f_goal, f_len, rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(fits["none"].weights, f_len, rtol=1e-10, atol=1e-10)


def test_ragged_batch_equals_its_unpadded_pieces(kit, dtype):
    demos = [
        kit.make_demo("curved_2d", "minimum_jerk", n_samples=200),
        kit.make_demo("helix_3d", "bounded_speed", n_samples=150, duration=2.0),
        kit.make_demo("sharp_2d", "minimum_jerk", n_samples=60, duration=0.5),
    ]
    pos, t, lengths = kit.pad_batch(demos, k_max=210, dtype=dtype)
    batch = fit_dmp(pos, t, lengths)
    assert batch.weights.dtype == dtype
    tol = dict(rtol=1e-9, atol=1e-9) if dtype == torch.float64 else dict(rtol=1e-4, atol=1e-4)
    for i, d in enumerate(demos):
        n = len(d.times)
        single = fit_dmp(pos[i : i + 1, :n], t[i : i + 1, :n])
        for name in FIELDS:
            torch.testing.assert_close(getattr(batch, name)[i], getattr(single, name)[0], **tol)


def test_float32_is_close_to_float64(demo_2d, demo_bounded_2d):
    """Uniform time steps: rounding of ~6e-8 amplified by 1/dt^2 ~ 4e4, on targets of order
    10-100: bound 1e-3 relative on the weights."""
    for demo in (demo_2d, demo_bounded_2d):
        p64, p32 = _fit(demo), _fit(demo, torch.float32)
        assert p32.weights.dtype == torch.float32
        num = torch.linalg.vector_norm(p32.weights.double() - p64.weights)
        assert float(num / torch.linalg.vector_norm(p64.weights)) < 1e-3


def test_missing_timestamps_mean_uniform_steps_of_dt(demo_3d):
    pos, t = demo_3d.batch()
    a, b = fit_dmp(pos, dt=demo_3d.dt), fit_dmp(pos, t)
    for name in FIELDS:
        torch.testing.assert_close(getattr(a, name), getattr(b, name))


@pytest.mark.parametrize(
    "bad",
    [{"scaling": "unit"}, {"n_basis": 0}, {"alpha_z": 0.0}, {"n_resample": 2}, {"min_samples": 1}],
)
def test_invalid_configuration_is_a_config_error(demo_2d, bad):
    pos, _ = demo_2d.batch()
    with pytest.raises(ConfigError):
        fit_dmp(pos, config=DMPConfig(**bad))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_device_follows_the_input(demo_3d):
    pos, t = demo_3d.batch()
    gpu = fit_dmp(pos.cuda(), t.cuda())
    cpu = fit_dmp(pos, t)
    for name in FIELDS:
        assert getattr(gpu, name).device.type == "cuda"
        torch.testing.assert_close(getattr(gpu, name).cpu(), getattr(cpu, name))


# --------------------------------------------------------------------------------------------
# issue 11: continuity in the data, time normalised in float64, no unrepresentable valid rows
# --------------------------------------------------------------------------------------------


def _wiggle(k: int, dtype=torch.float64, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    u = torch.linspace(0.0, 1.0, k, dtype=torch.float64)
    y = torch.stack([torch.sin(3 * u) + 0.3 * u * u, torch.cos(2 * u) - u], -1)
    return (y + 1e-3 * torch.randn(k, 2, generator=g, dtype=torch.float64)).to(dtype)[None]


def _rel(a: torch.Tensor, b: torch.Tensor) -> float:
    a, b = a.double().flatten(), b.double().flatten()
    return float((a - b).norm() / b.norm())


@settings(max_examples=25, deadline=None)
@given(
    k=st.sampled_from([45, 34, 12, 100, 67]),
    factor=st.floats(-1e-9, 1e-9),
    seed=st.integers(0, 1000),
)
def test_weights_are_continuous_in_the_timestamps(k, factor, seed):
    # With 45 samples every 9th resampling point of the 100-point grid falls on a sample: a C1
    # interpolant's second derivative jumps there, and a rescaling of the time axis by
    # 1 + 1e-12 moved real MSR weights by up to 29 %.
    pos = _wiggle(k, seed=seed)
    t = (torch.arange(k, dtype=torch.float64) / 15.0)[None]
    w0 = fit_dmp(pos, t).weights
    w1 = fit_dmp(pos, t * (1.0 + factor)).weights
    assert _rel(w1, w0) < 1e-6


@pytest.mark.parametrize("offset, tol", [(0.0, 1e-7), (1e4, 1e-6), (1e5, 1e-6), (1.7e9, 1e-4)])
def test_float64_time_offsets_do_not_change_float32_weights(offset, tol):
    # Absolute clock times are made relative in the precision they were given in (float64),
    # before the positions' dtype (float32) applies. (At 1.7e9 s float64 itself rounds the
    # times by 2e-7 s, 1e-5 of a step.)
    pos = _wiggle(60, torch.float32)
    t = (torch.arange(60, dtype=torch.float64) / 30.0)[None]
    ref = fit_dmp(pos, t)
    p = fit_dmp(pos, t + offset)
    assert p.weights.dtype == torch.float32 and bool(p.valid.all())
    assert _rel(p.weights, ref.weights) < tol
    torch.testing.assert_close(p.tau, ref.tau)


def test_float32_weights_match_float64_to_float32_rounding():
    # The fit runs in float64 for float32 input: only the rounding of the data remains.
    pos = _wiggle(80)
    t = (torch.arange(80, dtype=torch.float64) / 30.0)[None]
    p32 = fit_dmp(pos.float(), t.float())
    p64 = fit_dmp(pos.float().double(), t.float().double())
    torch.testing.assert_close(p32.weights, p64.weights.float(), rtol=1e-6, atol=1e-4)


def test_float32_epoch_timestamps_collapsed_before_the_call_are_reported_with_the_remedy():
    pos = _wiggle(40, torch.float32)
    t = (1.7e9 + torch.arange(40, dtype=torch.float64) / 30.0).float()[None]
    p = fit_dmp(pos, t, on_error="skip")
    assert not bool(p.valid[0])
    (problem,) = p.problems
    assert "not strictly increasing" in problem.reason
    assert "torch.float32" in problem.reason and "epoch" in problem.reason
    assert "use float64" in problem.reason and "subtract the start time" in problem.reason


@pytest.mark.parametrize("magnitude", [1e30, 1e-25])
def test_float32_coordinates_whose_squares_overflow_or_underflow_are_fitted_in_float64(magnitude):
    pos = _wiggle(50)
    t = (torch.arange(50, dtype=torch.float64) / 30.0)[None]
    ref = fit_dmp(pos, t)  # scaling="length": the weights do not depend on the magnitude
    p = fit_dmp((pos * magnitude).float(), t.float())
    assert bool(p.valid.all()) and torch.isfinite(p.weights).all()
    assert _rel(p.weights, ref.weights) < 1e-4
    torch.testing.assert_close(p.length.double(), ref.length * magnitude, rtol=1e-5, atol=0)


def test_results_float32_cannot_represent_are_reported_not_returned_as_valid():
    pos = _wiggle(50)
    big = (pos / pos.abs().max() * 3e38).float()  # path length and z0 exceed float32
    good = _wiggle(50, torch.float32, seed=1)
    p = fit_dmp(torch.cat([big, good]), on_error="skip")
    assert p.valid.tolist() == [False, True]
    (problem,) = p.problems
    assert problem.index == 0 and "exceed the range of torch.float32" in problem.reason
    assert "use float64 or rescale" in problem.reason
    assert torch.isnan(p.weights[0]).all() and torch.isfinite(p.weights[1]).all()
    torch.testing.assert_close(p.weights[1:], fit_dmp(good).weights)


def test_float16_input_is_fitted_in_float64_and_returned_in_float16():
    pos = _wiggle(50)
    p16 = fit_dmp(pos.half(), on_error="skip")
    ref = fit_dmp(pos.half().double())
    assert p16.weights.dtype == torch.float16
    if bool(p16.valid.all()):
        torch.testing.assert_close(p16.weights.double(), ref.weights, rtol=2e-3, atol=0.5)
    else:  # weights beyond 65504 are reported
        assert "exceed the range of torch.float16" in p16.problems[0].reason


def test_complex_positions_are_refused():
    from aldmp_torch.errors import ShapeError

    with pytest.raises(ShapeError, match="real numbers"):
        fit_dmp(torch.zeros(1, 10, 2, dtype=torch.complex64))
