"""Tests of the optional Gaussian smoothing along arc length (sigma in percent of L)."""

from __future__ import annotations

import torch

from aldmp_torch.primitives import gaussian_smooth


def _noisy(k=200, seed=0, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    u = torch.linspace(0, 1, k, dtype=dtype)
    clean = torch.stack([u, torch.sin(torch.pi * u)], -1)[None]
    return clean, clean + 0.01 * torch.randn(clean.shape, generator=g, dtype=dtype)


def test_zero_sigma_is_identity():
    _, noisy = _noisy()
    assert gaussian_smooth(noisy, 0.0) is noisy


def test_smoothing_reduces_noise_and_keeps_shape_dtype():
    clean, noisy = _noisy()
    out = gaussian_smooth(noisy, 1.0)
    assert out.shape == noisy.shape and out.dtype == noisy.dtype
    err_before = (noisy - clean).pow(2).mean()
    err_after = (out - clean).pow(2).mean()
    assert err_after < 0.3 * err_before


def test_constant_and_linear_signals_are_preserved():
    u = torch.linspace(0, 1, 50, dtype=torch.float64) ** 2  # uneven speed along the line
    line = torch.stack([2 * u + 1, -u], -1)[None]
    out = gaussian_smooth(line, 5.0)
    # point reflection at the ends: a straight line stays itself, ends included
    torch.testing.assert_close(out, line, rtol=0, atol=1e-12)
    const = torch.full((2, 30, 3), 4.0, dtype=torch.float32)
    torch.testing.assert_close(gaussian_smooth(const, 5.0), const)


def test_ragged_rows_equal_their_unpadded_pieces():
    _, a = _noisy(120, seed=1)
    _, b = _noisy(80, seed=2)
    padded = torch.cat([a, torch.cat([b, torch.full((1, 40, 2), 99.0, dtype=b.dtype)], 1)])
    out = gaussian_smooth(padded, 1.5, torch.tensor([120, 80]))
    torch.testing.assert_close(out[1:, :80], gaussian_smooth(b, 1.5), rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(out[:1], gaussian_smooth(a, 1.5), rtol=1e-12, atol=1e-12)
    assert bool((out[1, 80:] == 99.0).all())  # padding stays padding


def test_start_and_goal_are_kept_and_float32_follows_the_input():
    _, noisy = _noisy(90, seed=4, dtype=torch.float32)
    out = gaussian_smooth(noisy, 3.0)
    assert out.dtype == torch.float32
    torch.testing.assert_close(out[:, 0], noisy[:, 0])
    torch.testing.assert_close(out[:, -1], noisy[:, -1])


def test_a_trajectory_that_never_moves_is_left_unchanged():
    still = torch.full((1, 20, 2), 3.0, dtype=torch.float64)
    assert torch.equal(gaussian_smooth(still, 2.0), still)


def test_smoothing_is_speed_invariant(kit):
    """Issue 12: a Gaussian over samples smoothed slow stretches over less path than fast ones,
    so re-timing changed the smoothed path; along arc length it does not."""
    from aldmp_torch.primitives import fit_aldmp

    demo = kit.make_demo("curved_2d", "minimum_jerk")
    warped = kit.warp_demo(demo, kit.paper_warp, kit.paper_warp_duration(demo.duration))
    pos, t = demo.batch()
    wpos, wt = warped.batch()
    ref = fit_aldmp(pos, t).weights
    moved = fit_aldmp(wpos, wt).weights
    smooth_ref = fit_aldmp(gaussian_smooth(pos, 2.0), t).weights
    smooth_moved = fit_aldmp(gaussian_smooth(wpos, 2.0), wt).weights
    # the smoothing changes the weights (it is not a no-op) but not their speed invariance
    assert kit.rel_change(smooth_ref, ref) > 0.002
    assert kit.rel_change(smooth_moved, smooth_ref) < max(0.02, 2 * kit.rel_change(moved, ref))
    # smoothing over samples (before): the warped demo's slow start was smoothed over less path
    by_samples = [_smooth_in_samples(p, 4.0) for p in (pos, wpos)]
    before = kit.rel_change(
        fit_aldmp(by_samples[1], wt).weights, fit_aldmp(by_samples[0], t).weights
    )
    assert before > 3 * kit.rel_change(smooth_moved, smooth_ref)


def _smooth_in_samples(positions, sigma):
    radius = int(3 * sigma)
    offs = torch.arange(-radius, radius + 1, dtype=positions.dtype)
    kernel = torch.exp(-0.5 * (offs / sigma) ** 2)
    kernel = (kernel / kernel.sum()).view(1, 1, -1)
    b, k, d = positions.shape
    x = positions.transpose(1, 2).reshape(b * d, 1, k)
    x = torch.nn.functional.pad(x, (radius, radius), mode="replicate")
    return torch.nn.functional.conv1d(x, kernel).reshape(b, d, k).transpose(1, 2)
