"""The paper's simulated data sets (aldmp_torch.datasets.simulated)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from aldmp_torch.datasets import simulated as S
from aldmp_torch.datasets.trajectory_set import TrajectorySet
from aldmp_torch.errors import ConfigError
from aldmp_torch.kinematics import intra_op_threads, load_arm

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "dataset"


@pytest.fixture(autouse=True)
def _one_thread():
    with intra_op_threads(1):
        yield


@pytest.fixture(scope="module")
def recognition():
    with intra_op_threads(1):
        start = time.perf_counter()
        ts = S.make_recognition_set()
        elapsed = time.perf_counter() - start
    return ts, elapsed


@pytest.fixture(scope="module")
def skill():
    with intra_op_threads(1):
        return S.make_skill_set()


def arc_point(path: np.ndarray, times: np.ndarray, fraction: float) -> tuple[np.ndarray, float]:
    """Point and time at ``fraction`` of the chord arc length of a sampled path."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    target = fraction * s[-1]
    k = int(np.searchsorted(s, target))
    w = (target - s[k - 1]) / (s[k] - s[k - 1])
    return path[k - 1] + w * (path[k] - path[k - 1]), times[k - 1] + w * (times[k] - times[k - 1])


# ------------------------------------------------------------------ paths and timing


def test_minimum_jerk_profile():
    u = np.linspace(0, 1, 101)
    s = S.minimum_jerk(u)
    assert s[0] == 0.0 and s[-1] == 1.0 and s[50] == pytest.approx(0.5)
    assert np.all(np.diff(s) > 0)
    v = np.gradient(s, u)
    assert v[0] == pytest.approx(0, abs=1e-3) and v.max() == pytest.approx(1.875, abs=1e-3)


@pytest.mark.parametrize("bulge", [-0.2, 0.0, 0.1])
def test_circular_arc_is_parameterised_by_arc_length(bulge):
    start = np.array([[0.0, 0.3], [0.1, 0.2]])
    end = np.array([[0.2, 0.25], [0.3, 0.4]])
    frac = np.linspace(0, 1, 2001)[None].repeat(2, 0)
    pts, length = S.circular_arc_path(start, end, bulge, frac)
    np.testing.assert_allclose(pts[:, 0], start, atol=1e-15)
    np.testing.assert_allclose(pts[:, -1], end, atol=1e-15)
    steps = np.linalg.norm(np.diff(pts, axis=1), axis=2)
    np.testing.assert_allclose(steps.sum(1), length, rtol=1e-6)
    np.testing.assert_allclose(steps, np.broadcast_to(steps[:, :1], steps.shape), rtol=1e-6)
    chord = np.linalg.norm(end - start, axis=1)
    mid = 0.5 * (start + end)
    sagitta = np.linalg.norm(pts[:, 1000] - mid, axis=1)
    np.testing.assert_allclose(sagitta, abs(bulge) * chord, atol=1e-12)


def test_clothoid_passes_the_via_point_at_half_the_arc_length():
    start, via, goal = np.array([0.2, 0.1]), np.array([0.1, 0.22]), np.array([0.16, 0.37])
    length, coef = S.clothoid_via_path(start, via, goal)
    frac = np.linspace(0, 1, 4001)
    pts = start + S._heading_integral(coef, length, frac)
    np.testing.assert_allclose(pts[2000], via, atol=1e-12)
    np.testing.assert_allclose(pts[-1], goal, atol=1e-12)
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert steps.sum() == pytest.approx(length, rel=1e-6)
    assert steps[:2000].sum() == pytest.approx(steps[2000:].sum(), rel=1e-6)
    with pytest.raises(ConfigError, match="via point"):
        S.clothoid_via_path(start, via, via + 100 * (via - start))


# ------------------------------------------------------------------ recognition set (Sec. 6.1)


def test_recognition_set_counts_and_layout(recognition):
    ts, elapsed = recognition
    assert isinstance(ts, TrajectorySet) and ts.name == "sim_recognition"
    assert len(ts) == 805 and ts.dim == 2
    assert ts.coord_names == ["shoulder", "elbow"]
    counts = np.bincount(ts.labels)
    assert counts.tolist() == [161] * 5
    assert len(set(ts.ids.tolist())) == 805 and ts.ids[0] == "c0-000"
    assert elapsed < 30.0  # a few seconds on an idle machine
    assert set(ts.lengths.tolist()) == {101}
    np.testing.assert_allclose(ts.timestamps[0], np.arange(101) * 0.01, atol=1e-12)
    assert ts.metadata["ik_max_error"] < 1e-8
    assert ts.validate() == []


