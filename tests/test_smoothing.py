"""Tests of the optional Gaussian smoothing."""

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
    out = gaussian_smooth(noisy, 3.0)
    assert out.shape == noisy.shape and out.dtype == noisy.dtype
    err_before = (noisy - clean).pow(2).mean()
    err_after = (out - clean).pow(2).mean()
    assert err_after < 0.3 * err_before


def test_constant_and_linear_signals_are_preserved_inside():
    u = torch.linspace(0, 1, 50, dtype=torch.float64)
    line = torch.stack([2 * u + 1, -u], -1)[None]
    out = gaussian_smooth(line, 2.0)
    # Replicate padding bends a line only within the kernel radius of the ends.
    torch.testing.assert_close(out[:, 8:-8], line[:, 8:-8], rtol=0, atol=1e-12)
    const = torch.full((2, 30, 3), 4.0, dtype=torch.float32)
    torch.testing.assert_close(gaussian_smooth(const, 5.0), const)


def test_ragged_rows_equal_their_unpadded_pieces():
    _, a = _noisy(120, seed=1)
    _, b = _noisy(80, seed=2)
    padded = torch.cat([a, torch.cat([b, torch.full((1, 40, 2), 99.0, dtype=b.dtype)], 1)])
    out = gaussian_smooth(padded, 2.5, torch.tensor([120, 80]))
    torch.testing.assert_close(out[1:, :80], gaussian_smooth(b, 2.5), rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(out[:1], gaussian_smooth(a, 2.5), rtol=1e-12, atol=1e-12)
    assert bool((out[1, 80:] == 99.0).all())  # padding stays padding
