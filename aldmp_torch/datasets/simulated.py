"""The paper's simulated data sets: reaching movements in joint space of simulated arms.

Both sets are generated in Cartesian space, timed like human reaching and converted to joint
space by the batched inverse kinematics of :mod:`aldmp_torch.kinematics` (warm-started along
every trajectory, so the joint trajectories are smooth). A seed fixes every random choice:
the same arguments give the same set bit for bit. Nothing is cached on disk.

Recognition set (Sec. 6.1, Fig. 8) -- :func:`make_recognition_set`
    ``n_classes * n_per_class`` (5 x 161 = 805) planar reaches of the 2-DOF arm
    (``"planar_2dof"``: shoulder at the origin, upper arm and forearm 0.30 m). Choices the paper
    leaves open, and ours:

    - start: one point, ``start = (0.0, 0.30)`` m (straight in front of the shoulder);
    - class ``c``: reach distance in x, ``x_distances`` (default 5 values evenly spaced in
      0.05 ... 0.25 m); final ``x = start_x + x_distances[c]``;
    - final y: ``start_y + U(y_range)``, ``y_range = (-0.10, 0.10)`` m, drawn independently for
      every trajectory;
    - path: a circular arc from start to goal whose sagitta is ``bulge`` (0.1) times the
      chord, bending to the left of the direction of motion (real hand paths are gently
      curved; ``bulge = 0`` gives straight lines);
    - timing: minimum jerk along the arc length, ``s(t) = L (10 u^3 - 15 u^4 + 6 u^5)``,
      ``u = t / T`` (bell-shaped speed, zero speed and acceleration at both ends), duration
      ``T = 1 s`` (or uniform in a range; rounded to whole time steps), sampled at 100 Hz.
      With ``T`` in seconds, the paper's warp (:func:`aldmp_torch.datasets.warps.paper_warp`)
      shortens a reach to about 0.52 s;
    - positions: the 2 joint angles (radians), ``coord_names = ["shoulder", "elbow"]``;
      labels: class index ``0 ... n_classes - 1`` (names in ``metadata["class_names"]``);
      ids ``"c<class>-<index>"``.

Skill-learning set (Sec. 5.1, Figs. 3-4) -- :func:`make_skill_set`
    ``n`` (100) reaches on a table plane ``z = table_z`` (-0.25 m, below the shoulder) of the
    4-DOF arm (``"arm_4dof"``, shoulder at the origin, x right, y forward), from one start
    through one via point reached at half the arc length, ``s = L/2``, to goals spread over a
    2-D region. Choices:

    - start ``(0.20, 0.10)`` m, via point ``(0.10, 0.22)`` m;
    - goals: uniform over an annular sector around the via point: distance to the via point
      ``U(distance_range) * |via - start|`` (0.9 ... 1.1) and direction turned by
      ``U(turn_range)`` degrees (-75 ... -45, i.e. to the right) from the direction
      start -> via. Equal arc lengths before and after the via point force the half with the
      shorter chord to bend more, so the goal distance stays close to the first chord;
      with the defaults the goals cover a 2-D region of about 8 x 6 cm;
    - path: the smooth curve whose heading is quadratic in the arc length (curvature linear
      in ``s``, a clothoid arc) through start, via point at exactly ``s = L/2`` and goal --
      four equations for its length and three heading coefficients, solved per trajectory;
    - timing: minimum jerk along the arc length over ``T = 1 s`` at 100 Hz (so the via point is
      passed at ``t = T/2``), then every joint trajectory is re-timed by its own random
      monotone warp (:func:`aldmp_torch.datasets.warps.random_warp`, ``warp_strength`` 0.5)
      that keeps the path: the via point is then passed at different times;
    - positions: the 4 joint angles (radians); ``queries``: the 2-D goals ``(x, y)``; ids
      ``"reach-<index>"``.

Both sets store in ``metadata`` the generator's parameters, the arm (``"arm"``), the
Cartesian goals per id and the IK accuracy (``"ik_max_error"`` in metres);
:func:`cartesian_paths` gives the Cartesian paths of any set built here (also after warps or
subsetting) by forward kinematics. ``space="cartesian"`` builds the same sets with the 2-D
Cartesian positions instead of joint angles.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from scipy.optimize import least_squares

from aldmp_torch.datasets.trajectory_set import TrajectorySet
from aldmp_torch.datasets.warps import warp_set
from aldmp_torch.errors import ConfigError, DataError
from aldmp_torch.kinematics import intra_op_threads, load_arm

__all__ = [
    "cartesian_paths",
    "clothoid_via_path",
    "circular_arc_path",
    "make_recognition_set",
    "make_skill_set",
    "minimum_jerk",
]

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(48)
_SPACES = ("joint", "cartesian")


# --------------------------------------------------------------------------------------------
# timing and paths (pure functions)
# --------------------------------------------------------------------------------------------


def minimum_jerk(u: Any) -> np.ndarray:
    """Minimum-jerk fraction of the way ``10 u^3 - 15 u^4 + 6 u^5`` for ``u`` in [0, 1]."""
    u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
    return u**3 * (10.0 + u * (-15.0 + 6.0 * u))


def _sample_times(duration: float, rate: float) -> np.ndarray:
    n_steps = max(1, int(round(duration * rate)))
    return np.arange(n_steps + 1, dtype=np.float64) / rate


def circular_arc_path(
    start: np.ndarray, end: np.ndarray, bulge: float, fraction: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Points of circular arcs at given fractions of their arc length.

    Parameters
    ----------
    start, end : array, shape (B, 2)
    bulge : float
        Sagitta over chord (signed; > 0 bends to the left of the direction of motion, 0 is a
        straight line).
    fraction : array, shape (B, K)
        Fractions ``s / L`` in [0, 1].

    Returns
    -------
    points : array, shape (B, K, 2)
    length : array, shape (B,)
        Arc length ``L``.
    """
    start = np.asarray(start, dtype=np.float64)
    end = np.asarray(end, dtype=np.float64)
    fraction = np.asarray(fraction, dtype=np.float64)
    chord = end - start
    dist = np.linalg.norm(chord, axis=-1)
    e1 = chord / np.where(dist > 0, dist, 1.0)[:, None]
    e2 = np.stack([-e1[:, 1], e1[:, 0]], axis=-1)
    if bulge == 0.0:
        pts = start[:, None, :] + fraction[..., None] * chord[:, None, :]
        return pts, dist
    phi = 2.0 * np.arctan(2.0 * abs(bulge))  # half the central angle
    radius = dist / (2.0 * np.sin(phi))
    theta = -phi + 2.0 * phi * fraction
    lx = radius[:, None] * np.sin(theta)
    ly = np.sign(bulge) * radius[:, None] * (np.cos(theta) - np.cos(phi))
    mid = 0.5 * (start + end)
    pts = mid[:, None, :] + lx[..., None] * e1[:, None, :] + ly[..., None] * e2[:, None, :]
    # the end points exactly (the formula reproduces them only up to rounding)
    pts = np.where((fraction == 0.0)[..., None], start[:, None, :], pts)
    pts = np.where((fraction == 1.0)[..., None], end[:, None, :], pts)
    return pts, 2.0 * phi * radius


