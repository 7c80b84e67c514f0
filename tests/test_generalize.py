"""Tests of the generalization of AL-DMPs / DMPs and the leave-one-out protocol (Sec. 5)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from aldmp_torch.errors import ConfigError, InvalidTrajectoryError
from aldmp_torch.primitives import ALDMPConfig, DMPConfig, fit_aldmp, fit_dmp
from aldmp_torch.skills.generalize import (
    arc_length_mse,
    generalization_weights,
    generalize_aldmp,
    generalize_dmp,
    internal_queries,
    leave_one_out,
    principal_subspace,
    reproduce_aldmp,
    reproduce_dmp,
    resample_arc_length,
)
from aldmp_torch.skills.lwr import QueryOutsideSupportError

DTYPES = [torch.float32, torch.float64]
CFG_A = ALDMPConfig(n_basis=15, n_speed_basis=10)
CFG_D = DMPConfig(n_basis=15)


def _minimum_jerk(u: np.ndarray) -> np.ndarray:
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def _via_point_family(queries: np.ndarray, k: int = 120, retime: bool = True, seed: int = 0):
    """Planar reaches from the origin through the via point (0, 1) to (q_x, 2 + q_y).

    The path is a quadratic Bezier curve with its middle control point placed so that the curve
    passes through the via point at its parameter midpoint; each demonstration is traversed with
    its own nonlinear re-timing (a different exponential warp of the minimum-jerk profile), so
    the via point is reached at different times.
    """
    rng = np.random.default_rng(seed)
    u = np.linspace(0.0, 1.0, k)
    out = []
    for q in queries:
        goal = np.array([q[0], 2.0 + q[1]])
        ctrl = 2 * np.array([0.0, 1.0]) - 0.5 * goal
        a = rng.uniform(-4.0, 4.0) if retime else 1e-9
        warp = np.expm1(a * _minimum_jerk(u)) / np.expm1(a)
        p = warp[:, None]
        out.append(2 * p * (1 - p) * ctrl + p**2 * goal)
    return torch.tensor(np.stack(out))


# --- arc-length resampling and eq. 46 --------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES)
def test_resample_arc_length_uniform_on_unevenly_sampled_line(dtype):
    t = torch.linspace(0, 1, 50, dtype=torch.float64) ** 3  # dense at the start
    line = torch.stack([2 * t, -t], dim=-1)[None].to(dtype)
    out = resample_arc_length(line, n_samples=11)
    assert out.shape == (1, 11, 2) and out.dtype == dtype
    expect = torch.stack([torch.linspace(0, 2, 11), torch.linspace(0, -1, 11)], -1).to(dtype)
    torch.testing.assert_close(out[0], expect, rtol=1e-5, atol=1e-5)


def test_resample_ignores_pauses_and_padding():
    path = torch.tensor([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [2.0, 0.0], [9.0, 9.0]])
    out = resample_arc_length(path[None].double(), torch.tensor([5]), n_samples=5)
    torch.testing.assert_close(out[0, :, 0], torch.tensor([0.0, 0.5, 1.0, 1.5, 2.0]).double())
    still = torch.zeros(1, 4, 2, dtype=torch.float64)
    assert torch.all(resample_arc_length(still, n_samples=3) == 0)
    with pytest.raises(ConfigError):
        resample_arc_length(still, n_samples=1)


def test_arc_length_mse_ignores_timing_and_measures_offsets():
    u = torch.linspace(0, 1, 80, dtype=torch.float64)
    slow = torch.stack([torch.cos(u * 3), torch.sin(u * 3)], -1)
    fast = torch.stack([torch.cos(u**2 * 3), torch.sin(u**2 * 3)], -1)
    mse = arc_length_mse(slow[None], fast[None], n_samples=400)
    assert float(mse[0]) < 1e-5
    shifted = slow + torch.tensor([0.3, -0.4], dtype=torch.float64)
    assert float(arc_length_mse(shifted[None], slow[None])[0]) == pytest.approx(0.25)


# --- generalization --------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES)
def test_generalization_at_own_query_with_small_bandwidth_reproduces_the_fit(dtype):
    q = np.random.default_rng(1).uniform(-1, 1, size=(12, 2))
    pos = _via_point_family(q).to(dtype)
    a = fit_aldmp(pos, config=CFG_A, dt=0.01)
    d = fit_dmp(pos, config=CFG_D, dt=0.01)
    for method in ("constant", "linear"):
        ga = generalize_aldmp(a, q, q[:4], bandwidth=1e-6, method=method)
        gd = generalize_dmp(d, q, q[:4], bandwidth=1e-6, method=method)
        assert ga.weights.dtype == dtype and ga.batch_size == 4 and bool(ga.valid.all())
        ref = a.subset(range(4))
        for name in ("weights", "speed_weights", "length", "goal", "start", "z0", "amplitude"):
            torch.testing.assert_close(getattr(ga, name), getattr(ref, name))
        refd = d.subset(range(4))
        for name in ("weights", "tau", "goal", "start", "z0", "amplitude"):
            torch.testing.assert_close(getattr(gd, name), getattr(refd, name))
    # and so the generalized movement is the demonstration (up to the fit/integration error)
    roll = reproduce_aldmp(ga, steps=500)
    mse = arc_length_mse(roll.positions, pos[:4], roll.lengths)
    assert float(mse.max()) < 1e-3


def test_goal_and_length_are_kernel_weighted_averages():
    q = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    pos = _via_point_family(q)
    a = fit_aldmp(pos, config=CFG_A, dt=0.01)
    w, _ = generalization_weights(a, q, [[0.4, 0.3]], bandwidth=5.0)
    g = generalize_aldmp(a, q, [[0.4, 0.3]], weights=w)
    wn = w / w.sum()
    torch.testing.assert_close(g.goal, wn @ a.goal)
    torch.testing.assert_close(g.length, wn @ a.length)
    # initial tangent y'(0) = z0 / L regressed, times the generalized length
    torch.testing.assert_close(g.z0, g.length[:, None] * (wn @ (a.z0 / a.length[:, None])))


def test_local_linear_recovers_goals_linear_in_the_query():
    q = np.random.default_rng(2).uniform(-1, 1, size=(30, 2))
    pos = _via_point_family(q)
    a = fit_aldmp(pos, config=CFG_A, dt=0.01)
    new = np.array([[0.1, -0.2], [0.3, 0.4]])
    g = generalize_aldmp(a, q, new, method="linear")
    expect = torch.tensor(np.stack([new[:, 0], 2 + new[:, 1]], 1))
    # the fitted goals end the moving part (still samples at the end are pauses), within 2e-5
    assert float((a.goal - pos[:, -1]).abs().max()) < 2e-5
    assert float((g.goal - expect).abs().max()) < 2e-5
    gc = generalize_aldmp(a, q, new, method="constant")
    assert float((gc.goal - expect).abs().max()) > 1e-2  # the local average is biased here


def test_invalid_examples_are_ignored_and_nan_never_appears():
    q = np.random.default_rng(3).uniform(-1, 1, size=(10, 2))
    pos = _via_point_family(q)
    pos[2, 5] = float("nan")
    with pytest.raises(InvalidTrajectoryError):
        fit_aldmp(pos, config=CFG_A, dt=0.01)
    a = fit_aldmp(pos, config=CFG_A, dt=0.01, on_error="skip")
    assert not bool(a.valid[2])
    g = generalize_aldmp(a, q, q[2], bandwidth=1e-6, on_empty="widen")
    for name in ("weights", "speed_weights", "length", "goal", "z0"):
        assert torch.isfinite(getattr(g, name)).all()
    with pytest.raises(QueryOutsideSupportError):
        generalize_aldmp(a, q, q[2], bandwidth=1e-6)
    w, _ = generalization_weights(a, q, q[2], bandwidth="auto")
    assert float(w[0, 2]) == 0.0


def test_bad_arguments_are_config_errors():
    q = np.random.default_rng(4).uniform(-1, 1, size=(6, 2))
    a = fit_aldmp(_via_point_family(q), config=CFG_A, dt=0.01)
    with pytest.raises(ConfigError):
        generalize_aldmp(a, q[:5], q[0])
    with pytest.raises(ConfigError):
        generalize_aldmp(a, q, q[0], method="cubic")
    with pytest.raises(ConfigError):
        generalize_aldmp(a, q, q[0], weights=torch.zeros(1, 6, dtype=torch.float64))
    with pytest.raises(ConfigError):
        reproduce_aldmp(a, steps=1)


def test_aldmp_generalization_is_timing_invariant_and_dmp_is_not():
    # Same path for every query, only the timing differs: AL-DMP weights are identical, so any
    # generalization reproduces the path; the DMP averages misaligned forcing terms.
    q = np.random.default_rng(5).uniform(-1, 1, size=(20, 2))
    same_goal = np.tile([1.5, -1.0], (len(q), 1))  # a curved path through the via point
    pos = _via_point_family(same_goal, retime=True, seed=6)
    a = fit_aldmp(pos, config=CFG_A, dt=0.01)
    d = fit_dmp(pos, config=CFG_D, dt=0.01)
    new = np.array([[0.0, 0.0], [0.2, -0.1]])
    ra = reproduce_aldmp(generalize_aldmp(a, q, new), steps=600)
    rd = reproduce_dmp(generalize_dmp(d, q, new), steps=600)
    ref = pos[:1].expand(2, -1, -1)
    mse_a = arc_length_mse(ra.positions, ref, ra.lengths)
    mse_d = arc_length_mse(rd.positions, ref, rd.lengths)
    assert float(mse_a.max()) < 1e-4
    assert float(mse_d.min()) > 10 * float(mse_a.max())


# --- internal queries and leave-one-out ------------------------------------------------------


def test_internal_queries_on_a_grid_are_its_strict_interior():
    a = np.linspace(0, 1, 5)
    grid = np.stack(np.meshgrid(a, a, indexing="ij"), -1).reshape(-1, 2)
    inside = internal_queries(grid)
    expect = (grid > 0).all(1) & (grid < 1).all(1)
    np.testing.assert_array_equal(inside, expect)
    valid = np.ones(len(grid), dtype=bool)
    valid[12] = False  # the centre: never internal itself
    assert not internal_queries(grid, valid)[12]


def test_internal_queries_in_a_thin_3d_slab_use_the_plane():
    rng = np.random.default_rng(7)
    a = np.linspace(0, 1, 5)
    grid = np.stack(np.meshgrid(a, a, indexing="ij"), -1).reshape(-1, 2)
    slab = np.concatenate([grid, 0.01 * rng.normal(size=(len(grid), 1))], 1)
    inside = internal_queries(slab)
    coords, _, basis = principal_subspace(slab)
    assert coords.shape == (25, 2) and basis.shape == (2, 3)
    np.testing.assert_array_equal(inside, internal_queries(coords))
    interior = (grid > 0).all(1) & (grid < 1).all(1)
    corner = (grid % 1 == 0).all(1)
    assert inside[interior].all() and not inside[corner].any()
    # in full 3-D the noise across the plane would decide (almost nothing is internal)
    assert internal_queries(slab, rank_tol=0.0).sum() < interior.sum()
    line = np.stack([np.linspace(0, 1, 6), np.zeros(6)], 1)
    np.testing.assert_array_equal(internal_queries(line), [0, 1, 1, 1, 1, 0])


@pytest.mark.parametrize("dtype", DTYPES)
def test_leave_one_out_on_via_point_family(dtype):
    q = np.random.default_rng(8).uniform(-1, 1, size=(40, 2))
    pos = _via_point_family(q, seed=9).to(dtype)
    res = leave_one_out(
        pos,
        q,
        aldmp_config=CFG_A,
        dmp_config=CFG_D,
        dt=0.01,
        steps=400,
        chunk_size=7,
        progress=False,
    )
    n_int = int(internal_queries(q).sum())
    assert len(res) == n_int and res.internal.sum() == n_int
    assert res.mse_aldmp.shape == (n_int,) and np.all(np.isfinite(res.mse_aldmp))
    assert res.paths_true.shape == (n_int, 200, 2) and res.paths_aldmp.dtype == dtype
    assert torch.all(res.weights[torch.arange(n_int), torch.as_tensor(res.index)] == 0)
    # the retimed demonstrations mislead the DMP average, not the AL-DMP one
    assert np.median(res.mse_aldmp) < np.median(res.mse_dmp)
    assert np.percentile(res.mse_aldmp, 90) < np.percentile(res.mse_dmp, 90)


def test_leave_one_out_skips_and_reports_bad_demonstrations():
    q = np.random.default_rng(10).uniform(-1, 1, size=(15, 2))
    pos = _via_point_family(q)
    pos[3, 10:] = float("nan")
    with pytest.raises(InvalidTrajectoryError):
        leave_one_out(pos, q, dt=0.01, progress=False)
    ids = [f"demo{i}" for i in range(15)]
    res = leave_one_out(
        pos,
        q,
        aldmp_config=CFG_A,
        dmp_config=CFG_D,
        dt=0.01,
        steps=200,
        on_error="skip",
        ids=ids,
        progress=False,
    )
    assert 3 not in res.index.tolist()
    assert [p.trajectory_id for p in res.problems] == ["demo3"]
    assert np.all(np.isfinite(res.mse_dmp))
    assert torch.all(res.weights[:, 3] == 0)


def test_per_example_grams_give_eq42_and_equal_grams_the_average():
    from aldmp_torch.primitives import normalized_basis

    q = np.random.default_rng(11).uniform(-1, 1, size=(10, 2))
    a = fit_aldmp(_via_point_family(q), config=CFG_A, dt=0.01)
    x = torch.exp(-2.0 * torch.linspace(0, 1, 50, dtype=torch.float64))
    design = normalized_basis(x, CFG_A.n_basis, CFG_A.alpha_x)
    shared = (design.T @ design).expand(10, -1, -1)
    plain = generalize_aldmp(a, q, q[:3])
    same = generalize_aldmp(a, q, q[:3], grams={"weights": shared})
    torch.testing.assert_close(same.weights, plain.weights, rtol=1e-5, atol=1e-5)
    # different designs per example: the Gram-weighted solution differs from the plain average
    scale = torch.linspace(0.2, 3.0, 10, dtype=torch.float64)
    skewed = shared * scale[:, None, None] * torch.linspace(0.5, 2, CFG_A.n_basis).double()
    other = generalize_aldmp(a, q, q[:3], grams={"weights": skewed})
    assert (other.weights - plain.weights).abs().max() > 1e-6
    with pytest.raises(ConfigError):
        generalize_aldmp(a, q, q[:3], method="linear", grams={"weights": shared})


def test_speed_clip_changes_timing_not_path():
    # A generalized speed profile may spike or go negative; the clip keeps Algorithm 1 accurate
    # and finite without changing the path (eqs. 37-39).
    import dataclasses

    q = np.random.default_rng(12).uniform(-1, 1, size=(3, 2))
    pos = _via_point_family(q)
    a = fit_aldmp(pos, config=CFG_A, dt=0.01)
    m = CFG_A.n_speed_basis
    wild = torch.zeros(3, m, dtype=torch.float64)
    wild[:, m // 3] = 5e3  # a spike of thousands of times the mean speed mid-way
    wild[:, -1] = -50.0  # and a negative stretch near the end
    spiky = dataclasses.replace(a, speed_weights=wild)
    ref = reproduce_aldmp(a, steps=500)
    out = reproduce_aldmp(spiky, steps=500)
    assert torch.isfinite(out.positions).all()
    assert int(out.lengths.max()) <= int(np.ceil(1.1 * 500 / 0.05)) + 11
    mse = arc_length_mse(out.positions, ref.positions, out.lengths, ref.lengths)
    assert float(mse.max()) < 1e-5
    with pytest.raises(ConfigError):
        reproduce_aldmp(a, max_speed=0.5)
    with pytest.raises(ConfigError):
        reproduce_aldmp(a, min_speed=0.0)
