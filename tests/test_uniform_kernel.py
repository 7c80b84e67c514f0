"""The fused CPU kernel of the uniform AL-DMP method against its torch reference.

The kernel (``aldmp_torch/primitives/_uniform_kernel.py``) must give the torch code's results to
rounding, defer to it every trajectory it cannot fit with certainty, and so report exactly the
same problems. Tolerances: in float64 both compute the same formulas in the same precision (the
kernel accumulates in a different order): 1e-9 relative, except for the speed weights: with fewer
samples than speed basis functions the ridge system of eq. (28) has a condition number up to
1 / regularization = 1e8, and the kernel's Cholesky solve and torch's LU solve round differently:
1e-6 there. In float32 the kernel works in float64
inside, so it is compared with the float64 reference under the float32 bound of
tests/test_aldmp.py (1e-3 on the weights).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aldmp_torch.errors import ConfigError, InvalidTrajectoryError
from aldmp_torch.primitives import ALDMPConfig, ALDMPParams, fit_aldmp
from aldmp_torch.primitives._uniform_kernel import HAVE_NUMBA
from aldmp_torch.primitives.aldmp import (
    TORCH_CPU_CHUNK_SIZE,
    UNIFORM_KERNEL_CHUNK_SIZE,
    aldmp_chunk_size,
)

pytestmark = [
    pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed"),
    pytest.mark.usefixtures("single_thread"),
]

#: Every floating-point result of a fit (``valid`` is compared on its own).
FIELDS = tuple(
    f.name for f in dataclasses.fields(ALDMPParams) if f.name not in ("valid", "problems", "config")
)


def _both(pos, t=None, lengths=None, cfg=None, **kw):
    kernel = fit_aldmp(pos, t, lengths, cfg, backend="numba", on_error="skip", **kw)
    ref = fit_aldmp(pos, t, lengths, cfg, backend="torch", on_error="skip", **kw)
    return kernel, ref


def _assert_same(kernel, ref, rtol=1e-9, rtol_speed=1e-6):
    assert kernel.valid.tolist() == ref.valid.tolist()
    assert [dataclasses.astuple(p) for p in kernel.problems] == [
        dataclasses.astuple(p) for p in ref.problems
    ]
    for name in FIELDS:
        a, b = getattr(kernel, name), getattr(ref, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        tol = rtol_speed if name == "speed_weights" else rtol
        atol = tol * float(b.abs().nan_to_num().max())
        torch.testing.assert_close(a, b, rtol=tol, atol=atol, equal_nan=True)


def _random_batch(rng: np.random.Generator, b: int, k_max: int, d: int, spoil: bool):
    """Smooth random curves with random (non-uniform) sampling times, ragged, some spoilt."""
    lengths = rng.integers(3, k_max + 1, size=b)
    pos = np.full((b, k_max, d), np.nan)
    t = np.full((b, k_max), -7.0)
    for i, n in enumerate(lengths):
        u = np.sort(rng.uniform(0, 1, n))
        u = (u - u[0]) / max(u[-1] - u[0], 1e-9)
        freq = rng.uniform(0.2, 2.0, (1, d))
        phase = rng.uniform(0, 2 * np.pi, (1, d))
        pos[i, :n] = rng.normal(size=(1, d)) * u[:, None] + 0.3 * np.sin(
            np.pi * freq * u[:, None] + phase
        )
        t[i, :n] = np.cumsum(rng.uniform(0.2, 1.0, n))
        if spoil:
            kind = rng.integers(0, 8)
            j = int(rng.integers(0, n))
            if kind == 0:
                pos[i, j, 0] = np.nan
            elif kind == 1:
                t[i, j] = t[i, max(j - 1, 0)]
            elif kind == 2:
                pos[i, :n] = pos[i, 0]  # never moves
            elif kind == 3 and n > 6:  # a pause: the middle third holds still
                pos[i, n // 3 : 2 * n // 3] = pos[i, n // 3]
            elif kind == 4:
                pos[i, n - 1] = pos[i, 0]  # closed path: start == goal
    return torch.tensor(pos), torch.tensor(t), torch.tensor(lengths)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    b=st.integers(1, 12),
    k_max=st.integers(3, 60),
    d=st.integers(1, 4),
    spoil=st.booleans(),
    scaling=st.sampled_from(["length", "goal", "none"]),
    interpolation=st.sampled_from(["spline", "hermite"]),
    timed=st.booleans(),
    n_speed=st.sampled_from([1, 5, 7, 12, 20]),
)
def test_kernel_equals_the_torch_reference(
    seed, b, k_max, d, spoil, scaling, interpolation, timed, n_speed
):
    """Random ragged batches (garbage padding, non-uniform times, some spoilt trajectories):
    same values to rounding, same validity, same problem reports. ``n_speed`` = 7 (the window
    of the speed fit) takes its windowed path, the others its per-basis-function path."""
    pos, t, lengths = _random_batch(np.random.default_rng(seed), b, k_max, d, spoil)
    cfg = ALDMPConfig(
        scaling=scaling, interpolation=interpolation, n_basis=7, n_speed_basis=n_speed
    )
    kernel, ref = _both(pos, t if timed else None, lengths, cfg, dt=0.01)
    _assert_same(kernel, ref)


def test_kernel_defers_problems_and_raises_the_same_error(kit):
    demos = [kit.make_demo("curved_2d", "minimum_jerk"), kit.make_demo("helix_3d", "bounded_speed")]
    pos, t, lengths = kit.pad_batch(demos)
    pos[1, 20, 2] = float("inf")
    with pytest.raises(InvalidTrajectoryError) as by_kernel:
        fit_aldmp(pos, t, lengths, backend="numba")
    with pytest.raises(InvalidTrajectoryError) as by_torch:
        fit_aldmp(pos, t, lengths, backend="torch")
    assert str(by_kernel.value) == str(by_torch.value)
    assert by_kernel.value.problems[0].index == 1 and by_kernel.value.problems[0].sample == 20


@pytest.mark.parametrize("timing", ["minimum_jerk", "bounded_speed"])
@pytest.mark.parametrize("path", ["curved_2d", "helix_3d", "sharp_2d"])
def test_kernel_on_the_test_demonstrations(kit, path, timing):
    pos, t = kit.make_demo(path, timing).batch()
    _assert_same(*_both(pos, t))


def test_kernel_with_a_pause_inside(kit):
    demo = kit.insert_pause(kit.make_demo("curved_2d", "bounded_speed"), 80, 0.3)
    kernel, ref = _both(*demo.batch())
    assert float(ref.pause_duration[0]) > 0.25
    _assert_same(kernel, ref)


def test_float32_kernel_is_within_the_float32_bound_of_the_float64_reference(kit):
    demos = [kit.make_demo(p, tm) for p in ("curved_2d", "sharp_2d") for tm in kit.TIMINGS]
    pos, t, lengths = kit.pad_batch(demos)
    ref = fit_aldmp(pos, t, lengths, backend="torch")
    k32 = fit_aldmp(pos.float(), t.float(), lengths, backend="numba")
    assert k32.weights.dtype == torch.float32
    assert kit.rel_change(k32.weights, ref.weights) < 1e-3
    for name in ("speed_weights", "length", "z0", "goal"):
        assert kit.rel_change(getattr(k32, name), getattr(ref, name)) < 1e-5, name


@pytest.mark.parametrize("seed", [1, 3, 7])
def test_float32_kernel_on_ragged_spoilt_batches(seed):
    """float32 data, ragged, partly spoilt (the speed fit's float32 path): the same validity
    and problem reports as the float32 torch reference, and speed weights within the float32
    bound of the weights in tests/test_aldmp.py (1e-3) of the float64 fit of the same numbers
    on the trajectories of 40 samples or more (here up to 6e-5; the float32 torch reference's
    own error is of the same order, up to 1e-4)."""
    pos, t, lengths = _random_batch(np.random.default_rng(seed), 40, 150, 3, spoil=True)
    pos, t = pos.float(), t.float()
    kernel = fit_aldmp(pos, t, lengths, backend="numba", on_error="skip")
    ref = fit_aldmp(pos, t, lengths, backend="torch", on_error="skip")
    assert kernel.valid.tolist() == ref.valid.tolist()
    assert [dataclasses.astuple(p) for p in kernel.problems] == [
        dataclasses.astuple(p) for p in ref.problems
    ]
    ref64 = fit_aldmp(pos.double(), t.double(), lengths, backend="torch", on_error="skip")
    rows = kernel.valid & ref64.valid & (lengths >= 40)
    assert int(rows.sum()) >= 10
    v, v64 = kernel.speed_weights.double()[rows], ref64.speed_weights[rows]
    assert kernel.speed_weights.dtype == torch.float32
    assert float(((v - v64).norm(dim=1) / v64.norm(dim=1)).max()) < 1e-3


def test_thread_count_and_chunks_do_not_change_the_results():
    pos, t, lengths = _random_batch(np.random.default_rng(3), 600, 50, 3, spoil=True)
    one = fit_aldmp(pos, t, lengths, backend="numba", on_error="skip")
    torch.set_num_threads(2)  # the single_thread fixture restores the setting afterwards
    two = fit_aldmp(pos, t, lengths, backend="numba", on_error="skip")
    assert torch.get_num_threads() == 2  # the fit's torch code ran on one thread, restored
    chunked = fit_aldmp(pos, t, lengths, backend="numba", on_error="skip", chunk_size=37)
    for other in (two, chunked):
        for name in FIELDS:
            a, b = getattr(one, name).nan_to_num(7.0), getattr(other, name).nan_to_num(7.0)
            assert torch.equal(a, b), name
        assert one.problems == other.problems


def test_torch_runs_on_one_thread_beside_the_kernel_threads(monkeypatch):
    """Inside a fit on the kernel, torch's operations run on one intra-op thread (a woken OpenMP
    pool spins beside the kernel's threads) while the kernel gets the threads torch had; the
    deferred rows' torch refit gets them too; the setting is restored afterwards."""
    from aldmp_torch.primitives import _threads, aldmp

    seen, chunks = [], []
    run, fit_chunk = _threads.run_in_threads, aldmp._fit_chunk

    def watched_run(work, n, threads=None, **kw):
        seen.append((threads, torch.get_num_threads()))
        return run(work, n, threads, **kw)

    def watched_chunk(*args, backend="torch", **kw):
        chunks.append((backend, torch.get_num_threads()))
        return fit_chunk(*args, backend=backend, **kw)

    monkeypatch.setattr(_threads, "run_in_threads", watched_run)
    monkeypatch.setattr(aldmp, "_fit_chunk", watched_chunk)
    pos, t, lengths = _random_batch(np.random.default_rng(5), 600, 40, 3, spoil=True)
    torch.set_num_threads(2)  # the single_thread fixture restores the setting afterwards
    fit = fit_aldmp(pos, t, lengths, backend="numba", on_error="skip")
    assert not bool(fit.valid.all())  # some rows were deferred to the torch code
    assert seen == [(2, 1)]
    assert chunks == [("numba", 1), ("torch", 2)]  # the checks before the kernel; the refit
    assert torch.get_num_threads() == 2
    assert _threads.kernel_threads() == 2


def test_auto_backend_and_its_limits(demo_2d):
    pos, t = demo_2d.batch()
    assert aldmp_chunk_size(pos) == UNIFORM_KERNEL_CHUNK_SIZE
    assert pos.device.type == "cpu"  # the torch code's chunk on CPUs (GPUs: default_chunk_size)
    assert aldmp_chunk_size(pos, backend="torch") == TORCH_CPU_CHUNK_SIZE
    assert aldmp_chunk_size(pos, ALDMPConfig(method="adaptive")) == TORCH_CPU_CHUNK_SIZE
    # Gradients need the torch code: "auto" takes it, "numba" says why it cannot run.
    pos = pos.clone().requires_grad_(True)
    fit_aldmp(pos, t).weights.sum().backward()
    assert pos.grad is not None and bool(torch.isfinite(pos.grad).all())
    with pytest.raises(ConfigError, match="requires grad"):
        fit_aldmp(pos, t, backend="numba")
    with pytest.raises(ConfigError, match="method='adaptive'"):
        fit_aldmp(pos.detach(), t, config=ALDMPConfig(method="adaptive"), backend="numba")
    with pytest.raises(ConfigError, match="backend must be one of"):
        fit_aldmp(pos.detach(), t, backend="cuda")


def test_speed_solve_reports_a_matrix_it_cannot_factor():
    """The solve of eq. (28) returns False (the trajectory goes to torch) instead of writing
    weights that are not finite, here because of a NaN arc length."""
    from aldmp_torch.primitives._uniform_kernel import speed_scratch, speed_weights
    from aldmp_torch.primitives.basis import basis_centers, basis_widths

    c = basis_centers(5, 2.0)
    smov = np.array([0.0, 0.5, np.nan, 1.0])
    out = np.full((1, 5), 7.0)
    args = (np.zeros((1, 1)), 0, False, 0.1, 4, 1.0, c.numpy(), basis_widths(c).numpy(), 2.0, 1e-8)
    scratch = speed_scratch(c.numpy(), basis_widths(c).numpy(), np.finfo(np.float64).eps, 4)
    assert not speed_weights(smov, *args, scratch, out)
    assert (out == 7.0).all()
    smov[2] = 0.75
    assert speed_weights(smov, *args, scratch, out)
    assert np.isfinite(out).all()


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("alpha_x", [0.5, 2.0, 8.0, 40.0])
@pytest.mark.parametrize("m", [1, 2, 5, 7, 8, 20, 60])
def test_speed_basis_sums_match_the_softmax(m, alpha_x, dtype):
    """The speed fit's basis (windows or runs of samples a basis function matters on, no shift
    by the largest logit, the vectorised exponential; float32's cut and exponentials for float32
    data) against ``normalized_basis`` of the torch code in float64, on phases that fall along
    the samples, with pauses (repeated arc lengths)."""
    from aldmp_torch.primitives._aldmp_core import speed_weights as _fit_speed
    from aldmp_torch.primitives._uniform_kernel import speed_scratch, speed_weights
    from aldmp_torch.primitives.aldmp import ALDMPConfig
    from aldmp_torch.primitives.basis import basis_centers, basis_widths

    rng = np.random.default_rng(m)
    k = 150
    smov = np.sort(rng.uniform(0, 2.5, k))
    smov[0] = 0.0
    smov[40:55] = smov[40]  # a pause
    t = np.cumsum(rng.uniform(0.01, 0.05, k))[None].astype(dtype)
    c = basis_centers(m, alpha_x)
    out = np.empty((1, m))
    args = (t, 0, True, 0.0, k, smov[-1], c.numpy(), basis_widths(c).numpy(), alpha_x, 1e-8)
    scratch = speed_scratch(c.numpy(), basis_widths(c).numpy(), np.finfo(dtype).eps, k)
    assert speed_weights(smov, *args, scratch, out)
    cfg = ALDMPConfig(n_speed_basis=m, alpha_x=alpha_x)
    s, ct = torch.tensor(smov)[None], torch.tensor(t).double()
    ref = _fit_speed(s, ct, torch.tensor([k]), s[:, -1], cfg)
    tol = 1e-6 if dtype == np.float64 else 1e-5
    torch.testing.assert_close(torch.tensor(out), ref, rtol=tol, atol=tol * float(ref.abs().max()))


@pytest.mark.parametrize("wider", [1.0, 16.0])
def test_speed_fit_of_the_runs_equals_a_dense_ridge_solve(wider):
    """The per-basis-function path of the speed fit (float64 data: the window is too narrow)
    against a dense float64 ridge solve of eq. (28) with the same basis, both for a half
    bandwidth its one-pass sums cover (the default basis) and for a wider one that takes a dot
    product a pair (widths / 16)."""
    from aldmp_torch.primitives._uniform_kernel import (
        _QMAX,
        negligible_logit,
        speed_scratch,
        speed_weights,
    )
    from aldmp_torch.primitives.basis import basis_centers, basis_widths

    m, alpha_x, k = 20, 2.0, 180
    rng = np.random.default_rng(7)
    smov = np.concatenate([[0.0], np.cumsum(rng.uniform(0.0, 0.02, k - 1))])
    t = np.cumsum(rng.uniform(0.01, 0.03, k))[None]
    c = basis_centers(m, alpha_x).numpy()
    h = basis_widths(basis_centers(m, alpha_x)).numpy() / wider
    out = np.empty((1, m))
    scratch = speed_scratch(c, h, np.finfo(np.float64).eps, k)
    reg = 1e-4  # a ridge that keeps the system well conditioned: the comparison is of the sums
    assert speed_weights(smov, t, 0, True, 0.0, k, smov[-1], c, h, alpha_x, reg, scratch, out)
    # which sums ran: the farthest pair of basis functions whose ranges overlap
    reach = np.sqrt(-negligible_logit(float(np.finfo(np.float64).eps), m) / h)
    x = np.exp(-alpha_x * smov / smov[-1])
    inside = (x[:, None] > c - reach) & (x[:, None] < c + reach)  # (k, m)
    both = inside.T.astype(int) @ inside.astype(int)
    q = max(j - i for i in range(m) for j in range(i, m) if both[i, j])
    assert (q <= _QMAX) == (wider == 1.0)
    phi = np.exp(-h * (x[:, None] - c) ** 2)
    psi = phi / phi.sum(axis=1, keepdims=True)
    speed = np.diff(smov) / np.diff(t[0])
    target = (np.append(speed, speed[-1]) - 1.0) / x
    g = psi.T @ psi
    lam = max(reg * np.trace(g) / m, 1e-12)
    ref = np.linalg.solve(g + lam * np.eye(m), psi.T @ target)
    np.testing.assert_allclose(out[0], ref, rtol=0, atol=1e-11 * np.abs(ref).max())


@pytest.mark.parametrize("eps", [float(np.finfo(np.float64).eps), float(np.finfo(np.float32).eps)])
@pytest.mark.parametrize("alpha_x", [0.5, 2.0, 8.0, 40.0])
@pytest.mark.parametrize("m", [1, 2, 5, 7, 8, 20, 60])
def test_speed_basis_cut_leaves_out_less_than_the_unit_roundoff(m, alpha_x, eps):
    """The bound behind the speed fit's banded basis, on a dense grid of phases of the whole
    range [exp(-alpha_x), 1] (eqs. 24-26), in float64: the largest logit of a phase is at least
    -2; the terms below the cut of ``negligible_logit`` weigh below eps / 2 of the sum; and
    where the windowed path runs (its test on ``lim`` passes), every term outside the window of
    a phase is below the cut."""
    from aldmp_torch.primitives._uniform_kernel import _BAND, negligible_logit
    from aldmp_torch.primitives.basis import basis_centers, basis_widths

    c = basis_centers(m, alpha_x).numpy()
    h = basis_widths(basis_centers(m, alpha_x)).numpy()
    x = np.concatenate([np.geomspace(np.exp(-alpha_x), 1.0, 20_001), c])
    logits = -h * (x[:, None] - c) ** 2  # (phases, m)
    assert logits.max(axis=1).min() >= -2.0 - 1e-12
    cut = negligible_logit(eps, m)
    terms = np.exp(logits)
    left_out = np.where(logits < cut, terms, 0.0).sum(axis=1) / terms.sum(axis=1)
    assert left_out.max() <= eps / 2
    reach = np.sqrt(-cut / h)
    down, up = c - reach, c + reach
    if m < _BAND or any(down[i] < up[i + _BAND] for i in range(m - _BAND)):
        return  # the per-basis-function path
    first = np.minimum((x[:, None] <= down).sum(axis=1), m - 1)  # first i with x > down[i]
    w = np.minimum(first, m - _BAND)
    i = np.arange(m)
    outside = (i < w[:, None]) | (i >= w[:, None] + _BAND)
    assert (logits[outside] <= cut + 1e-9).all()


def test_windowed_speed_path_runs_for_the_default_float32_fit():
    """The windowed path (one pass over the samples) covers the default float32 fit (M = 20,
    alpha_x = 2); float64 needs a wider window there and takes the per-basis-function path."""
    from aldmp_torch.primitives._uniform_kernel import _BAND, negligible_logit
    from aldmp_torch.primitives.basis import basis_centers, basis_widths

    cfg = ALDMPConfig()
    c = basis_centers(cfg.n_speed_basis, cfg.alpha_x).numpy()
    h = basis_widths(basis_centers(cfg.n_speed_basis, cfg.alpha_x)).numpy()
    for eps, windowed in ((np.finfo(np.float32).eps, True), (np.finfo(np.float64).eps, False)):
        reach = np.sqrt(-negligible_logit(float(eps), c.shape[0]) / h)
        fits = all(c[i] - reach[i] >= c[i + _BAND] + reach[i + _BAND] for i in range(20 - _BAND))
        assert fits == windowed


def test_float32_speed_fit_matches_the_float64_fit_of_the_same_data(kit):
    """float32 data: the speed fit's float32 basis (float32 cut and exponentials) against the
    torch reference in float64 on the same (float32) numbers, on the test demonstrations and
    a batch of minimum-jerk movements: within 1e-5 relative (the float32 bound of the speed
    weights in tests/test_aldmp.py), with float32 outputs."""
    demos = [
        kit.make_demo(p, tm) for p in ("curved_2d", "sharp_2d", "helix_3d") for tm in kit.TIMINGS
    ]
    pos, t, lengths = kit.pad_batch(demos)
    pos32, t32 = pos.float(), t.float()
    k32 = fit_aldmp(pos32, t32, lengths, backend="numba")
    ref = fit_aldmp(pos32.double(), t32.double(), lengths, backend="torch")
    assert k32.speed_weights.dtype == torch.float32
    assert kit.rel_change(k32.speed_weights, ref.speed_weights) < 1e-5
    rng = np.random.default_rng(5)
    u = torch.linspace(0, 1, 200, dtype=torch.float64)
    p = (10 * u**3 - 15 * u**4 + 6 * u**5).view(1, -1, 1)
    goal = torch.tensor(rng.normal(size=(64, 1, 3)))
    wiggle = torch.tensor(rng.uniform(0.2, 1.2, (64, 1, 3)))
    x32 = (goal * p + wiggle * torch.sin(torch.pi * 2.0 * p)).float()
    k32 = fit_aldmp(x32, backend="numba")
    ref = fit_aldmp(x32.double(), backend="torch")
    err = (k32.speed_weights.double() - ref.speed_weights).norm(dim=1)
    assert float((err / ref.speed_weights.norm(dim=1)).max()) < 1e-5


@pytest.mark.parametrize("q", [0, 1, 3, 6, 9])
@pytest.mark.parametrize("m", [7, 12, 20])
def test_band_solve_equals_a_dense_ridge_solve(m, q):
    """The banded Cholesky solve of the speed fit (its general loops, and the unrolled ones on
    an extended matrix for the window's half bandwidth) against numpy's dense solve of the same
    ridge system, with garbage in the band entries outside the matrix."""
    from aldmp_torch.primitives._uniform_kernel import _band_solve, speed_scratch
    from aldmp_torch.primitives.basis import basis_centers, basis_widths

    q = min(q, m - 1)
    rng = np.random.default_rng(m * 10 + q)
    a = rng.uniform(0, 1, (3 * m, m))
    i = np.arange(m)
    a *= np.abs(i[None] - np.linspace(0, m - 1, 3 * m)[:, None]) <= q / 2  # band of width q
    g = a.T @ a
    g[np.abs(i[:, None] - i[None]) > q] = 0.0
    f = rng.normal(size=m)
    c = basis_centers(m, 2.0)
    band, rhs = speed_scratch(c.numpy(), basis_widths(c).numpy(), 1e-16, 4)[:2]
    band[:] = rng.normal(size=band.shape) * 1e3
    rhs[:] = rng.normal(size=rhs.shape) * 1e3
    for o in range(q + 1):
        band[o, : m - o] = np.diagonal(g, o)
    rhs[:m] = f
    assert _band_solve(band, rhs, m, q, 1e-8)
    lam = max(1e-8 * np.trace(g) / m, 1e-12)
    np.testing.assert_allclose(rhs[:m], np.linalg.solve(g + lam * np.eye(m), f), rtol=1e-8)


def test_vectorised_float32_exponential_is_within_two_ulp():
    from aldmp_torch.primitives._uniform_kernel import exp_flat

    a = -np.concatenate([np.linspace(0, 87, 100_001), np.geomspace(1e-30, 1.0, 1001)])
    a32 = a.astype(np.float32).astype(np.float64)
    out = a.copy()
    exp_flat(out, np.empty(a.shape[0], dtype=np.int64), a.shape[0], True)
    exact = np.exp(a32)
    assert (out.astype(np.float32) == out).all()  # float32 values
    ulp = np.spacing(exact.astype(np.float32)).astype(np.float64)
    assert (np.abs(out - exact) <= 2 * ulp).all()
    out = a.copy()
    exp_flat(out, np.empty(a.shape[0], dtype=np.int64), a.shape[0], False)
    np.testing.assert_allclose(out, np.exp(a), rtol=2.3e-16, atol=0)


def test_float32_storage_exponential_is_the_float32_path_of_exp_flat():
    """exp_flat32 (the windowed speed fit's float32 storage) gives exp_flat's float32 values
    to the bit, down to the floor of the logits (-87, where p 2^n is still a normal float32)."""
    from aldmp_torch.primitives._uniform_kernel import exp_flat, exp_flat32

    a = -np.concatenate([np.linspace(0, 87, 100_001), np.geomspace(1e-30, 1.0, 1001)])
    a32 = a.astype(np.float32)
    ref = a32.astype(np.float64)
    exp_flat(ref, np.empty(a.shape[0], dtype=np.int64), a.shape[0], True)
    out = a32.copy()
    exp_flat32(out, np.empty(a.shape[0], dtype=np.int32), a.shape[0])
    assert out.dtype == np.float32
    assert (out.astype(np.float64) == ref).all()


def test_vectorised_exponential_and_its_reciprocal_are_within_two_ulp():
    """The speed fit's phase and its reciprocal (``exp_pair_into``) against numpy's exp, on the
    whole range the phase takes: within 2 ulp; the range before the loop's start is untouched."""
    from aldmp_torch.primitives._uniform_kernel import exp_pair_into

    a = -np.concatenate([np.linspace(0, 700, 100_001), np.geomspace(1e-300, 1.0, 1001), [0.0]])
    n = a.shape[0]
    out = np.full((2, n), -1.0)
    inv = a.copy()
    exp_pair_into(inv, out, 1, np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64), 3, n)
    for got, exact in ((out[1, 3:], np.exp(a[3:])), (inv[3:], np.exp(-a[3:]))):
        assert (np.abs(got - exact) <= 2 * np.spacing(exact)).all()
    assert (out[1, :3] == -1.0).all() and (inv[:3] == a[:3]).all() and (out[0] == -1.0).all()


@pytest.mark.parametrize(
    ("name", "kwargs"), [("msr_action3d", {"cvpr12_only": True}), ("roag", {}), ("lasa", {})]
)
def test_kernel_equals_the_torch_reference_on_real_recordings(name, kwargs):
    """Noisy real data (pauses, dense slow ends, 15-100 Hz): same results to rounding."""
    import warnings

    from aldmp_torch.datasets import load_dataset
    from aldmp_torch.errors import DatasetNotFoundError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds = load_dataset(name, **kwargs)
    except DatasetNotFoundError as exc:
        pytest.skip(f"data set {name!r} absent: {exc}")
    pos, t, lengths = (torch.as_tensor(a) for a in ds.to_padded())
    kernel, ref = _both(pos.double(), t.double(), lengths.long())
    assert bool(ref.valid.all())
    _assert_same(kernel, ref)
