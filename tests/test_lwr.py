"""Tests of the locally weighted regression over queries (Section 5, eqs. 42-45)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from aldmp_torch.errors import ALDMPError, ConfigError
from aldmp_torch.skills.lwr import (
    LocallyWeightedRegression,
    QueryOutsideSupportError,
    default_k,
    kernel_average,
    kernel_weights,
    knn_bandwidth,
    local_linear,
    locally_weighted_lstsq,
    query_distances,
    regress,
    tricube,
    tricube_kernel,
)

DTYPES = [torch.float32, torch.float64]


def _grid(n_side: int = 7, dtype=torch.float64) -> torch.Tensor:
    a = torch.linspace(-1.0, 1.0, n_side, dtype=dtype)
    gx, gy = torch.meshgrid(a, a, indexing="ij")
    return torch.stack([gx.reshape(-1), gy.reshape(-1)], dim=1)


# --- kernel (eq. 43) -------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES)
def test_tricube_value_support_and_dtype(dtype):
    u = torch.tensor([0.0, 0.5, -0.5, 0.999, 1.0, 1.5, -3.0], dtype=dtype)
    k = tricube(u)
    assert k.dtype == dtype
    assert k[0] == 1.0
    assert k[1] == pytest.approx((1 - 0.125) ** 3)
    assert k[1] == k[2]  # symmetric
    assert k[3] > 0
    assert torch.all(k[4:] == 0)


def test_tricube_first_and_second_derivatives_vanish_at_support_edge():
    # Continuity of K, K' and K'' at |u| = 1: inside values tend to 0 like the outside ones.
    def derivs(x: float):
        u = torch.tensor(x, dtype=torch.float64, requires_grad=True)
        k = tricube(u)
        (g,) = torch.autograd.grad(k, u, create_graph=True)
        (h,) = torch.autograd.grad(g, u)
        return float(k.detach()), float(g.detach()), float(h)

    # Near the edge K = O(eps^3), K' = O(eps^2), K'' = O(eps): all three tend to the outside 0.
    for eps in (1e-2, 1e-3, 1e-5):
        k_in, g_in, h_in = derivs(1.0 - eps)
        k_out, g_out, h_out = derivs(1.0 + eps)
        assert abs(k_in) <= 30 * eps**3 and abs(g_in) <= 90 * eps**2 and abs(h_in) <= 200 * eps
        assert k_out == 0 and g_out == 0 and h_out == 0
    # and at 0 the kernel has a smooth maximum
    assert derivs(0.0)[1] == 0.0


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=2, max_size=20))
def test_tricube_in_unit_interval_and_decreasing_in_abs(xs):
    u = torch.tensor(sorted(abs(x) for x in xs), dtype=torch.float64)
    k = tricube(u)
    assert torch.all((k >= 0) & (k <= 1))
    assert torch.all(k[1:] <= k[:-1])


def test_tricube_kernel_per_query_bandwidth():
    d = torch.tensor([[0.5, 1.0], [0.5, 1.0]], dtype=torch.float64)
    w = tricube_kernel(d, torch.tensor([1.0, 2.0], dtype=torch.float64))
    assert w[0, 1] == 0 and w[1, 1] > 0
    assert w[1, 0] == pytest.approx(float(tricube(torch.tensor(0.25))))


# --- distances and bandwidth -----------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES)
def test_query_distances_match_numpy(dtype):
    rng = np.random.default_rng(0)
    q, e = rng.normal(size=(5, 3)), rng.normal(size=(7, 3))
    d = query_distances(torch.tensor(q, dtype=dtype), torch.tensor(e, dtype=dtype))
    assert d.shape == (5, 7) and d.dtype == dtype
    expect = np.linalg.norm(q[:, None] - e[None], axis=-1)
    np.testing.assert_allclose(d.numpy(), expect, rtol=1e-5 if dtype == torch.float32 else 1e-12)
    with pytest.raises(ConfigError):
        query_distances(torch.zeros(2, 3), torch.zeros(4, 2))


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 30),
    m=st.integers(1, 3),
    k=st.integers(1, 10),
    seed=st.integers(0, 10_000),
)
def test_auto_bandwidth_gives_at_least_k_examples_weight(n, m, k, seed):
    g = torch.Generator().manual_seed(seed)
    ex = torch.rand(n, m, generator=g, dtype=torch.float64)
    q = torch.rand(4, m, generator=g, dtype=torch.float64) * 3 - 1  # some far outside
    w, h = kernel_weights(q, ex, "auto", k=k)
    assert torch.all(h > 0) and torch.all(torch.isfinite(w))
    assert torch.all((w > 0).sum(1) >= min(k, n))


def test_knn_bandwidth_respects_exclusion_and_duplicates():
    ex = torch.tensor([[0.0], [0.0], [1.0], [2.0], [3.0]], dtype=torch.float64)
    d = query_distances(torch.tensor([[0.0]], dtype=torch.float64), ex)
    # k = 2 -> second-nearest distance is 0 (duplicate): the nearest positive one is used
    assert float(knn_bandwidth(d, 2, 1.5)[0]) == pytest.approx(1.5)
    excl = torch.tensor([[True, True, False, False, False]])
    assert float(knn_bandwidth(d, 2, 1.5, excl)[0]) == pytest.approx(3.0)
    with pytest.raises(ConfigError):
        knn_bandwidth(d, 2, 1.0)
    with pytest.raises(ConfigError):
        knn_bandwidth(d, 0, 1.5)
    assert default_k(2) == 6


def test_fixed_bandwidth_outside_support_raises_or_widens():
    ex = _grid(5)
    q = torch.tensor([[0.0, 0.0], [10.0, 10.0], [-9.0, 0.0]], dtype=torch.float64)
    with pytest.raises(QueryOutsideSupportError) as info:
        kernel_weights(q, ex, 0.2)
    assert info.value.indices == [1, 2]
    assert "query 1 at [10.0, 10.0]" in str(info.value)
    assert isinstance(info.value, ALDMPError)
    w, h = kernel_weights(q, ex, 0.2, on_empty="widen")
    assert float(h[0]) == pytest.approx(0.2)  # the good query keeps its bandwidth
    assert float(h[1]) > 0.2 and torch.all(w.sum(1) > 0)
    vals = torch.arange(len(ex), dtype=torch.float64)
    assert torch.all(torch.isfinite(kernel_average(vals, w)))
    with pytest.raises(ConfigError):
        kernel_weights(q, ex, "wide")
    with pytest.raises(ConfigError):
        kernel_weights(q, ex, -1.0)
    with pytest.raises(ConfigError):
        kernel_weights(q, ex, 0.2, on_empty="nan")


def test_all_examples_excluded_is_an_error():
    ex = _grid(3)
    with pytest.raises(QueryOutsideSupportError):
        kernel_weights(ex[:1], ex, "auto", exclude=torch.ones(len(ex), dtype=torch.bool))


# --- estimators ------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("method", ["constant", "linear"])
def test_reproduces_own_example_with_small_bandwidth(dtype, method):
    ex = _grid(6, dtype)
    g = torch.Generator().manual_seed(1)
    values = torch.randn(len(ex), 4, 5, generator=g, dtype=dtype)
    w, _ = kernel_weights(ex, ex, 1e-3)
    out = regress(values, ex, ex, w, method)
    assert out.shape == values.shape and out.dtype == dtype
    torch.testing.assert_close(out, values, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("dtype", DTYPES)
def test_local_linear_recovers_linear_field_exactly(dtype):
    g = torch.Generator().manual_seed(2)
    ex = torch.rand(40, 2, generator=g, dtype=torch.float64).to(dtype)
    a = torch.randn(2, 3, generator=g, dtype=dtype)
    c = torch.randn(3, generator=g, dtype=dtype)
    values = ex @ a + c
    q = torch.rand(10, 2, generator=g, dtype=torch.float64).to(dtype) * 0.8 + 0.1
    w, _ = kernel_weights(q, ex, "auto")
    out = local_linear(values, ex, q, w, rank_tol=0.0)
    tol = 1e-4 if dtype == torch.float32 else 1e-10
    torch.testing.assert_close(out, q @ a + c, rtol=tol, atol=tol)
    # the kernel average is biased on scattered samples
    avg = kernel_average(values, w)
    assert (avg - (q @ a + c)).abs().max() > 10 * tol


def test_kernel_average_recovers_linear_field_on_symmetric_samples():
    # With samples placed symmetrically around the query (grid node, support inside the grid)
    # the first-order terms cancel: the local-constant estimate is exact for a linear field.
    ex = _grid(9)
    a = torch.tensor([[1.5, -2.0], [0.5, 3.0]], dtype=torch.float64)
    values = ex @ a + 0.25
    q = torch.tensor([[0.0, 0.0], [0.25, -0.25]], dtype=torch.float64)  # interior grid nodes
    w, _ = kernel_weights(q, ex, 0.55)
    torch.testing.assert_close(kernel_average(values, w), q @ a + 0.25)


def test_local_linear_degenerate_support_falls_back_to_average():
    # all weighted examples on one line: no slope across it, finite result
    ex = torch.tensor([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], dtype=torch.float64)
    values = torch.tensor([[0.0], [1.0], [2.0]], dtype=torch.float64)
    q = torch.tensor([[1.0, 0.5]], dtype=torch.float64)
    w, _ = kernel_weights(q, ex, "auto")
    out = local_linear(values, ex, q, w)
    assert torch.isfinite(out).all()
    assert float(out[0, 0]) == pytest.approx(1.0, abs=1e-6)


def test_nan_in_unused_examples_does_not_leak():
    ex = _grid(4)
    values = torch.ones(len(ex), 3, dtype=torch.float64)
    values[0] = float("nan")
    exclude = torch.zeros(len(ex), dtype=torch.bool)
    exclude[0] = True
    w, _ = kernel_weights(ex[:3], ex, "auto", exclude=exclude)
    for method in ("constant", "linear"):
        out = regress(values, ex, ex[:3], w, method)
        assert torch.isfinite(out).all()
        torch.testing.assert_close(out, torch.ones_like(out))
    design = torch.rand(6, 3, dtype=torch.float64)
    targets = torch.randn(len(ex), 6, 2, dtype=torch.float64)
    targets[0] = float("nan")
    assert torch.isfinite(locally_weighted_lstsq(design, targets, w)).all()


def test_batched_equals_one_query_at_a_time():
    g = torch.Generator().manual_seed(3)
    ex = torch.rand(25, 2, generator=g, dtype=torch.float64)
    values = torch.randn(25, 7, generator=g, dtype=torch.float64)
    q = torch.rand(6, 2, generator=g, dtype=torch.float64)
    for method in ("constant", "linear"):
        w, _ = kernel_weights(q, ex, "auto")
        batched = regress(values, ex, q, w, method)
        for i in range(len(q)):
            wi, _ = kernel_weights(q[i : i + 1], ex, "auto")
            torch.testing.assert_close(
                batched[i : i + 1], regress(values, ex, q[i : i + 1], wi, method)
            )


@pytest.mark.parametrize("dtype", DTYPES)
def test_lstsq_shared_design_equals_average_of_per_example_fits(dtype):
    g = torch.Generator().manual_seed(4)
    n, k, p, d = 12, 30, 6, 3
    a = torch.rand(k, p, generator=g, dtype=torch.float64)
    f = torch.randn(n, k, d, generator=g, dtype=torch.float64)
    per_example = torch.linalg.lstsq(a.expand(n, k, p), f).solution  # (n, p, d)
    ex = torch.rand(n, 2, generator=g, dtype=torch.float64)
    q = torch.rand(4, 2, generator=g, dtype=torch.float64)
    w, _ = kernel_weights(q, ex, "auto")
    b = locally_weighted_lstsq(a.to(dtype), f.to(dtype), w.to(dtype), regularization=0.0)
    assert b.shape == (4, p, d) and b.dtype == dtype
    tol = 1e-4 if dtype == torch.float32 else 1e-9
    torch.testing.assert_close(b, kernel_average(per_example, w).to(dtype), rtol=tol, atol=tol)


def test_lstsq_per_example_design_matches_stacked_weighted_rows():
    rng = np.random.default_rng(5)
    n, k, p = 8, 20, 4
    a = rng.random((n, k, p))
    f = rng.normal(size=(n, k))
    lengths = rng.integers(8, k + 1, size=n)
    mask = np.arange(k)[None] < lengths[:, None]
    wq = rng.random((1, n)) * (rng.random((1, n)) > 0.3)
    wq[0, 0] = 0.7
    b = locally_weighted_lstsq(
        torch.tensor(a),
        torch.tensor(f),
        torch.tensor(wq),
        sample_mask=torch.tensor(mask),
        regularization=0.0,
    )
    rows_a = np.concatenate([np.sqrt(wq[0, i]) * a[i, : lengths[i]] for i in range(n)])
    rows_f = np.concatenate([np.sqrt(wq[0, i]) * f[i, : lengths[i]] for i in range(n)])
    expect = np.linalg.lstsq(rows_a, rows_f, rcond=None)[0]
    np.testing.assert_allclose(b[0].numpy(), expect, rtol=1e-8, atol=1e-10)
    with pytest.raises(ConfigError):
        locally_weighted_lstsq(torch.tensor(a[:, :5]), torch.tensor(f), torch.tensor(wq))


def test_estimator_conventions():
    ex = _grid(5).numpy()
    values = ex.sum(1, keepdims=True)
    est = LocallyWeightedRegression(bandwidth="auto", method="linear")
    assert est.bandwidth == "auto" and not hasattr(est, "queries_")
    assert est.fit(ex, values) is est
    pred = est.predict(np.array([0.1, 0.2]))
    assert pred.shape == (1, 1)
    assert float(pred[0, 0]) == pytest.approx(0.3, abs=1e-6)
    with pytest.raises(ConfigError):
        LocallyWeightedRegression(method="cubic").fit(ex, values)
    with pytest.raises(ConfigError):
        est.predict(np.array([[np.nan, 0.0]]))


def test_local_linear_ignores_thin_query_directions():
    # Queries on a plane measured in 3-D with millimetres of scatter across it; the values carry
    # noise. A slope along the thin direction would be fitted to the noise and extrapolate.
    g = torch.Generator().manual_seed(6)
    plane = _grid(7)
    ex = torch.cat([plane, 1e-3 * torch.randn(len(plane), 1, generator=g, dtype=torch.float64)], 1)
    values = plane @ torch.tensor([1.0, 2.0], dtype=torch.float64)
    values = values + 0.05 * torch.randn(len(plane), generator=g, dtype=torch.float64)
    q = torch.tensor([[0.1, 0.2, 0.02]], dtype=torch.float64)  # a little off the plane
    w, _ = kernel_weights(q, ex, "auto")
    truth = 0.1 + 2 * 0.2
    robust = float(local_linear(values, ex, q, w)[0])
    naive = float(local_linear(values, ex, q, w, rank_tol=0.0)[0])
    assert abs(robust - truth) < 0.1
    assert abs(naive - truth) > 5 * abs(robust - truth)
    with pytest.raises(ConfigError):
        local_linear(values, ex, q, w, rank_tol=1.0)


@pytest.mark.parametrize("dtype", DTYPES)
def test_gram_weighted_average_equals_stacked_least_squares(dtype):
    from aldmp_torch.skills.lwr import gram_weighted_average

    g = torch.Generator().manual_seed(7)
    n, k, p, d = 9, 25, 5, 3
    a = torch.rand(n, k, p, generator=g, dtype=torch.float64)  # one design per example
    f = torch.randn(n, k, d, generator=g, dtype=torch.float64)
    per_example = torch.linalg.lstsq(a, f).solution.transpose(1, 2)  # (n, d, p)
    grams = a.transpose(1, 2) @ a
    ex = torch.rand(n, 2, generator=g, dtype=torch.float64)
    q = torch.rand(3, 2, generator=g, dtype=torch.float64)
    w, _ = kernel_weights(q, ex, "auto")
    out = gram_weighted_average(per_example.to(dtype), grams.to(dtype), w.to(dtype), 0.0)
    stacked = locally_weighted_lstsq(a, f, w, regularization=0.0).transpose(1, 2)
    assert out.shape == (3, d, p) and out.dtype == dtype
    tol = 1e-3 if dtype == torch.float32 else 1e-8
    torch.testing.assert_close(out, stacked.to(dtype), rtol=tol, atol=tol)
    # equal Gram matrices: the kernel average
    same = gram_weighted_average(per_example, grams[:1].expand(n, -1, -1), w, 0.0)
    torch.testing.assert_close(same, kernel_average(per_example, w))
    with pytest.raises(ConfigError):
        gram_weighted_average(per_example, grams[:, :2, :2], w)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 25), seed=st.integers(0, 10_000), fixed=st.booleans())
def test_kernel_average_stays_within_the_weighted_examples(n, seed, fixed):
    # Eq. 45 is a convex combination: L and g of a generalized movement never leave the range of
    # the demonstrations that carry weight.
    g = torch.Generator().manual_seed(seed)
    ex = torch.rand(n, 2, generator=g, dtype=torch.float64)
    values = torch.randn(n, 3, generator=g, dtype=torch.float64)
    q = torch.rand(5, 2, generator=g, dtype=torch.float64)
    w, _ = kernel_weights(q, ex, 0.3 if fixed else "auto", on_empty="widen")
    out = kernel_average(values, w)
    for i in range(len(q)):
        used = values[w[i] > 0]
        assert torch.all(out[i] >= used.min(0).values - 1e-12)
        assert torch.all(out[i] <= used.max(0).values + 1e-12)
