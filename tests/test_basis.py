"""Phase, basis functions, forcing term and speed profile (eqs. 4, 12, 25-27)."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from aldmp_torch.primitives import (
    basis_centers,
    basis_widths,
    forcing_term,
    normalized_basis,
    phase_of_fraction,
    speed_profile,
)
from aldmp_torch.primitives.basis import ridge_projection

pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.mark.parametrize("n_basis", [2, 5, 20])
@pytest.mark.parametrize("alpha_x", [1.0, 2.0, 4.5])
def test_centers_follow_eq_25(n_basis, alpha_x):
    c = basis_centers(n_basis, alpha_x)
    expected = torch.tensor(
        [math.exp(-alpha_x * (i - 1) / (n_basis - 1)) for i in range(1, n_basis + 1)],
        dtype=torch.float64,
    )
    torch.testing.assert_close(c, expected, rtol=1e-14, atol=0)
    assert c[0] == 1.0
    assert math.isclose(float(c[-1]), math.exp(-alpha_x), rel_tol=1e-14)
    assert bool((c[1:] < c[:-1]).all())  # decreasing along the movement


def test_single_center_sits_at_one():
    torch.testing.assert_close(basis_centers(1, 2.0), torch.ones(1, dtype=torch.float64))


def test_centers_follow_dtype_and_device(dtype):
    c = basis_centers(7, 2.0, dtype=dtype, device="cpu")
    assert c.dtype == dtype and c.device.type == "cpu"


@pytest.mark.parametrize("n_basis", [2, 5, 20])
def test_widths_follow_eq_26(n_basis):
    c = basis_centers(n_basis, 2.0)
    h = basis_widths(c)
    assert h.shape == (n_basis,)
    for i in range(n_basis - 1):
        assert math.isclose(float(h[i]), 2.0 / float(c[i + 1] - c[i]) ** 2, rel_tol=1e-13)
    assert float(h[-1]) == float(h[-2])  # h_N = h_{N-1}


@settings(max_examples=30, deadline=None)
@given(
    x=st.lists(st.floats(-0.5, 1.5, allow_nan=False), min_size=1, max_size=40),
    n_basis=st.integers(1, 30),
    alpha_x=st.floats(0.5, 6.0),
)
def test_normalised_basis_rows_sum_to_one(x, n_basis, alpha_x):
    xt = torch.tensor(x, dtype=torch.float64)
    psi = normalized_basis(xt, n_basis, alpha_x)
    assert psi.shape == (len(x), n_basis)
    assert bool((psi >= 0).all())
    torch.testing.assert_close(psi.sum(-1), torch.ones(len(x), dtype=torch.float64))


def test_normalised_basis_equals_the_direct_formula(dtype):
    """Psi_i / sum_j Psi_j with Psi_i = exp(-h_i (x - c_i)^2), eq. (4), inside the phase range."""
    x = torch.linspace(math.exp(-2.0), 1.0, 57, dtype=torch.float64)
    c = basis_centers(20, 2.0)
    h = basis_widths(c)
    raw = torch.exp(-h * (x.unsqueeze(-1) - c) ** 2)
    expected = raw / raw.sum(-1, keepdim=True)
    got = normalized_basis(x.to(dtype), 20, 2.0)
    assert got.dtype == dtype
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    torch.testing.assert_close(got.double(), expected, rtol=tol, atol=tol)


def test_normalised_basis_never_divides_zero_by_zero(dtype):
    """Far from every centre all Psi_i underflow; the normalised row must still be finite."""
    x = torch.tensor([-50.0, -3.0, 5.0, 100.0], dtype=dtype)
    psi = normalized_basis(x, 20, 2.0)
    assert bool(torch.isfinite(psi).all())
    torch.testing.assert_close(psi.sum(-1), torch.ones(4, dtype=dtype))


def test_normalised_basis_keeps_batch_shape():
    x = torch.rand(3, 4, 5, dtype=torch.float64)
    assert normalized_basis(x, 6, 2.0).shape == (3, 4, 5, 6)


@settings(max_examples=25, deadline=None)
@given(
    frac=st.lists(st.floats(0.0, 1.0, allow_nan=False), min_size=1, max_size=20),
    alpha_x=st.floats(0.5, 6.0),
)
def test_phase_of_fraction_is_eq_12_and_stays_in_range(frac, alpha_x):
    f = torch.tensor(frac, dtype=torch.float64)
    x = phase_of_fraction(f, alpha_x)
    torch.testing.assert_close(x, torch.exp(-alpha_x * f))
    lo = math.exp(-alpha_x)
    assert bool((x <= 1.0).all()) and bool((x >= lo * (1 - 1e-12)).all())


def test_phase_range_endpoints(dtype):
    x = phase_of_fraction(torch.tensor([0.0, 1.0], dtype=dtype), 2.0)
    assert x.dtype == dtype
    torch.testing.assert_close(x, torch.tensor([1.0, math.exp(-2.0)], dtype=dtype))


def test_forcing_term_matches_eq_4(dtype):
    g = torch.Generator().manual_seed(0)
    b, d, n = 3, 2, 20
    w = torch.randn(b, d, n, generator=g, dtype=torch.float64)
    amp = torch.rand(b, d, generator=g, dtype=torch.float64) + 0.5
    x = torch.tensor([1.0, 0.6, math.exp(-2.0)], dtype=torch.float64)
    psi = normalized_basis(x, n, 2.0)
    expected = amp * (w * psi.unsqueeze(1)).sum(-1) * x.unsqueeze(-1)
    got = forcing_term(x.to(dtype), w.to(dtype), amp.to(dtype), 2.0)
    assert got.shape == (b, d) and got.dtype == dtype
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    torch.testing.assert_close(got.double(), expected, rtol=tol, atol=tol)


def test_forcing_term_with_constant_weights_is_amplitude_times_phase():
    """Normalised basis rows sum to 1, so equal weights w give F = diag(a) w x."""
    x = torch.linspace(0.1, 1.0, 6, dtype=torch.float64)
    w = torch.full((6, 2, 20), 0.7, dtype=torch.float64)
    amp = torch.tensor([[2.0, -1.0]], dtype=torch.float64).expand(6, 2)
    expected = amp * 0.7 * x.unsqueeze(-1)
    torch.testing.assert_close(forcing_term(x, w, amp, 2.0), expected)


def test_forcing_term_vanishes_as_phase_goes_to_zero():
    w = torch.randn(2, 3, 20, dtype=torch.float64)
    f = forcing_term(torch.full((2,), 1e-9, dtype=torch.float64), w, torch.ones(2, 3), 2.0)
    assert float(f.abs().max()) < 1e-8 * float(w.abs().max())


def test_speed_profile_is_one_for_zero_weights(dtype):
    """Setting v = 0 gives s_dot = 1 (Sec. 4, Algorithm 1 remark)."""
    x = torch.linspace(0.05, 1.0, 11, dtype=dtype).expand(4, 11)
    v = torch.zeros(4, 20, dtype=dtype)
    torch.testing.assert_close(speed_profile(x, v, 2.0), torch.ones(4, 11, dtype=dtype))
    torch.testing.assert_close(speed_profile(x[:, 0], v, 2.0), torch.ones(4, dtype=dtype))


def test_speed_profile_matches_eq_27():
    g = torch.Generator().manual_seed(1)
    v = torch.randn(2, 15, generator=g, dtype=torch.float64)
    x = torch.rand(2, 9, generator=g, dtype=torch.float64)
    psi = normalized_basis(x, 15, 2.0)
    expected = 1.0 + (psi * v.unsqueeze(1)).sum(-1) * x
    torch.testing.assert_close(speed_profile(x, v, 2.0), expected)
    torch.testing.assert_close(speed_profile(x[:, 3], v, 2.0), expected[:, 3])


def test_speed_profile_with_constant_weights_and_limit():
    """Constant v gives 1 + v x; beyond the demonstration (x -> 0) the speed tends to 1."""
    x = torch.tensor([[1.0, 0.5, 0.2, 1e-12]], dtype=torch.float64)
    v = torch.full((1, 10), 3.0, dtype=torch.float64)
    torch.testing.assert_close(speed_profile(x, v, 2.0), 1.0 + 3.0 * x)


def test_ridge_projection_recovers_exact_coefficients():
    """With a (near-)zero ridge term, P^T (A b) = b for a full-rank design A."""
    x = torch.exp(-2.0 * torch.linspace(0, 1, 120, dtype=torch.float64))
    a = normalized_basis(x, 20, 2.0)
    b = torch.randn(20, 3, dtype=torch.float64)
    p = ridge_projection(a, 0.0)
    torch.testing.assert_close(p.T @ (a @ b), b, rtol=1e-6, atol=1e-6)
    p_default = ridge_projection(a, 1e-8)
    assert torch.linalg.vector_norm(p_default.T @ (a @ b) - b) < 1e-3 * torch.linalg.vector_norm(b)


# --------------------------------------------------------------------------------------------
# the basis registry: every fit takes its design matrices from basis.BASES
# --------------------------------------------------------------------------------------------


def test_every_config_names_a_registered_basis():
    from aldmp_torch.primitives import ALDMPConfig, BSplineConfig, DMPConfig
    from aldmp_torch.primitives.basis import BASES, design_matrix

    u = torch.linspace(0.0, 1.0, 30, dtype=torch.float64)
    for cfg in (ALDMPConfig(n_basis=7), DMPConfig(n_basis=7), BSplineConfig(n_basis=7)):
        assert cfg.basis in BASES
        design = design_matrix(cfg.basis, u, cfg.n_basis, **cfg.basis_options)
        assert design.shape == (30, 7)
        torch.testing.assert_close(design.sum(-1), torch.ones(30, dtype=torch.float64))
    with pytest.raises(ValueError, match="unknown basis 'nope'.*bspline"):
        design_matrix("nope", u, 5)


@pytest.mark.parametrize("method", ["uniform", "adaptive"])
def test_a_registered_basis_reaches_every_part_of_the_fit(monkeypatch, method):
    """A family added to BASES and named by a config is what the fit, its speed profile, the
    feature graph and the rollout use: here a copy of the Gaussians with the phase mirrored,
    so every use shows."""
    from dataclasses import dataclass

    from aldmp_torch.primitives import ALDMPConfig, fit_aldmp, rollout_aldmp
    from aldmp_torch.primitives import basis as basis_module
    from aldmp_torch.primitives.traceable import TraceableALDMP
    from aldmp_torch.skills import reproduce_aldmp

    def mirrored(x, n_basis, alpha_x):
        return normalized_basis(x, n_basis, alpha_x).flip(-1)

    monkeypatch.setitem(basis_module.BASES, "mirrored", mirrored)

    @dataclass(frozen=True)
    class MirroredConfig(ALDMPConfig):
        @property
        def basis(self) -> str:
            return "mirrored"

    s = torch.linspace(0, 1, 60, dtype=torch.float64)
    pos = torch.stack([s, torch.sin(3 * s), s**2], -1)[None]
    t = (s + 0.3 * s**2)[None]
    opts = dict(n_basis=8, n_speed_basis=6, method=method)
    ref = fit_aldmp(pos, t, config=ALDMPConfig(**opts), backend="torch")
    got = fit_aldmp(pos, t, config=MirroredConfig(**opts), backend="auto")  # the kernel refuses
    # the mirrored design matrix has its columns reversed: so have the least-squares weights
    torch.testing.assert_close(got.weights, ref.weights.flip(-1), rtol=1e-6, atol=1e-9)
    torch.testing.assert_close(got.speed_weights, ref.speed_weights.flip(-1), rtol=1e-6, atol=1e-9)
    graph_w, _, status = TraceableALDMP(MirroredConfig(**opts), torch.float64)(
        pos, t, torch.tensor([60])
    )
    assert status.tolist() == [0]
    torch.testing.assert_close(graph_w, got.weights, rtol=1e-6, atol=1e-9)
    a, b = rollout_aldmp(ref, 0.01), rollout_aldmp(got, 0.01)
    torch.testing.assert_close(b.positions, a.positions, rtol=1e-6, atol=1e-9)
    # the skill-learning rollout (clipped speed) follows the config's basis too
    a, b = reproduce_aldmp(ref, steps=100), reproduce_aldmp(got, steps=100)
    torch.testing.assert_close(b.positions, a.positions, rtol=1e-6, atol=1e-9)
