"""Arms from URDF, batched forward kinematics and trajectory IK (aldmp_torch.kinematics)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aldmp_torch.errors import (
    ConfigError,
    InvalidTrajectoryError,
    KinematicsError,
    UnreachableTargetError,
)
from aldmp_torch.kinematics import (
    ARM_NAMES,
    Arm,
    default_tolerance,
    ik_trajectory,
    intra_op_threads,
    load_arm,
    urdf_text,
)

DTYPES = [torch.float64, torch.float32]
# FK(IK(p)) = p within these tolerances (metres)
ROUND_TRIP_TOL = {torch.float64: 1e-6, torch.float32: 1e-4}
LINK = 0.3  # both arms: upper arm and forearm 0.30 m (pytorch-kinematics stores them in float32)


@pytest.fixture(autouse=True)
def _one_thread():
    with intra_op_threads(1):
        yield


def smooth_joint_paths(
    arm: Arm, n: int, k: int, seed: int, margin: float = 0.3, excursion: float = 0.8
) -> torch.Tensor:
    """Random smooth (minimum-jerk) joint trajectories inside the limits, shape (n, k, n_joints).

    Each joint starts anywhere ``margin`` inside its limits and moves by at most ``excursion``
    radians (redundant arms resolve their redundancy locally, so the IK is only asked to follow
    movements of the size of a reach, not arbitrary sweeps across the joint ranges).
    """
    rng = np.random.default_rng(seed)
    low = np.maximum(arm.lower.double().numpy(), -2.5) + margin
    high = np.minimum(arm.upper.double().numpy(), 2.5) - margin
    a = rng.uniform(low, high, size=(n, 1, arm.n_joints))
    b = np.clip(a + rng.uniform(-excursion, excursion, size=a.shape), low, high)
    u = np.linspace(0.0, 1.0, k)[None, :, None]
    s = u**3 * (10 - 15 * u + 6 * u**2)
    return torch.from_numpy(a + (b - a) * s)


# ------------------------------------------------------------------ arms and FK


@pytest.mark.parametrize("name", ARM_NAMES)
def test_packaged_arms_load(name):
    arm = load_arm(name)
    assert f'robot name="{name}"' in urdf_text(name)
    assert arm.n_joints == (2 if name == "planar_2dof" else 4)
    assert arm.reach == pytest.approx(2 * LINK, abs=1e-6)
    assert torch.all(arm.lower <= arm.home) and torch.all(arm.home <= arm.upper)
    assert arm.lower[-1] == 0.0  # the elbow bends one way
    assert "Arm(" in repr(arm)


def test_unknown_arm_and_bad_urdf():
    with pytest.raises(ConfigError, match="planar_2dof"):
        load_arm("nope")
    with pytest.raises(KinematicsError, match="hand"):
        Arm(urdf_text("planar_2dof"), "no_such_link")


@pytest.mark.parametrize("dtype", DTYPES)
def test_planar_fk_matches_the_two_link_formula(dtype):
    arm = load_arm("planar_2dof", dtype=dtype)
    q = torch.rand(3, 7, 2, dtype=torch.float64) * torch.tensor([2 * math.pi, 2.7]) - torch.tensor(
        [math.pi, 0.0]
    )
    p = arm.fk(q)
    assert p.shape == (3, 7, 3) and p.dtype == dtype
    q1, q2 = q[..., 0], q[..., 1]
    x = LINK * torch.cos(q1) + LINK * torch.cos(q1 + q2)
    y = LINK * torch.sin(q1) + LINK * torch.sin(q1 + q2)
    tol = 1e-6 if dtype == torch.float64 else 1e-5
    torch.testing.assert_close(p[..., 0].double(), x, atol=tol, rtol=0)
    torch.testing.assert_close(p[..., 1].double(), y, atol=tol, rtol=0)
    assert p[..., 2].abs().max() < tol


def test_arm_4dof_fk_poses():
    arm = load_arm("arm_4dof")
    q = torch.tensor(
        [
            [0.0, 0.0, 0.0, 0.0],  # hanging down
            [math.pi / 2, 0.0, 0.0, 0.0],  # flexed forward
            [0.0, math.pi / 2, 0.0, 0.0],  # abducted to the right
            [0.0, 0.0, 0.0, math.pi / 2],  # elbow bent forward
            [0.0, 0.0, math.pi / 2, math.pi / 2],  # upper arm rotated: forearm to -x
        ],
        dtype=torch.float64,
    )
    expected = torch.tensor(
        [
            [0.0, 0.0, -0.6],
            [0.0, 0.6, 0.0],
            [0.6, 0.0, 0.0],
            [0.0, 0.3, -0.3],
            [-0.3, 0.0, -0.3],
        ],
        dtype=torch.float64,
    )
    torch.testing.assert_close(arm.fk(q), expected, atol=1e-6, rtol=0)
    assert arm.fk_pose(q).shape == (5, 4, 4)


@pytest.mark.parametrize("name", ARM_NAMES)
def test_position_jacobian_matches_finite_differences(name):
    arm = load_arm(name)
    q = smooth_joint_paths(arm, 4, 2, seed=1)[:, 0]
    jac, pos = arm.position_jacobian(q)
    torch.testing.assert_close(pos, arm.fk(q))
    eps = 1e-6
    for j in range(arm.n_joints):
        dq = torch.zeros_like(q)
        dq[:, j] = eps
        fd = (arm.fk(q + dq) - arm.fk(q - dq)) / (2 * eps)
        torch.testing.assert_close(jac[:, :, j], fd, atol=1e-7, rtol=0)


def test_to_changes_dtype_and_inputs_are_converted():
    arm = load_arm("planar_2dof")
    assert arm.fk(np.zeros(2)).dtype == torch.float64
    assert arm.to(torch.float32) is arm
    assert arm.fk([0.0, 0.0]).dtype == torch.float32
    assert arm.home.dtype == torch.float32 and arm.lower.dtype == torch.float32
    with pytest.raises(KinematicsError, match=r"\(\.\.\., 2\)"):
        arm.fk(torch.zeros(3))


# ------------------------------------------------------------------ IK


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("name", ARM_NAMES)
def test_ik_round_trip_and_smoothness(name, dtype):
    arm = load_arm(name, dtype=dtype)
    q_true = smooth_joint_paths(arm, 16, 60, seed=2)
    targets = arm.fk(q_true)[..., : arm.task_dim]
    res = ik_trajectory(arm, targets, q_init=q_true[:, 0])
    assert res.q.shape == q_true.shape and res.q.dtype == dtype
    assert bool(res.valid.all()) and res.problems == []
    assert float(res.max_error.max()) <= res.tol == default_tolerance(dtype)
    reached = arm.fk(res.q)[..., : arm.task_dim]
    assert float((reached - targets).norm(dim=-1).max()) < ROUND_TRIP_TOL[dtype]
    assert bool(arm.within_limits(res.q).all())
    # smooth: the joint step between samples stays of the order of the true one (the
    # redundant arm may resolve its redundancy with somewhat larger joint motions)
    step = res.q.diff(dim=1).abs().amax(dim=(1, 2))
    true_step = q_true.diff(dim=1).abs().amax(dim=(1, 2)).to(dtype)
    factor = 1.5 if name == "planar_2dof" else 10.0
    assert bool((step <= factor * true_step + 1e-4).all())
    if name == "planar_2dof":  # one branch (elbow >= 0): the solution is unique
        tol = 1e-5 if dtype == torch.float64 else 2e-3
        torch.testing.assert_close(res.q.double(), q_true, atol=tol, rtol=0)


@settings(
    max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    r=st.floats(0.16, 0.58),
    # keep the shoulder (angle minus 0.26 ... 1.30 rad) away from its +-pi limits
    angle=st.floats(-1.4, 2.8),
    dr=st.floats(-0.02, 0.02),
    da=st.floats(-0.3, 0.3),
)
def test_planar_ik_reaches_any_point_of_the_workspace(r, angle, dr, da):
    """Property: FK(IK(p)) = p for straight segments inside the planar workspace."""
    arm = load_arm("planar_2dof")
    u = torch.linspace(0.0, 1.0, 25, dtype=torch.float64)
    rad = (r + dr * u).clamp(0.16, 0.58)
    ang = angle + da * u
    targets = torch.stack([rad * torch.cos(ang), rad * torch.sin(ang)], -1)[None]
    res = ik_trajectory(arm, targets)
    assert bool(res.valid.all())
    err = (arm.fk(res.q)[..., :2] - targets).norm(dim=-1)
    assert float(err.max()) < ROUND_TRIP_TOL[torch.float64]


def test_unreachable_target_names_trajectory_and_sample():
    arm = load_arm("planar_2dof")
    u = torch.linspace(0.0, 1.0, 30, dtype=torch.float64)[:, None]
    good = torch.tensor([0.1, 0.3]) + u * torch.tensor([0.1, 0.05])
    bad = torch.tensor([0.1, 0.3]) + u * torch.tensor([0.6, 0.0])  # leaves the 0.6 m reach
    targets = torch.stack([good, bad])
    with pytest.raises(UnreachableTargetError) as info:
        ik_trajectory(arm, targets, ids=["ok", "too_far"])
    msg = str(info.value)
    assert "'too_far'" in msg and "index 1" in msg and "beyond the reach" in msg
    assert "'ok'" not in msg
    (problem,) = info.value.problems
    first_bad = int(torch.nonzero(targets[1].norm(dim=-1) > arm.reach)[0])
    assert problem.index == 1 and problem.trajectory_id == "too_far"
    assert first_bad - 2 <= problem.sample <= first_bad

    res = ik_trajectory(arm, targets, ids=["ok", "too_far"], on_error="skip")
    assert res.valid.tolist() == [True, False]
    assert bool(torch.isnan(res.q[1]).all()) and not bool(torch.isnan(res.q[0]).any())
    assert [p.trajectory_id for p in res.problems] == ["too_far"]
    # the bad trajectory does not change the good one
    alone = ik_trajectory(arm, targets[:1])
    assert torch.equal(alone.q[0], res.q[0])
    assert bool(arm.within_limits(torch.nan_to_num(res.q)).all())


def test_targets_inside_the_inner_workspace_and_off_plane_are_unreachable():
    arm = load_arm("planar_2dof")
    # r = 0.05 m would need an elbow angle beyond its 2.7 rad limit
    near = torch.tensor([[[0.0, 0.3], [0.0, 0.05]]], dtype=torch.float64)
    with pytest.raises(UnreachableTargetError, match="joint limits"):
        ik_trajectory(arm, near)
    off = torch.tensor([[[0.0, 0.3, 0.0], [0.0, 0.3, 0.1]]], dtype=torch.float64)
    with pytest.raises(UnreachableTargetError, match="off the plane"):
        ik_trajectory(arm, off)
    on = ik_trajectory(arm, off[..., :2].clone())
    assert bool(on.valid.all())


def test_non_finite_targets_and_bad_shapes():
    arm = load_arm("arm_4dof")
    t = torch.tensor([[0.2, 0.1, -0.25], [0.2, 0.15, -0.25]], dtype=torch.float64)
    targets = torch.stack([t, t.clone()])
    targets[1, 1, 0] = float("nan")
    with pytest.raises(InvalidTrajectoryError, match="sample 1"):
        ik_trajectory(arm, targets)
    res = ik_trajectory(arm, targets, on_error="skip")
    assert res.valid.tolist() == [True, False] and res.problems[0].index == 1
    with pytest.raises(KinematicsError, match="3 coordinates"):
        ik_trajectory(arm, targets[..., :2])
    with pytest.raises(KinematicsError, match=r"\(B, K, 3\)"):
        ik_trajectory(arm, t)
    with pytest.raises(ConfigError):
        ik_trajectory(arm, targets, on_error="ignore")


@pytest.mark.parametrize("dtype", DTYPES)
def test_ragged_batch_ignores_padding(dtype):
    arm = load_arm("arm_4dof", dtype=dtype)
    q_true = smooth_joint_paths(arm, 3, 40, seed=4)
    targets = arm.fk(q_true).clone()
    lengths = torch.tensor([40, 25, 10])
    targets[1, 25:] = 5.0  # padding far outside the workspace is never looked at
    targets[2, 10:] = float("nan")
    res = ik_trajectory(arm, targets, q_init=q_true[:, 0], lengths=lengths)
    assert bool(res.valid.all())
    for b, n in enumerate(lengths.tolist()):
        assert torch.equal(res.q[b, n:], res.q[b, n - 1 : n].expand(40 - n, -1))
        assert bool((res.position_error[b, n:] == 0).all())
        err = (arm.fk(res.q[b, :n]) - targets[b, :n]).norm(dim=-1)
        assert float(err.max()) < ROUND_TRIP_TOL[dtype]


@pytest.mark.parametrize("name", ARM_NAMES)
def test_first_sample_found_from_home_even_behind_the_arm(name):
    """The first sample restarts from a grid when the solve from home runs into a limit."""
    arm = load_arm(name)
    point = [-0.2081, -0.4546] if name == "planar_2dof" else [-0.25, -0.3, -0.2]
    res = ik_trajectory(arm, torch.tensor([[point]], dtype=torch.float64))
    assert bool(res.valid.all()) and float(res.max_error.max()) <= res.tol
    assert bool(arm.within_limits(res.q).all())


def test_posture_step_keeps_the_hand_on_target_and_joints_nearer_the_middle():
    arm = load_arm("arm_4dof")
    q_true = smooth_joint_paths(arm, 8, 40, seed=5)
    targets = arm.fk(q_true)
    plain = ik_trajectory(arm, targets, q_init=q_true[:, 0])
    centred = ik_trajectory(arm, targets, q_init=q_true[:, 0], posture_gain=0.2)
    assert bool(centred.valid.all())
    err = (arm.fk(centred.q) - targets).norm(dim=-1)
    assert float(err.max()) < ROUND_TRIP_TOL[torch.float64]
    middle = 0.5 * (arm.lower + arm.upper)
    half = 0.5 * (arm.upper - arm.lower)

    def spread(q):
        return float((((q - middle) / half) ** 2).sum(-1).mean())

    assert spread(centred.q) < spread(plain.q)
    assert bool(arm.within_limits(centred.q).all())