def test_recognition_reach_distances_and_final_y(recognition):
    ts, _ = recognition
    paths = S.cartesian_paths(ts)
    start = np.asarray(ts.metadata["start"])
    dx = np.asarray(ts.metadata["x_distances"])
    assert np.unique(dx).size == 5
    finals = np.stack([p[-1, :2] for p in paths])
    starts = np.stack([p[0, :2] for p in paths])
    np.testing.assert_allclose(starts, np.broadcast_to(start, starts.shape), atol=1e-8)
    np.testing.assert_allclose(finals[:, 0] - start[0], dx[ts.labels], atol=1e-8)
    assert max(abs(p[:, 2]).max() for p in paths) < 1e-12  # planar
    lo, hi = ts.metadata["y_range"]
    width = hi - lo
    for c in range(5):
        dy = finals[ts.labels == c, 1] - start[1]
        assert lo - 1e-8 <= dy.min() and dy.max() <= hi + 1e-8
        assert dy.min() < lo + 0.1 * width and dy.max() > hi - 0.1 * width
        assert np.std(dy) == pytest.approx(width / np.sqrt(12), rel=0.2)  # uniform
    goals = ts.metadata["goals"]
    np.testing.assert_allclose(finals[7], goals[ts.ids[7]], atol=1e-8)


def test_recognition_joint_trajectories_are_smooth_and_human_timed(recognition):
    ts, _ = recognition
    arm = load_arm("planar_2dof")
    first = np.stack([p[0] for p in ts.positions])
    np.testing.assert_array_equal(first, np.broadcast_to(first[0], first.shape))
    steps = np.stack([np.abs(np.diff(p, axis=0)).max(axis=1) for p in ts.positions])
    assert steps.max() < 0.03  # rad per 10 ms
    accel = np.stack([np.abs(np.diff(p, 2, axis=0)).max() for p in ts.positions])
    assert accel.max() < 2e-3
    assert bool(arm.within_limits(np.concatenate(ts.positions)).all())
    # minimum jerk: at rest at both ends, fastest in the middle
    for p in S.cartesian_paths(ts.subset(np.arange(0, 805, 50))):
        speed = np.linalg.norm(np.diff(p, axis=0), axis=1)
        assert speed[0] < 1e-3 * speed.max() and speed[-1] < 1e-3 * speed.max()
        assert 40 <= int(np.argmax(speed)) <= 60


def test_recognition_set_is_reproducible_by_seed():
    a = S.make_recognition_set(n_per_class=6, seed=3)
    b = S.make_recognition_set(n_per_class=6, seed=3)
    c = S.make_recognition_set(n_per_class=6, seed=4)
    assert a.equals(b) and a.fingerprint() == b.fingerprint()
    assert a.fingerprint() != c.fingerprint()


def test_recognition_options():
    ts = S.make_recognition_set(
        n_per_class=4, n_classes=3, duration=(0.8, 1.2), x_distances=[0.05, 0.1, 0.2]
    )
    assert len(ts) == 12 and np.bincount(ts.labels).tolist() == [4, 4, 4]
    durations = np.array([t[-1] for t in ts.timestamps])
    assert durations.min() >= 0.8 - 0.005 and durations.max() <= 1.2 + 0.005
    assert np.unique(durations).size > 1
    cart = S.make_recognition_set(
        n_per_class=4,
        n_classes=3,
        x_distances=[0.05, 0.1, 0.2],
        duration=(0.8, 1.2),
        space="cartesian",
    )
    assert cart.coord_names == ["x", "y"]
    for p, c in zip(S.cartesian_paths(ts), cart.positions, strict=True):
        np.testing.assert_allclose(p[:, :2], c, atol=1e-8)
    with pytest.raises(ConfigError, match="distinct"):
        S.make_recognition_set(n_per_class=2, x_distances=[0.1] * 5)
    with pytest.raises(ConfigError, match="space"):
        S.make_recognition_set(n_per_class=2, space="polar")


