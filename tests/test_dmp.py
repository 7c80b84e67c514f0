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
