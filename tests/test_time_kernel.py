"""The fused CPU kernels of the fits over normalised time against the torch references.

The kernels (``aldmp_torch/primitives/_time_kernel.py``) resample each trajectory over
normalised time as the torch code does: the C1 Hermite interpolant with Bessel tangents
(B-spline control points) and the C2 spline over ``u = (t - t0) / tau`` in float64 (DMP); the
fits keep the projection in torch. It must give the torch code's results to rounding, leave every trajectory it cannot fit
with certainty to it, and so report exactly the same problems. In float64 both evaluate the same
formulas in the same precision (the kernel groups the terms differently): 1e-9 relative. In
float32 the kernel works in float64 inside and is compared with the float64 reference.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from test_uniform_kernel import _random_batch  # the same random ragged, partly spoilt batches

from aldmp_torch.errors import ConfigError, InvalidTrajectoryError
from aldmp_torch.primitives import (
    BSplineConfig,
    BSplineParams,
    DMPConfig,
    DMPParams,
    IllConditionedWarning,
    fit_bspline,
    fit_dmp,
)
from aldmp_torch.primitives._time_kernel import HAVE_NUMBA

pytestmark = [
    pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed"),
    pytest.mark.usefixtures("single_thread"),
]


def _fields(cls) -> tuple[str, ...]:
    return tuple(
        f.name for f in dataclasses.fields(cls) if f.name not in ("valid", "problems", "config")
    )


def _assert_same(kernel, ref, fields, rtol=1e-9, scales=None):
    """Same validity, problems and values to ``rtol`` relative to the largest value of each
    field, or to ``scales[name]`` where that is larger."""
    assert kernel.valid.tolist() == ref.valid.tolist()
    assert [dataclasses.astuple(p) for p in kernel.problems] == [
        dataclasses.astuple(p) for p in ref.problems
    ]
    for name in fields:
        a, b = getattr(kernel, name), getattr(ref, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        atol = rtol * max(float(b.abs().nan_to_num().max()), (scales or {}).get(name, 0.0))
        torch.testing.assert_close(a, b, rtol=rtol, atol=atol, equal_nan=True)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    b=st.integers(1, 12),
    k_max=st.integers(3, 60),
    d=st.integers(1, 4),
    spoil=st.booleans(),
    timed=st.booleans(),
    n_basis=st.integers(4, 12),
)
def test_bspline_kernel_equals_the_torch_reference(seed, b, k_max, d, spoil, timed, n_basis):
    """Random ragged batches (garbage padding, non-uniform times, some spoilt trajectories):
    same values to rounding, same validity, same problem reports."""
    pos, t, lengths = _random_batch(np.random.default_rng(seed), b, k_max, d, spoil)
    cfg = BSplineConfig(n_basis=n_basis)
    t = t if timed else None
    kernel = fit_bspline(pos, t, lengths, cfg, dt=0.01, on_error="skip", backend="numba")
    ref = fit_bspline(pos, t, lengths, cfg, dt=0.01, on_error="skip", backend="torch")
    _assert_same(kernel, ref, _fields(BSplineParams))


def test_bspline_kernel_raises_the_same_error(kit):
    demos = [kit.make_demo("curved_2d", "minimum_jerk"), kit.make_demo("helix_3d", "bounded_speed")]
    pos, t, lengths = kit.pad_batch(demos)
    pos[1, 20, 2] = float("inf")
    t[0, 5] = t[0, 4]
    with pytest.raises(InvalidTrajectoryError) as by_kernel:
        fit_bspline(pos, t, lengths, backend="numba")
    with pytest.raises(InvalidTrajectoryError) as by_torch:
        fit_bspline(pos, t, lengths, backend="torch")
    assert str(by_kernel.value) == str(by_torch.value)
    assert [p.index for p in by_kernel.value.problems] == [0, 1]


def test_bspline_float32_kernel_is_within_float32_rounding_of_the_float64_reference(kit):
    demos = [kit.make_demo(p, tm) for p in ("curved_2d", "sharp_2d") for tm in kit.TIMINGS]
    pos, t, lengths = kit.pad_batch(demos)
    ref = fit_bspline(pos, t, lengths, backend="torch")
    k32 = fit_bspline(pos.float(), t.float(), lengths, backend="numba")
    assert k32.control_points.dtype == torch.float32
    assert kit.rel_change(k32.control_points, ref.control_points) < 1e-5


def test_bspline_kernel_chunks_and_threads_do_not_change_the_results():
    pos, t, lengths = _random_batch(np.random.default_rng(3), 600, 50, 3, spoil=True)
    one = fit_bspline(pos, t, lengths, backend="numba", on_error="skip")
    chunked = fit_bspline(pos, t, lengths, backend="numba", on_error="skip", chunk_size=250)
    torch.set_num_threads(2)  # the single_thread fixture restores the setting afterwards
    two = fit_bspline(pos, t, lengths, backend="numba", on_error="skip")
    for other in (chunked, two):
        for name in _fields(BSplineParams):
            a, b = getattr(one, name).nan_to_num(7.0), getattr(other, name).nan_to_num(7.0)
            assert torch.equal(a, b), name
        assert one.problems == other.problems


def test_bspline_backend_choice_and_its_limits(demo_2d):
    pos, t = demo_2d.batch()
    pos = pos.clone().requires_grad_(True)
    fit_bspline(pos, t).control_points.sum().backward()  # "auto" takes torch for gradients
    assert pos.grad is not None and bool(torch.isfinite(pos.grad).all())
    with pytest.raises(ConfigError, match="requires grad"):
        fit_bspline(pos, t, backend="numba")
    with pytest.raises(ConfigError, match="backend must be one of"):
        fit_bspline(pos.detach(), t, backend="cuda")


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    b=st.integers(1, 12),
    k_max=st.integers(3, 60),
    d=st.integers(1, 4),
    spoil=st.booleans(),
    timed=st.booleans(),
    scaling=st.sampled_from(["length", "goal", "none"]),
    dtype=st.sampled_from([torch.float64, torch.float32]),
)
# Paths that hold still (scaling="none" fits them): weights of rounding size only.
@example(2, 1, 4, 1, True, False, "none", torch.float64)
@example(8832, 1, 4, 1, True, False, "none", torch.float64)
def test_dmp_kernel_equals_the_torch_reference(seed, b, k_max, d, spoil, timed, scaling, dtype):
    """Random ragged batches (garbage padding, non-uniform times, some spoilt trajectories),
    float64 and float32 (both fits work in float64 inside): same values to rounding, same
    validity, same problem reports; the inputs are left as they were."""
    pos, t, lengths = _random_batch(np.random.default_rng(seed), b, k_max, d, spoil)
    pos = pos.to(dtype)
    before = pos.clone(), t.clone()
    cfg = DMPConfig(scaling=scaling, n_basis=7)
    t = t if timed else None
    kernel = fit_dmp(pos, t, lengths, cfg, dt=0.01, on_error="skip", backend="numba")
    ref = fit_dmp(pos, t, lengths, cfg, dt=0.01, on_error="skip", backend="torch")
    rtol = 1e-9 if dtype == torch.float64 else 1e-6  # the float32 results are rounded copies
    # The kernel adds a_z b_z y to the targets and takes a_z b_z g off in the projection (the
    # torch code forms g - y first): its weights round relative to a_z b_z |g| / amp, which
    # matters where the weights themselves are about 0 (a path that holds still).
    v = ref.valid
    scale = cfg.alpha_z * cfg.beta * ref.goal[v].abs().amax(-1) / ref.amplitude[v].abs().amin(-1)
    scales = {"weights": float(scale.max())} if bool(v.any()) else {}
    _assert_same(kernel, ref, _fields(DMPParams), rtol=rtol, scales=scales)
    assert torch.equal(pos.nan_to_num(7.0), before[0].nan_to_num(7.0))
    assert t is None or torch.equal(t, before[1])


def test_dmp_kernel_keeps_the_precision_of_absolute_timestamps(kit):
    """float64 clock times (an offset of 1e5 s) with float32 positions: both backends subtract
    the first timestamp in float64, before any cast."""
    demos = [kit.make_demo("curved_2d", "minimum_jerk"), kit.make_demo("helix_3d", "bounded_speed")]
    pos, t, lengths = kit.pad_batch(demos)
    t = t + 1e5
    kernel = fit_dmp(pos.float(), t, lengths, backend="numba")
    ref = fit_dmp(pos.float(), t, lengths, backend="torch")
    _assert_same(kernel, ref, _fields(DMPParams), rtol=1e-6)


def test_dmp_kernel_raises_the_same_error(kit):
    demos = [kit.make_demo("curved_2d", "minimum_jerk"), kit.make_demo("helix_3d", "bounded_speed")]
    pos, t, lengths = kit.pad_batch(demos)
    pos[1, 20, 2] = float("nan")
    t[0, 5] = t[0, 4]
    for scaling in ("length", "goal"):
        cfg = DMPConfig(scaling=scaling)
        with pytest.raises(InvalidTrajectoryError) as by_kernel:
            fit_dmp(pos, t, lengths, cfg, backend="numba")
        with pytest.raises(InvalidTrajectoryError) as by_torch:
            fit_dmp(pos, t, lengths, cfg, backend="torch")
        assert str(by_kernel.value) == str(by_torch.value)


def test_dmp_kernel_defers_rows_the_output_dtype_cannot_hold():
    """A float32 trajectory whose weights overflow float32 is fitted by the reference, which
    reports it (the kernel has no wording of its own)."""
    u = torch.linspace(0, 1, 40, dtype=torch.float64)
    pos = torch.stack([u, torch.sin(3 * u)], -1).unsqueeze(0).repeat(2, 1, 1)
    pos[0] *= 1e37  # representable in float32, its weights (about 576 y) are not
    pos, t = pos.float(), u.unsqueeze(0).repeat(2, 1)
    kernel = fit_dmp(pos, t, config=DMPConfig(scaling="none"), on_error="skip", backend="numba")
    ref = fit_dmp(pos, t, config=DMPConfig(scaling="none"), on_error="skip", backend="torch")
    assert ref.valid.tolist() == [False, True] and ref.problems[0].index == 0
    _assert_same(kernel, ref, _fields(DMPParams), rtol=1e-6)


def test_dmp_kernel_chunks_and_threads_do_not_change_the_results():
    pos, t, lengths = _random_batch(np.random.default_rng(4), 600, 50, 3, spoil=True)
    one = fit_dmp(pos, t, lengths, backend="numba", on_error="skip")
    chunked = fit_dmp(pos, t, lengths, backend="numba", on_error="skip", chunk_size=250)
    torch.set_num_threads(2)  # the single_thread fixture restores the setting afterwards
    two = fit_dmp(pos, t, lengths, backend="numba", on_error="skip")
    for other in (chunked, two):
        for name in _fields(DMPParams):
            a, b = getattr(one, name).nan_to_num(7.0), getattr(other, name).nan_to_num(7.0)
            assert torch.equal(a, b), name
        assert one.problems == other.problems


def test_dmp_backend_choice_and_its_limits(demo_2d):
    pos, t = demo_2d.batch()
    pos = pos.clone().requires_grad_(True)
    fit_dmp(pos, t).weights.sum().backward()  # "auto" takes torch for gradients
    assert pos.grad is not None and bool(torch.isfinite(pos.grad).all())
    with pytest.raises(ConfigError, match="requires grad"):
        fit_dmp(pos, t, backend="numba")
    with pytest.raises(ConfigError, match="backend must be one of"):
        fit_dmp(pos.detach(), t, backend="cuda")


def test_importing_the_primitives_loads_no_kernel_and_nothing_heavy():
    """numba (about 1 s to import) loads on the first fit that runs a kernel, not on import;
    the primitives and the skills never import scikit-learn, MLflow or Hydra."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    code = (
        "import sys; import aldmp_torch.primitives, aldmp_torch.skills\n"
        "heavy = ('numba', 'sklearn', 'mlflow', 'hydra', 'matplotlib')\n"
        "print(','.join(m for m in heavy if m in sys.modules))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=root,
        env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"},
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "", proc.stdout


