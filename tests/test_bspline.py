"""Cubic B-spline features: clamped uniform basis, least squares over normalised time."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline

from aldmp_torch.errors import ConfigError
from aldmp_torch.primitives import BSplineConfig, bspline_basis, evaluate_bspline, fit_bspline

pytestmark = pytest.mark.usefixtures("single_thread")


def _clamped_knots(n_basis: int, degree: int) -> np.ndarray:
    inner = np.linspace(0.0, 1.0, n_basis - degree + 1)[1:-1]
    return np.concatenate([np.zeros(degree + 1), inner, np.ones(degree + 1)])


@pytest.mark.parametrize("degree", [1, 2, 3])
@pytest.mark.parametrize("n_basis", [4, 8, 20])
def test_basis_equals_scipy_clamped_uniform_bsplines(degree, n_basis):
    if n_basis < degree + 1:
        pytest.skip("needs n_basis >= degree + 1")
    u = np.linspace(0.0, 1.0, 97)
    knots = _clamped_knots(n_basis, degree)
    expected = BSpline.design_matrix(u, knots, degree).toarray()
    got = bspline_basis(torch.tensor(u), n_basis, degree).numpy()
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(
    u=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=30),
    n_basis=st.integers(4, 25),
    degree=st.integers(1, 3),
)
def test_basis_is_a_partition_of_unity(u, n_basis, degree):
    b = bspline_basis(torch.tensor(u, dtype=torch.float64), n_basis, degree)
    assert b.shape == (len(u), n_basis)
    assert bool((b >= -1e-15).all())
    torch.testing.assert_close(b.sum(-1), torch.ones(len(u), dtype=torch.float64))


def test_basis_is_clamped_at_both_ends(dtype):
    b = bspline_basis(torch.tensor([0.0, 1.0], dtype=dtype), 20, 3)
    assert b.dtype == dtype
    expected = torch.zeros(2, 20, dtype=dtype)
    expected[0, 0] = expected[1, -1] = 1.0
    torch.testing.assert_close(b, expected)


def test_a_cubic_in_time_is_reproduced_exactly():
    """A cubic polynomial lies in the spline space: zero residual (ridge off).

    With 100 uniform samples the resampling grid (n_resample = 100) hits the samples, so the
    least squares sees the cubic itself; with 50 samples the C1 Hermite resampling (3-point
    tangents, exact for quadratics only) adds an O(h^3 |y'''|) error, h = 1/49: bound 1e-4.
    """
    for n, atol in ((100, 1e-9), (50, 1e-4)):
        t = np.linspace(0.0, 2.0, n)
        u = t / 2.0
        y = np.stack([1 + 2 * u - 3 * u**2 + u**3, 0.5 * u**3], -1)
        pos, tt = torch.tensor(y)[None], torch.tensor(t)[None]
        exact = fit_bspline(pos, tt, config=BSplineConfig(regularization=0.0))
        np.testing.assert_allclose(evaluate_bspline(exact, n)[0].numpy(), y, atol=atol)
    # the default ridge term (1e-8 relative) may only bias it by O(1e-8 x condition)
    ridge = fit_bspline(pos, tt)
    np.testing.assert_allclose(evaluate_bspline(ridge, n)[0].numpy(), y, atol=1e-4)


@pytest.mark.parametrize("path", ["curved_2d", "helix_3d"])
@pytest.mark.parametrize("timing", ["minimum_jerk", "bounded_speed"])
def test_fit_reproduces_a_smooth_demonstration(kit, path, timing):
    """20 cubic pieces over a smooth 1 s movement: error far below 1e-3 L."""
    demo = kit.make_demo(path, timing)
    p = fit_bspline(*demo.batch())
    assert p.control_points.shape == (1, demo.positions.shape[1], 20)
    ev = evaluate_bspline(p, len(demo.times))
    assert ev.shape == (1, len(demo.times), demo.positions.shape[1])
    assert np.abs(ev[0].numpy() - demo.positions).max() < 1e-3 * demo.length


@settings(max_examples=20, deadline=None)
@given(scale=st.floats(0.2, 5.0), shift=st.floats(-10.0, 10.0))
def test_linear_time_scaling_leaves_control_points_unchanged(demo_3d, scale, shift):
    pos, t = demo_3d.batch()
    base = fit_bspline(pos, t)
    p = fit_bspline(pos, scale * t + shift)
    torch.testing.assert_close(p.control_points, base.control_points, rtol=1e-9, atol=1e-9)
    torch.testing.assert_close(p.t0, torch.tensor([shift], dtype=torch.float64))
    torch.testing.assert_close(p.duration, scale * base.duration)


def test_nonlinear_warp_changes_control_points(kit, demo_2d):
    warped = kit.warp_demo(demo_2d, kit.paper_warp, kit.paper_warp_duration(1.0))
    a = fit_bspline(*demo_2d.batch()).control_points
    b = fit_bspline(*warped.batch()).control_points
    assert kit.rel_change(b, a) > 0.1


def test_ragged_batch_equals_its_unpadded_pieces(kit, dtype):
    demos = [
        kit.make_demo("curved_2d", "minimum_jerk", n_samples=200),
        kit.make_demo("helix_3d", "bounded_speed", n_samples=130, duration=3.0),
        kit.make_demo("sharp_2d", "bounded_speed", n_samples=40),
    ]
    pos, t, lengths = kit.pad_batch(demos, k_max=220, dtype=dtype)
    batch = fit_bspline(pos, t, lengths)
    assert batch.control_points.dtype == dtype and bool(batch.valid.all())
    tol = dict(rtol=1e-10, atol=1e-10) if dtype == torch.float64 else dict(rtol=1e-5, atol=1e-5)
    for i, d in enumerate(demos):
        n = len(d.times)
        single = fit_bspline(pos[i : i + 1, :n], t[i : i + 1, :n])
        for name in ("control_points", "t0", "duration"):
            torch.testing.assert_close(getattr(batch, name)[i], getattr(single, name)[0], **tol)


def test_float32_is_close_to_float64(demo_2d):
    """No derivatives: only input rounding (~6e-8) times a well-conditioned projection."""
    p64 = fit_bspline(*demo_2d.batch())
    p32 = fit_bspline(*demo_2d.batch(torch.float32))
    assert p32.control_points.dtype == torch.float32
    diff = torch.linalg.vector_norm(p32.control_points.double() - p64.control_points)
    assert float(diff / torch.linalg.vector_norm(p64.control_points)) < 1e-5


def test_flat_weights_are_the_control_points_dimension_major(demo_3d):
    p = fit_bspline(*demo_3d.batch(), config=BSplineConfig(n_basis=9))
    flat = p.flat_weights()
    assert flat.shape == (1, 27)
    torch.testing.assert_close(flat[0, 9:18], p.control_points[0, 1])


@pytest.mark.parametrize("bad", [{"degree": 0}, {"n_basis": 3}, {"n_resample": 2}])
def test_invalid_configuration_is_a_config_error(demo_2d, bad):
    with pytest.raises(ConfigError):
        fit_bspline(*demo_2d.batch(), config=BSplineConfig(**bad))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_device_follows_the_input(demo_3d):
    pos, t = demo_3d.batch()
    gpu = fit_bspline(pos.cuda(), t.cuda())
    assert gpu.control_points.device.type == "cuda"
    torch.testing.assert_close(gpu.control_points.cpu(), fit_bspline(pos, t).control_points)
    assert evaluate_bspline(gpu, 10).device.type == "cuda"