def _heading_integral(coef: np.ndarray, length: float, fraction: np.ndarray) -> np.ndarray:
    """``length * int_0^f (cos theta, sin theta)``, ``theta = c0 + c1 x + c2 x^2``; (..., 2)."""
    f = np.asarray(fraction, dtype=np.float64)
    half = 0.5 * f[..., None]
    x = half * (_GL_NODES + 1.0)
    theta = coef[0] + x * (coef[1] + x * coef[2])
    w = half * _GL_WEIGHTS
    return length * np.stack([(w * np.cos(theta)).sum(-1), (w * np.sin(theta)).sum(-1)], -1)


def clothoid_via_path(
    start: Sequence[float], via: Sequence[float], goal: Sequence[float]
) -> tuple[float, np.ndarray]:
    """The curve with heading quadratic in arc length through start, via (at s = L/2) and goal.

    With ``x = s / L`` the heading is ``theta(x) = c0 + c1 x + c2 x^2`` (curvature linear in
    ``s``) and ``p(x) = start + L int_0^x (cos theta, sin theta)``. The four unknowns
    ``(L, c0, c1, c2)`` solve ``p(1/2) = via`` and ``p(1) = goal`` (Levenberg-Marquardt from the
    curve whose mean heading on each half is that of its chord).

    Returns
    -------
    length : float
        Arc length ``L``.
    coef : array, shape (3,)
        ``(c0, c1, c2)``; evaluate points with :func:`_heading_integral`.

    Raises
    ------
    ConfigError
        No such curve was found (the goal is far from ``|via - start|`` from the via point).
    """
    p0, v, g = (np.asarray(a, dtype=np.float64) for a in (start, via, goal))
    d1, d2 = v - p0, g - v
    a1 = np.arctan2(d1[1], d1[0])
    a2 = a1 + (np.arctan2(d2[1], d2[0]) - a1 + np.pi) % (2 * np.pi) - np.pi
    x0 = np.array([np.linalg.norm(d1) + np.linalg.norm(d2), a1 - 0.5 * (a2 - a1), 2 * (a2 - a1), 0])

    def residual(z: np.ndarray) -> np.ndarray:
        pts = _heading_integral(z[1:], z[0], np.array([0.5, 1.0]))
        return np.concatenate([pts[0] - d1, pts[1] - (g - p0)])

    sol = least_squares(residual, x0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    length, coef = float(sol.x[0]), sol.x[1:].copy()
    scale = max(np.linalg.norm(d1) + np.linalg.norm(d2), 1e-12)
    if not sol.success or np.abs(sol.fun).max() > 1e-10 * scale or length <= 0:
        raise ConfigError(
            f"no smooth path from {p0.tolist()} through the via point {v.tolist()} at half the "
            f"arc length to the goal {g.tolist()} (residual {np.abs(sol.fun).max():.2e} m); "
            "keep the goal's distance to the via point close to |via - start| "
            "(distance_range near 1)"
        )
    return length, coef


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def _check_space(space: str) -> str:
    if space not in _SPACES:
        raise ConfigError(f"space must be one of {_SPACES}, got {space!r}")
    return space


def _durations(duration: float | Sequence[float], n: int, rng: np.random.Generator) -> np.ndarray:
    if np.ndim(duration) == 0:
        value = float(duration)
        if not np.isfinite(value) or value <= 0:
            raise ConfigError(f"duration must be positive seconds, got {duration}")
        return np.full(n, value)
    lo, hi = (float(v) for v in duration)
    if not 0 < lo <= hi:
        raise ConfigError(
            f"duration range must be (low, high) with 0 < low <= high, got {duration}"
        )
    return rng.uniform(lo, hi, size=n)


def _check_rate(rate: float) -> float:
    rate = float(rate)
    if not np.isfinite(rate) or rate <= 0:
        raise ConfigError(f"rate must be a positive sampling rate in Hz, got {rate}")
    return rate


def _timed(
    path_at: Any, durations: np.ndarray, rate: float
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Cartesian samples of every trajectory under minimum-jerk timing along the arc length.

    ``path_at(i, fractions (K,)) -> (K, 2)``.
    """
    times = [_sample_times(d, rate) for d in durations]
    points = [path_at(i, minimum_jerk(t / t[-1])) for i, t in enumerate(times)]
    return points, times


def _padded(arrays: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(B, K, m) repeating the last sample, and lengths (B,)."""
    lengths = np.asarray([a.shape[0] for a in arrays], dtype=np.int64)
    k_max = int(lengths.max())
    out = np.stack([np.concatenate([a, np.repeat(a[-1:], k_max - a.shape[0], 0)]) for a in arrays])
    return out, lengths


def _joint_trajectories(
    arm_name: str,
    cartesian: list[np.ndarray],
    ids: Sequence[str],
    *,
    plane_z: float | None,
    progress: bool,
) -> tuple[list[np.ndarray], float, list[str]]:
    """IK of every Cartesian trajectory (2-D, on ``z = plane_z`` for a 3-D arm)."""
    arm = load_arm(arm_name, dtype=torch.float64)
    targets, lengths = _padded(cartesian)
    if plane_z is not None:
        targets = np.concatenate([targets, np.full(targets.shape[:2] + (1,), plane_z)], axis=-1)
    targets_t = torch.from_numpy(targets)
    # all reaches start at one point: solve it once, so every trajectory starts identically
    q_start = None
    if bool((targets_t[:, 0] == targets_t[:1, 0]).all()):
        first = arm.ik_trajectory(targets_t[:1, :1], ids=[ids[0]])
        q_start = first.q[0, 0]
    result = arm.ik_trajectory(
        targets_t, q_start, lengths=lengths, ids=list(ids), progress=progress
    )
    q = result.q.cpu().numpy()
    joints = [q[i, : lengths[i]].copy() for i in range(len(cartesian))]
    return joints, float(result.max_error.max()), list(arm.joint_names)


# --------------------------------------------------------------------------------------------
# the recognition set (Sec. 6.1)
# --------------------------------------------------------------------------------------------


def make_recognition_set(
    n_per_class: int = 161,
    n_classes: int = 5,
    seed: int = 0,
    *,
    x_distances: Sequence[float] | None = None,
    y_range: tuple[float, float] = (-0.10, 0.10),
    start: tuple[float, float] = (0.0, 0.30),
    bulge: float = 0.1,
    duration: float | tuple[float, float] = 1.0,
    rate: float = 100.0,
    space: str = "joint",
    progress: bool = False,
) -> TrajectorySet:
    """The simulated action-recognition set of Sec. 6.1 (Fig. 8): planar reaches of a 2-DOF arm.

    Parameters
    ----------
    n_per_class : int
        Trajectories per class (161 in the paper).
    n_classes : int
        Number of classes (5 in the paper), one reach distance in x each.
    seed : int
        Seed of every random choice (final y, durations).
    x_distances : sequence of float, shape (n_classes,), optional
        Reach distance in x of each class (metres, distinct); default
        ``linspace(0.05, 0.25, n_classes)``.
    y_range : (float, float)
        Range of the uniform final y displacement from the start (metres).
    start : (float, float)
        Common start of the hand (metres, arm base frame).
    bulge : float
        Sagitta of the circular-arc paths as a fraction of the chord (0: straight).
    duration : float or (float, float)
        Duration of every reach in seconds, or a range for a uniform draw.
    rate : float
        Sampling rate (Hz).
    space : {"joint", "cartesian"}
        Positions as the arm's joint angles (the paper's set) or as Cartesian ``(x, y)``.
    progress : bool
        Show the IK progress bar.

    Returns
    -------
    TrajectorySet
        ``n_classes * n_per_class`` trajectories, d = 2, timestamps in seconds from 0,
        labels ``0 ... n_classes - 1``.
    """
    _check_space(space)
    rate = _check_rate(rate)
    n_per_class, n_classes = int(n_per_class), int(n_classes)
    if n_per_class < 1 or n_classes < 1:
        raise ConfigError(f"n_per_class and n_classes must be >= 1, got {n_per_class}, {n_classes}")
    if x_distances is None:
        x_distances = np.linspace(0.05, 0.25, n_classes) if n_classes > 1 else np.array([0.15])
    dx = np.asarray(x_distances, dtype=np.float64).reshape(-1)
    if dx.shape != (n_classes,) or np.unique(dx).size != n_classes:
        raise ConfigError(f"x_distances must be {n_classes} distinct values, got {dx.tolist()}")
    lo, hi = (float(v) for v in y_range)
    if not lo <= hi:
        raise ConfigError(f"y_range must be (low, high) with low <= high, got {y_range}")

    rng = np.random.default_rng(seed)
    n = n_classes * n_per_class
    labels = np.repeat(np.arange(n_classes, dtype=np.int64), n_per_class)
    p0 = np.asarray(start, dtype=np.float64)
    dy = rng.uniform(lo, hi, size=(n_classes, n_per_class)).reshape(-1)
    goals = np.stack([p0[0] + dx[labels], p0[1] + dy], axis=-1)
    durations = _durations(duration, n, rng)
    ids = [f"c{c}-{i:03d}" for c in range(n_classes) for i in range(n_per_class)]

    def path_at(i: int, frac: np.ndarray) -> np.ndarray:
        pts, _ = circular_arc_path(p0[None], goals[i : i + 1], float(bulge), frac[None])
        return pts[0]

    cartesian, times = _timed(path_at, durations, rate)
    metadata: dict[str, Any] = {
        "source": "simulated: paper Sec. 6.1, Fig. 8 (aldmp_torch.datasets.simulated)",
        "generator": "make_recognition_set",
        "seed": int(seed) if seed is not None else None,
        "arm": "planar_2dof",
        "plane_z": 0.0,
        "space": space,
        "units": {"positions": "rad" if space == "joint" else "m", "time": "s"},
        "start": p0.tolist(),
        "x_distances": dx.tolist(),
        "class_names": [f"dx={d:.3f}m" for d in dx],
        "y_range": [lo, hi],
        "bulge": float(bulge),
        "duration": durations.tolist() if np.ndim(duration) else float(duration),
        "rate": rate,
        "timing": "minimum jerk along the arc length",
        "path": "circular arc",
        "goals": {tid: goals[i].tolist() for i, tid in enumerate(ids)},
    }
    if space == "joint":
        positions, max_err, names = _joint_trajectories(
            "planar_2dof", cartesian, ids, plane_z=None, progress=progress
        )
        metadata["ik_max_error"] = max_err
    else:
        positions, names = cartesian, ["x", "y"]
    return TrajectorySet(
        positions=positions,
        timestamps=times,
        labels=labels,
        ids=ids,
        coord_names=names,
        metadata=metadata,
        name="sim_recognition",
    )


# --------------------------------------------------------------------------------------------
# the skill-learning set (Sec. 5.1)
# --------------------------------------------------------------------------------------------


def make_skill_set(
    n: int = 100,
    seed: int = 0,
    *,
    start: tuple[float, float] = (0.20, 0.10),
    via: tuple[float, float] = (0.10, 0.22),
    distance_range: tuple[float, float] = (0.9, 1.1),
    turn_range: tuple[float, float] = (-75.0, -45.0),
    table_z: float = -0.25,
    duration: float | tuple[float, float] = 1.0,
    rate: float = 100.0,
    warp_strength: float = 0.5,
    warp_terms: int = 4,
    speed_range: tuple[float, float] | None = None,
    space: str = "joint",
    progress: bool = False,
) -> TrajectorySet:
    """The simulated skill-learning set of Sec. 5.1: reaches through a via point at s = L/2.

    Parameters
    ----------
    n : int
        Number of trajectories (100 in the paper).
    seed : int
        Seed of every random choice (goals, durations, warps).
    start, via : (float, float)
        Common start and via point on the table (metres, arm base frame).
    distance_range : (float, float)
        Distance goal - via point as multiples of ``|via - start|`` (uniform over the area).
    turn_range : (float, float)
        Direction of goal - via relative to via - start (degrees, uniform; negative turns
        right).
    table_z : float
        Height of the table plane in the arm's base frame (metres).
    duration : float or (float, float)
        Duration before the warp (seconds), or a range for a uniform draw.
    rate : float
        Sampling rate (Hz).
    warp_strength : float
        Strength of the random monotone time warp of every trajectory (0: no warp).
    warp_terms : int
        Fourier terms of the warp.
    speed_range : (float, float), optional
        Also change each duration by a uniform random speed factor from this range.
    space : {"joint", "cartesian"}
        Positions as the 4 joint angles (the paper's set) or as Cartesian ``(x, y)``.
    progress : bool
        Show the IK progress bar.

    Returns
    -------
    TrajectorySet
        ``n`` trajectories (d = 4 in joint space), timestamps in seconds from 0, ``queries`` the
        goals ``(n, 2)``.
    """
    _check_space(space)
    rate = _check_rate(rate)
    n = int(n)
    if n < 1:
        raise ConfigError(f"n must be >= 1, got {n}")
    r_lo, r_hi = (float(v) for v in distance_range)
    a_lo, a_hi = (float(v) for v in turn_range)
    if not 0 < r_lo <= r_hi or not a_lo <= a_hi:
        raise ConfigError(
            f"distance_range must be (low, high) with 0 < low <= high and turn_range (low, "
            f"high) with low <= high; got {distance_range}, {turn_range}"
        )
    p0 = np.asarray(start, dtype=np.float64)
    v = np.asarray(via, dtype=np.float64)
    d1 = float(np.linalg.norm(v - p0))
    if d1 <= 0:
        raise ConfigError("the via point must differ from the start")

    rng = np.random.default_rng(seed)
    # uniform over the annular sector: radius with density proportional to r
    radius = d1 * np.sqrt(rng.uniform(r_lo**2, r_hi**2, size=n))
    heading = np.arctan2(v[1] - p0[1], v[0] - p0[0]) + np.radians(rng.uniform(a_lo, a_hi, size=n))
    goals = v + radius[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    durations = _durations(duration, n, rng)
    ids = [f"reach-{i:03d}" for i in range(n)]

    paths = [clothoid_via_path(p0, v, g) for g in goals]

    def path_at(i: int, frac: np.ndarray) -> np.ndarray:
        length, coef = paths[i]
        pts = p0 + _heading_integral(coef, length, frac)
        pts[0], pts[-1] = p0, goals[i]
        return pts

    cartesian, times = _timed(path_at, durations, rate)
    metadata: dict[str, Any] = {
        "source": "simulated: paper Sec. 5.1, Figs. 3-4 (aldmp_torch.datasets.simulated)",
        "generator": "make_skill_set",
        "seed": int(seed) if seed is not None else None,
        "arm": "arm_4dof",
        "plane_z": float(table_z),
        "space": space,
        "units": {"positions": "rad" if space == "joint" else "m", "time": "s", "queries": "m"},
        "start": p0.tolist(),
        "via": v.tolist(),
        "distance_range": [r_lo, r_hi],
        "turn_range_deg": [a_lo, a_hi],
        "duration": durations.tolist() if np.ndim(duration) else float(duration),
        "rate": rate,
        "timing": "minimum jerk along the arc length, then a random monotone time warp",
        "path": "heading quadratic in arc length through start, via (s = L/2) and goal",
        "path_lengths": {tid: paths[i][0] for i, tid in enumerate(ids)},
        "goals": {tid: goals[i].tolist() for i, tid in enumerate(ids)},
    }
    if space == "joint":
        positions, max_err, names = _joint_trajectories(
            "arm_4dof", cartesian, ids, plane_z=float(table_z), progress=progress
        )
        metadata["ik_max_error"] = max_err
    else:
        positions, names = cartesian, ["x", "y"]
    ts = TrajectorySet(
        positions=positions,
        timestamps=times,
        queries=goals,
        ids=ids,
        coord_names=names,
        metadata=metadata,
        name="sim_skill",
    )
    if warp_strength > 0 or speed_range is not None:
        ts = warp_set(
            ts,
            "random",
            seed=seed,
            strength=float(warp_strength),
            n_terms=int(warp_terms),
            speed_range=None if speed_range is None else tuple(speed_range),
        )
    return ts


# --------------------------------------------------------------------------------------------
# back to Cartesian space
# --------------------------------------------------------------------------------------------


def cartesian_paths(ts: TrajectorySet, *, arm: Any = None) -> list[np.ndarray]:
    """Hand positions of every trajectory of a simulated set, by forward kinematics.

    Works after warps and subsetting (it only needs the joint angles and
    ``metadata["arm"]``).

    Parameters
    ----------
    ts : TrajectorySet
        A set built by this module (or any set of joint angles of ``arm``).
    arm : Arm, optional
        The arm (default: ``load_arm(ts.metadata["arm"])``).

    Returns
    -------
    list of array, each shape (T_i, 3)
        Positions in the arm's base frame (metres); for ``space="cartesian"`` sets the stored
        ``(x, y)`` with ``z = metadata["plane_z"]``.
    """
    if ts.metadata.get("space") == "cartesian":
        z = float(ts.metadata.get("plane_z", 0.0))
        return [np.concatenate([p, np.full((p.shape[0], 1), z)], axis=1) for p in ts.positions]
    if arm is None:
        name = ts.metadata.get("arm")
        if name is None:
            raise DataError(
                f"{ts.name!r} has no metadata['arm']; pass the arm (cartesian_paths(ts, arm=...))"
            )
        arm = load_arm(str(name), dtype=torch.float64)
    if len(ts) == 0:
        return []
    q, _, lengths = ts.to_padded(dtype=arm.dtype, device=arm.device)
    with intra_op_threads(1):
        pos = arm.fk(q).cpu().numpy().astype(np.float64)
    return [pos[i, : lengths[i]] for i in range(len(ts))]