def _uniform_batch(rng: np.random.Generator, lengths, d: int, dtype, spoil: bool):
    """Smooth random curves of the given lengths, padded with garbage; some spoilt."""
    k = int(max(lengths))
    pos = np.full((len(lengths), k, d), np.nan)
    for i, n in enumerate(lengths):
        u = np.linspace(0.0, 1.0, n)[:, None]
        freq, phase = rng.uniform(0.2, 2.0, (1, d)), rng.uniform(0, 2 * np.pi, (1, d))
        pos[i, :n] = rng.normal(size=(1, d)) * u + 0.3 * np.sin(np.pi * freq * u + phase)
        pos[i, :n] += rng.normal(scale=3.0, size=(1, d))  # an offset: the fit subtracts g
        if spoil and rng.integers(0, 4) == 0:
            kind, j = rng.integers(0, 4), int(rng.integers(0, n))
            if kind == 0:
                pos[i, j, 0] = np.nan
            elif kind == 1:
                pos[i, :n] = pos[i, 0]  # never moves
            elif kind == 2:
                pos[i, n - 1] = pos[i, 0]  # start == goal
            else:
                pos[i, j, -1] = np.inf
    return torch.tensor(pos, dtype=dtype)


def _no_fast_path(monkeypatch):
    from aldmp_torch.primitives import dmp

    monkeypatch.setattr(dmp, "UNIFORM_MIN_ROWS_PER_SAMPLE", float("inf"))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    sizes=st.lists(st.integers(4, 40), min_size=1, max_size=3),
    d=st.integers(1, 4),
    spoil=st.booleans(),
    clock=st.sampled_from(["dt", "linspace", "arange"]),
    scaling=st.sampled_from(["length", "goal", "none"]),
    dtype=st.sampled_from([torch.float64, torch.float32]),
)
def test_dmp_fast_path_of_uniform_samples_equals_the_torch_reference(
    seed, sizes, d, spoil, clock, scaling, dtype
):
    """Trajectories sampled uniformly in time (``dt``, or equally spaced float64 timestamps),
    ragged, enough of each length for the linear fast path (``dmp.uniform_operator``), some
    spoilt: the reference's values to rounding, validity and problem reports; the fast path is
    taken for every valid row."""
    from aldmp_torch.primitives._time_kernel import STATUS_UNIFORM
    from aldmp_torch.primitives.dmp import _dmp_kernel_targets, _fast_lengths

    rng = np.random.default_rng(seed)
    lengths = np.concatenate([np.full(n + int(rng.integers(0, 5)), n) for n in sizes])
    rng.shuffle(lengths)
    pos = _uniform_batch(rng, lengths, d, dtype, spoil)
    n_t = torch.tensor(lengths)
    k = pos.shape[1]
    t = None
    if clock == "linspace":  # garbage padding
        t = torch.full((len(lengths), k), -7.0, dtype=torch.float64)
        for i, n in enumerate(lengths):
            t[i, :n] = torch.linspace(0.0, 1.5, int(n), dtype=torch.float64)
    elif clock == "arange":
        t = (0.01 * torch.arange(k, dtype=torch.float64)).expand(len(lengths), k)
    cfg = DMPConfig(scaling=scaling, n_basis=7)
    with warnings.catch_warnings():  # scaling="goal" of random curves (its own test below)
        warnings.simplefilter("ignore", IllConditionedWarning)
        kernel = fit_dmp(pos, t, n_t, cfg, dt=0.01, on_error="skip", backend="numba")
        ref = fit_dmp(pos, t, n_t, cfg, dt=0.01, on_error="skip", backend="torch")
    v = ref.valid
    scale = cfg.alpha_z * cfg.beta * ref.goal[v].abs().amax(-1) / ref.amplitude[v].abs().amin(-1)
    scales = {"weights": float(scale.max())} if bool(v.any()) else {}
    rtol = 1e-9 if dtype == torch.float64 else 1e-6
    _assert_same(kernel, ref, _fields(DMPParams), rtol=rtol, scales=scales)
    fast = _fast_lengths(pos, n_t, cfg)
    status = _dmp_kernel_targets(pos, t, n_t, cfg, 0.01, fast)[4]
    assert ((status == STATUS_UNIFORM) | ~v).all()