# ------------------------------------------------------------------ skill set (Sec. 5.1)


def test_skill_set_layout(skill):
    ts = skill
    assert len(ts) == 100 and ts.dim == 4 and ts.name == "sim_skill"
    assert ts.queries.shape == (100, 2) and ts.labels is None
    assert ts.metadata["warps"][-1]["kind"] == "random"
    assert ts.metadata["ik_max_error"] < 1e-8
    assert ts.validate() == []
    # the goals spread over a 2-D region
    spread = ts.queries.max(0) - ts.queries.min(0)
    assert spread.min() > 0.03
    assert abs(np.corrcoef(ts.queries.T)[0, 1]) < 0.9


def test_skill_set_passes_the_via_point_at_half_arc_length(skill):
    ts = skill
    via = np.asarray(ts.metadata["via"])
    table_z = ts.metadata["plane_z"]
    times = []
    for p, t, q in zip(S.cartesian_paths(ts), ts.timestamps, ts.queries, strict=True):
        # on the table (up to the cubic interpolation of the warp in joint space)
        np.testing.assert_allclose(p[:, 2], table_z, atol=1e-6)
        np.testing.assert_allclose(p[-1, :2], q, atol=1e-8)  # the query is the goal
        np.testing.assert_allclose(p[0, :2], ts.metadata["start"], atol=1e-8)
        point, t_via = arc_point(p[:, :2], t, 0.5)
        assert np.linalg.norm(point - via) < 1e-3
        times.append(t_via)
    # the random warps make them pass the via point at different times
    assert np.std(times) > 0.05
    assert max(times) - min(times) > 0.2


def test_skill_joint_trajectories_are_smooth(skill):
    arm = load_arm("arm_4dof")
    assert bool(arm.within_limits(np.concatenate(skill.positions)).all())
    first = np.stack([p[0] for p in skill.positions])
    np.testing.assert_array_equal(first, np.broadcast_to(first[0], first.shape))
    unwarped = S.make_skill_set(n=20, warp_strength=0.0)
    steps = max(np.abs(np.diff(p, axis=0)).max() for p in unwarped.positions)
    accel = max(np.abs(np.diff(p, 2, axis=0)).max() for p in unwarped.positions)
    assert steps < 0.05 and accel < 5e-3
    # unwarped: minimum jerk along the path, so the via point is passed at T / 2
    for p, t in zip(S.cartesian_paths(unwarped), unwarped.timestamps, strict=True):
        _, t_via = arc_point(p[:, :2], t, 0.5)
        assert t_via == pytest.approx(0.5, abs=2e-3)


def test_skill_set_is_reproducible_by_seed():
    a = S.make_skill_set(n=8, seed=5)
    b = S.make_skill_set(n=8, seed=5)
    c = S.make_skill_set(n=8, seed=6)
    assert a.equals(b) and a.fingerprint() == b.fingerprint()
    assert a.fingerprint() != c.fingerprint()


def test_skill_set_in_cartesian_space_matches_the_joint_one():
    joint = S.make_skill_set(n=6, seed=2)
    cart = S.make_skill_set(n=6, seed=2, space="cartesian")
    assert cart.coord_names == ["x", "y"]
    np.testing.assert_array_equal(cart.queries, joint.queries)
    for p, c, tj, tc in zip(
        S.cartesian_paths(joint), cart.positions, joint.timestamps, cart.timestamps, strict=True
    ):
        np.testing.assert_array_equal(tj, tc)  # the same warp
        np.testing.assert_allclose(p[:, :2], c, atol=1e-5)  # interpolated in other spaces


# ------------------------------------------------------------------ configs


@pytest.mark.parametrize(
    "name, override",
    [("sim_recognition", {"n_per_class": 3}), ("sim_skill", {"n": 4})],
)
def test_dataset_configs_instantiate(name, override):
    from hydra.utils import instantiate

    cfg = OmegaConf.load(CONFIGS / f"{name}.yaml")
    assert cfg.name == name
    ts = instantiate(cfg.loader, **override)
    assert isinstance(ts, TrajectorySet) and ts.name == name
    assert len(ts) == (15 if name == "sim_recognition" else 4)