@pytest.mark.parametrize("clock,rare", [(None, False), (None, True), ("arange", False)])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_dmp_fast_path_does_not_depend_on_its_blocks(dtype, clock, rare, monkeypatch):
    """The fast path runs block by block (``UNIFORM_BLOCK_BYTES`` on one thread when every
    length takes it and there are no timestamps, else ``TIMED_BLOCK_BYTES``): ragged lengths
    (``rare``: one with too few trajectories for the fast path), spoilt rows and blocks that
    cut through them give the results of one block for the whole batch, to the bit."""
    from aldmp_torch.primitives import dmp

    rng = np.random.default_rng(11)
    lengths = rng.choice([9, 40, 60, 61], size=900, p=[0.02, 0.5, 0.4, 0.08])
    if rare:
        lengths[rng.choice(900, size=5, replace=False)] = 59
    fast = dmp._fast_lengths(torch.zeros(900, 61, 3), torch.tensor(lengths), DMPConfig())
    assert bool(fast[torch.tensor(lengths)].all()) is not rare
    pos = _uniform_batch(rng, lengths, 3, dtype, True)
    t = None if clock is None else (0.01 * torch.arange(61.0)).expand(len(lengths), 61)
    cfg = DMPConfig(n_basis=9)
    for name in ("UNIFORM_BLOCK_BYTES", "TIMED_BLOCK_BYTES"):
        monkeypatch.setattr(dmp, name, 1 << 40)  # one block
    whole = fit_dmp(pos, t, torch.tensor(lengths), cfg, dt=0.01, on_error="skip")
    for name in ("UNIFORM_BLOCK_BYTES", "TIMED_BLOCK_BYTES"):
        monkeypatch.setattr(dmp, name, 1)  # blocks of 256 trajectories
    blocks = fit_dmp(pos, t, torch.tensor(lengths), cfg, dt=0.01, on_error="skip")
    assert 0 < int(whole.valid.sum()) < len(lengths)
    for name in _fields(DMPParams):  # to the bit (NaN rows: the invalid ones, in both)
        torch.testing.assert_close(
            getattr(blocks, name), getattr(whole, name), rtol=0, atol=0, equal_nan=True, msg=name
        )
    assert [p.index for p in blocks.problems] == [p.index for p in whole.problems]


@pytest.mark.parametrize("clock", ["offset", "jitter", "float32"])
def test_dmp_nearly_uniform_timestamps_take_the_spline_path(clock, monkeypatch):
    """Timestamps equally spaced only to more than float64 rounding of ``u`` (an offset of 100 s,
    a jitter of 1e-12, float32 steps of 0.01 s) are fitted as the spline path fits them, bit
    for bit; the same samples given by ``dt`` take the fast path, within rounding."""
    from aldmp_torch.primitives import dmp
    from aldmp_torch.primitives._time_kernel import STATUS_OK, STATUS_UNIFORM

    rng = np.random.default_rng(5)
    n, b = 30, 40
    pos = _uniform_batch(rng, [n] * b, 3, torch.float64, False)
    steps = torch.arange(n, dtype=torch.float64)
    t = {
        "offset": 100.0 + 0.01 * steps,
        "jitter": 0.01 * steps + 1e-12 * torch.tensor(rng.normal(size=n)),
        "float32": 0.01 * steps.float(),
    }[clock].expand(b, n)
    lengths = torch.full((b,), n)
    fast = dmp._fast_lengths(pos, lengths, DMPConfig())
    assert bool(fast[n])
    status = dmp._dmp_kernel_targets(pos, t.contiguous(), lengths, DMPConfig(), 1.0, fast)[4]
    assert bool((status == STATUS_OK).all())
    status = dmp._dmp_kernel_targets(pos, None, lengths, DMPConfig(), 0.01, fast)[4]
    assert bool((status == STATUS_UNIFORM).all())
    with_fast = fit_dmp(pos, t, backend="numba")
    with_dt = fit_dmp(pos, dt=0.01, backend="numba")
    _no_fast_path(monkeypatch)
    spline = fit_dmp(pos, t, backend="numba")
    for name in _fields(DMPParams):
        assert torch.equal(getattr(with_fast, name), getattr(spline, name)), name
    spline_dt = fit_dmp(pos, dt=0.01, backend="numba")
    assert not torch.equal(with_dt.weights, spline_dt.weights)  # another path: rounding apart
    _assert_same(with_dt, spline_dt, _fields(DMPParams), rtol=1e-9)


def test_dmp_uniform_operator_is_the_torch_reference_on_unit_impulses():
    """The fast path's matrix (built from the kernel's spline path) against the torch core
    (``dmp_core``) evaluated on the n unit impulses, float64, for several lengths and configs."""
    from aldmp_torch.primitives.dmp import dmp_core, dmp_path, dmp_projection, uniform_operator

    for n, cfg in [(4, DMPConfig()), (17, DMPConfig(n_basis=5, alpha_z=25.0)), (200, DMPConfig())]:
        base = dataclasses.replace(cfg, scaling="none")
        u, x, proj = dmp_projection(base)
        pos = torch.eye(n, dtype=torch.float64).unsqueeze(-1)
        t = torch.arange(n, dtype=torch.float64).expand(n, n)
        lengths = torch.full((n,), n)
        L, start, goal = dmp_path(pos, lengths)
        w, z0, _, _ = dmp_core(pos, t, lengths, L, start, goal, base, u, x, proj)
        ref = torch.cat([w[:, 0], z0], 1)
        op = uniform_operator(n, cfg)
        assert op.shape == (n, cfg.n_basis + 1) and op.dtype == torch.float64
        torch.testing.assert_close(op, ref, rtol=1e-10, atol=1e-10 * float(ref.abs().max()))
        assert uniform_operator(n, dataclasses.replace(cfg, scaling="goal")) is op  # cached


def test_dmp_fast_path_chunks_threads_and_cache_do_not_change_the_results():
    """The lengths of the fast path are chosen once per call (from how many trajectories share
    each length), so chunking, threads and a cold or warm operator cache give the same bits;
    a length with fewer trajectories than samples takes the spline path."""
    from aldmp_torch.primitives import dmp

    rng = np.random.default_rng(6)
    lengths = np.array([12] * 300 + [20] * 40 + [50] * 10)
    rng.shuffle(lengths)
    pos = _uniform_batch(rng, lengths, 3, torch.float32, True)
    n_t = torch.tensor(lengths)
    fast = dmp._fast_lengths(pos, n_t, DMPConfig())
    assert torch.nonzero(fast).flatten().tolist() == [12, 20]
    dmp._uniform_operator.cache_clear()
    one = fit_dmp(pos, None, n_t, backend="numba", on_error="skip")
    chunked = fit_dmp(pos, None, n_t, backend="numba", on_error="skip", chunk_size=64)
    torch.set_num_threads(2)  # the single_thread fixture restores the setting afterwards
    two = fit_dmp(pos, None, n_t, backend="numba", on_error="skip")
    for other in (chunked, two):
        for name in _fields(DMPParams):
            a, b = getattr(one, name).nan_to_num(7.0), getattr(other, name).nan_to_num(7.0)
            assert torch.equal(a, b), name
        assert one.problems == other.problems


def test_dmp_fast_path_warns_and_raises_as_the_torch_reference():
    """scaling="goal": the same ill-conditioning warning; a bad row: the same error."""
    rng = np.random.default_rng(7)
    pos = _uniform_batch(rng, [10] * 30, 2, torch.float64, False)
    pos[3, 9, 1] = pos[3, 0, 1] + 1e-5 * float((pos[3, :, 1] - pos[3, 0, 1]).abs().max())
    cfg = DMPConfig(scaling="goal")
    with pytest.warns(IllConditionedWarning) as by_kernel:
        fit_dmp(pos, config=cfg, backend="numba")
    with pytest.warns(IllConditionedWarning) as by_torch:
        fit_dmp(pos, config=cfg, backend="torch")
    assert [str(w.message) for w in by_kernel] == [str(w.message) for w in by_torch]
    pos[5, 4, 0] = float("nan")
    pos[8, 9] = pos[8, 0]
    with pytest.raises(InvalidTrajectoryError) as by_kernel:
        fit_dmp(pos, config=cfg, backend="numba")
    with pytest.raises(InvalidTrajectoryError) as by_torch:
        fit_dmp(pos, config=cfg, backend="torch")
    assert str(by_kernel.value) == str(by_torch.value)
