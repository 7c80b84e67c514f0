"""Batched inverse kinematics of Cartesian trajectories by damped least squares.

For every time step ``k`` the joint angles of all ``B`` trajectories are refined together by
damped least squares (Levenberg-Marquardt) on the positional Jacobian of pytorch-kinematics,

.. math::

    \\Delta q = J^T (J J^T + \\lambda^2 I)^{-1} (p^* - p(q)),

with the step clipped to ``max_step`` (radians, Euclidean norm) and the result clamped into the
joint limits. The solution at step ``k`` starts the solve of step ``k + 1`` (warm start), so a
joint trajectory stays on the branch it starts on and follows the Cartesian path smoothly. For
the redundant 4-DOF arm the steps are weighted least-norm ones (Chan & Dubey, 1995), which pick
a solution close to the previous sample while sparing joints that approach a limit; an optional
null-space step towards the middle of the joint ranges (``posture_gain``) can be added. A local
method resolves redundancy along the way: arbitrarily long sweeps of a redundant arm can still
drive it into a limit, which is then reported. The first sample starts at ``q_init`` (default: the arm's home
configuration) and may take more iterations (``max_iter_first``); where it fails from there
(a local method can run into a joint limit on the way), it is restarted from a grid of
configurations and the converged solution closest to ``q_init`` is kept.

Each trajectory is iterated on its own (rows that have converged, or stopped improving, are
frozen), so the result of one trajectory does not depend on the others in the batch.

Accuracy is reported per sample (``position_error``, ``converged``) and per trajectory
(``max_error``, ``valid``). A sample whose error stays above ``tol`` is unreachable (outside the
reach, outside the plane of a planar arm, or beyond the joint limits): with
``on_error="raise"`` an :class:`~aldmp_torch.errors.UnreachableTargetError` names every such
trajectory and its first bad sample; with ``"skip"`` the joint angles of those trajectories are
NaN, ``valid`` is False and the problems are returned.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import torch
from torch import Tensor
from tqdm.auto import tqdm

from aldmp_torch.errors import (
    InvalidTrajectoryError,
    KinematicsError,
    TrajectoryProblem,
    UnreachableTargetError,
    check_on_error,
)
from aldmp_torch.primitives import intra_op_threads

__all__ = ["IKResult", "SerialArm", "default_tolerance", "ik_trajectory", "intra_op_threads"]


class SerialArm(Protocol):
    """What the solver needs of an arm; :class:`~aldmp_torch.kinematics.arms.Arm` is one.

    Tensors are in the arm's ``dtype`` on its ``device``; ``lower``, ``upper`` and ``home`` have
    shape (n_joints,), ``origin`` (3,) (the first joint's position, for the reach check).
    """

    name: str
    planar: bool
    plane_z: float
    dtype: torch.dtype
    device: torch.device
    lower: Tensor
    upper: Tensor
    home: Tensor
    origin: Tensor
    reach: float

    @property
    def n_joints(self) -> int: ...

    @property
    def task_dim(self) -> int: ...

    def as_joints(self, q: Any) -> Tensor: ...

    def fk(self, q: Any) -> Tensor: ...

    def position_jacobian(self, q: Any) -> tuple[Tensor, Tensor]: ...

    def clamp(self, q: Any) -> Tensor: ...


def default_tolerance(dtype: torch.dtype) -> float:
    """Position tolerance (metres) of the IK: 1e-9 in float64, 1e-5 in float32 and below."""
    return 1e-9 if dtype == torch.float64 else 1e-5


@dataclass
class IKResult:
    """Joint trajectories found by :func:`ik_trajectory` and how well they reach the targets.

    Attributes
    ----------
    q : Tensor, shape (B, K, n_joints)
        Joint angles (radians). Padding samples (``k >= lengths[b]``) repeat the last valid
        sample; trajectories with ``valid[b] == False`` are NaN under ``on_error="skip"``.
    position_error : Tensor, shape (B, K)
        Distance between the reached and the target position (metres); 0 on padding, NaN for
        trajectories with non-finite targets.
    converged : Tensor, shape (B, K), bool
        ``position_error <= tol`` (True on padding).
    iterations : Tensor, shape (B, K), int64
        Damped-least-squares iterations spent on each sample.
    max_error : Tensor, shape (B,)
        Largest ``position_error`` of each trajectory.
    valid : Tensor, shape (B,), bool
        Every sample of the trajectory converged (and the targets were finite).
    problems : list of TrajectoryProblem
        One per invalid trajectory, naming its index, id and first bad sample.
    tol : float
        Tolerance used (metres).
    """

    q: Tensor
    position_error: Tensor
    converged: Tensor
    iterations: Tensor
    max_error: Tensor
    valid: Tensor
    problems: list[TrajectoryProblem] = field(default_factory=list)
    tol: float = 0.0


def _prepare_targets(arm: SerialArm, targets: Any) -> tuple[Tensor, Tensor | None]:
    """Targets (B, K, task_dim) in the arm's dtype; for a planar arm also their z (B, K)."""
    if isinstance(targets, Tensor):
        tgt = targets.detach().to(dtype=arm.dtype, device=arm.device)
    else:
        tgt = torch.as_tensor(np.asarray(targets, dtype=np.float64), dtype=arm.dtype)
        tgt = tgt.to(arm.device)
    if tgt.ndim != 3:
        raise KinematicsError(
            f"targets must have shape (B, K, {arm.task_dim}) (a batch of trajectories), "
            f"got {tuple(tgt.shape)}"
        )
    m = tgt.shape[-1]
    if arm.planar:
        if m == 3:
            return tgt[..., :2], tgt[..., 2]
        if m == 2:
            return tgt, None
        raise KinematicsError(
            f"targets of the planar arm {arm.name!r} must have 2 (x, y) or 3 coordinates, got {m}"
        )
    if m != 3:
        raise KinematicsError(f"targets of arm {arm.name!r} must have 3 coordinates, got {m}")
    return tgt, None


def _prepare_lengths(lengths: Any, b: int, k: int, device: torch.device) -> Tensor:
    if lengths is None:
        return torch.full((b,), k, dtype=torch.long, device=device)
    lens = torch.as_tensor(
        lengths.detach().cpu().numpy() if isinstance(lengths, Tensor) else np.asarray(lengths),
        dtype=torch.long,
    ).reshape(-1)
    if lens.shape[0] != b:
        raise KinematicsError(f"lengths must have shape ({b},), got {tuple(lens.shape)}")
    if (lens < 1).any() or (lens > k).any():
        raise KinematicsError(f"lengths must lie in [1, {k}], got {lens.tolist()[:10]} ...")
    return lens.to(device)


def _prepare_q_init(arm: SerialArm, q_init: Any, b: int) -> Tensor:
    if q_init is None:
        return arm.home.expand(b, arm.n_joints).clone()
    q0 = arm.as_joints(q_init)
    if q0.ndim == 1:
        q0 = q0.expand(b, arm.n_joints)
    if q0.shape != (b, arm.n_joints):
        raise KinematicsError(
            f"q_init must have shape ({arm.n_joints},) or ({b}, {arm.n_joints}), "
            f"got {tuple(q0.shape)}"
        )
    return arm.clamp(q0).clone()


def _dls(jac: Tensor, err: Tensor, damping: float) -> Tensor:
    """``J^T (J J^T + lambda^2 I)^{-1} e``, shape (B, n)."""
    jjt = jac @ jac.transpose(1, 2)
    eye = torch.eye(jjt.shape[-1], dtype=jac.dtype, device=jac.device)
    y = torch.linalg.solve(jjt + (damping**2) * eye, err.unsqueeze(-1))
    return (jac.transpose(1, 2) @ y).squeeze(-1)


def _limit_weights(q: Tensor, dq: Tensor, lower: Tensor, upper: Tensor) -> Tensor:
    """Joint weights of the weighted least-norm step (Chan & Dubey 1995), shape (B, n).

    ``w = 1 + |dH/dq|`` for joints moving towards a limit, 1 otherwise, with the limit cost
    ``H = sum (u - l)^2 / (4 (u - q)(q - l))`` (``inf`` at a limit, minimal in the middle).
    """
    finite = torch.isfinite(lower) & torch.isfinite(upper)
    lo = torch.where(finite, lower, q - 1.0)
    hi = torch.where(finite, upper, q + 1.0)
    tiny = 1e-9
    d_hi = torch.clamp(hi - q, min=tiny)
    d_lo = torch.clamp(q - lo, min=tiny)
    grad = (hi - lo) ** 2 * (2 * q - hi - lo) / (4 * d_hi**2 * d_lo**2)
    towards = (dq * (2 * q - hi - lo)) > 0
    return torch.where(towards & finite, 1.0 + grad.abs(), torch.ones_like(q))


def _dls_step(
    jac: Tensor,
    err: Tensor,
    q: Tensor,
    lower: Tensor,
    upper: Tensor,
    damping: float,
    max_step: float,
    limit_weighting: bool,
) -> Tensor:
    """Damped-least-squares joint step, shape (B, n), clipped to norm ``max_step``.

    With ``limit_weighting`` the step is the weighted least-norm one,
    ``W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1 e`` with :func:`_limit_weights`: a redundant arm
    moves its other joints rather than those approaching a limit. Joints that sit at a limit and
    would be pushed beyond it are taken out of the Jacobian (column zeroed).
    """
    eps = 1e-9
    at_low = q <= lower + eps
    at_high = q >= upper - eps
    dq = _dls(jac, err, damping)
    scale_j = torch.ones_like(q)
    if limit_weighting:
        scale_j = _limit_weights(q, dq, lower, upper).rsqrt()
        jac = jac * scale_j.unsqueeze(1)
        dq = scale_j * _dls(jac, err, damping)
    for _ in range(q.shape[-1]):
        blocked = (at_low & (dq < 0)) | (at_high & (dq > 0))
        if not bool(blocked.any()):
            break
        jac = jac * (~blocked).to(jac.dtype).unsqueeze(1)
        dq = scale_j * _dls(jac, err, damping)
    norm = torch.linalg.vector_norm(dq, dim=-1, keepdim=True)
    scale = torch.clamp(max_step / torch.clamp(norm, min=torch.finfo(dq.dtype).tiny), max=1.0)
    return dq * scale


def _posture_step(arm: SerialArm, q: Tensor, jac: Tensor, damping: float, gain: float) -> Tensor:
    """One step of the redundant joints towards the middle of their ranges, in the null space
    of the (damped) positional Jacobian: ``q + (I - J^+ J) gain (c - q) / r^2``."""
    finite = torch.isfinite(arm.lower) & torch.isfinite(arm.upper)
    centre = torch.where(finite, 0.5 * (arm.lower + arm.upper), torch.zeros_like(arm.lower))
    half = torch.where(finite, 0.5 * (arm.upper - arm.lower), torch.full_like(arm.lower, math.pi))
    v = gain * (centre - q) / half**2
    v_null = v - _dls(jac, (jac @ v.unsqueeze(-1)).squeeze(-1), damping)
    return arm.clamp(q + v_null)


def _solve_step(
    arm: SerialArm,
    q: Tensor,
    target: Tensor,
    active: Tensor,
    *,
    tol: float,
    max_iter: int,
    damping: float,
    max_step: float,
    stall_rtol: float,
    posture_gain: float,
    limit_weighting: bool,
) -> tuple[Tensor, Tensor, Tensor]:
    """Refine ``q`` (B, n) towards ``target`` (B, m) for the ``active`` rows.

    A redundant arm first takes one null-space step towards the middle of its joint ranges
    (``posture_gain``), then damped-least-squares steps towards the target.

    Returns
    -------
    q : Tensor, shape (B, n)
    error : Tensor, shape (B,)
        Final distance to the target (for every row, active or not).
    iterations : Tensor, shape (B,), int64
    """
    m = target.shape[-1]
    running = active.clone()
    prev = torch.full_like(target[:, 0], float("inf"))
    iters = torch.zeros(q.shape[0], dtype=torch.long, device=q.device)
    for it in range(max_iter + 1):
        jac, pos = arm.position_jacobian(q)
        diff = target - pos[:, :m]
        err = torch.linalg.vector_norm(diff, dim=-1)
        running = running & (err > tol)
        if it > 0:
            running = running & (err < prev * (1.0 - stall_rtol))
        if it == 0 and posture_gain > 0 and arm.n_joints > m:
            q = torch.where(
                active.unsqueeze(-1), _posture_step(arm, q, jac[:, :m], damping, posture_gain), q
            )
            jac, pos = arm.position_jacobian(q)
            diff = target - pos[:, :m]
            err = torch.linalg.vector_norm(diff, dim=-1)
            running = active & (err > tol)
        if it == max_iter or not bool(running.any()):
            return q, err, iters
        dq = _dls_step(
            jac[:, :m, :], diff, q, arm.lower, arm.upper, damping, max_step, limit_weighting
        )
        q_new = arm.clamp(q + dq)
        q = torch.where(running.unsqueeze(-1), q_new, q)
        iters = iters + running.long()
        prev = torch.where(running, err, prev)
    raise AssertionError("unreachable")  # pragma: no cover


def _restart_configurations(arm: SerialArm) -> Tensor:
    """Deterministic grid of start configurations, shape (3**n, n): each joint at 20 %, 50 %
    and 80 % of its range (of [-pi, pi] where unlimited)."""
    finite = torch.isfinite(arm.lower) & torch.isfinite(arm.upper)
    lo = torch.where(finite, arm.lower, torch.full_like(arm.lower, -math.pi))
    hi = torch.where(finite, arm.upper, torch.full_like(arm.upper, math.pi))
    levels = torch.tensor([0.2, 0.5, 0.8], dtype=arm.dtype, device=arm.device)
    per_joint = [lo[j] + levels * (hi[j] - lo[j]) for j in range(arm.n_joints)]
    return torch.cartesian_prod(*per_joint).reshape(-1, arm.n_joints)


def _solve_first(
    arm: SerialArm, q0: Tensor, target: Tensor, active: Tensor, max_iter: int, solver: dict
) -> tuple[Tensor, Tensor, Tensor]:
    """First sample: solve from ``q0``; rows that fail are restarted from a grid of
    configurations and keep the converged solution closest to their ``q0``."""
    q, err, iters = _solve_step(arm, q0, target, active, max_iter=max_iter, **solver)
    failed = active & (err > solver["tol"])
    if not bool(failed.any()):
        return q, err, iters
    best_dist = torch.full_like(err, float("inf"))
    for start in _restart_configurations(arm):
        q_try, err_try, it_try = _solve_step(
            arm, start.expand_as(q).clone(), target, failed, max_iter=max_iter, **solver
        )
        dist = torch.linalg.vector_norm(q_try - q0, dim=-1)
        better = failed & (err_try <= solver["tol"]) & (dist < best_dist)
        q = torch.where(better.unsqueeze(-1), q_try, q)
        err = torch.where(better, err_try, err)
        iters = iters + torch.where(failed, it_try, torch.zeros_like(it_try))
        best_dist = torch.where(better, dist, best_dist)
    return q, err, iters


def _describe_failure(
    arm: SerialArm, target: Tensor, error: float, n_bad: int, tol: float, plane_off: float | None
) -> str:
    pt = ", ".join(f"{v:.4g}" for v in target.tolist())
    base = f"target ({pt}) not reached: error {error:.3g} m > tol {tol:.1e} m"
    if plane_off is not None and plane_off > tol:
        why = f"it lies {plane_off:.3g} m off the plane z = {arm.plane_z:g} of the planar arm"
    else:
        origin = arm.origin[: target.numel()].to(target)
        dist = float(torch.linalg.vector_norm(target - origin))
        if dist > arm.reach:
            why = f"it lies {dist:.3g} m from the base, beyond the reach {arm.reach:.3g} m"
        else:
            why = "it is outside the joint limits or too close to the base (inner workspace)"
    more = f" ({n_bad} samples fail)" if n_bad > 1 else ""
    return f"{base}{more}; {why}. Move the targets into the workspace of arm {arm.name!r}"


def ik_trajectory(
    arm: SerialArm,
    targets: Any,
    q_init: Any = None,
    *,
    lengths: Any = None,
    tol: float | None = None,
    max_iter: int = 50,
    max_iter_first: int = 500,
    damping: float = 1e-3,
    max_step: float = 0.25,
    stall_rtol: float = 1e-6,
    posture_gain: float = 0.0,
    limit_weighting: bool = True,
    ids: Sequence[str] | None = None,
    on_error: str = "raise",
    progress: bool = False,
    num_threads: int | None = 1,
) -> IKResult:
    """Joint trajectories that move the hand along Cartesian trajectories.

    Parameters
    ----------
    arm : Arm (or any :class:`SerialArm`)
    targets : Tensor or array-like, shape (B, K, 3), or (B, K, 2) for a planar arm
        Hand positions in the arm's base frame (metres). 3-D targets of a planar arm must lie
        in its plane.
    q_init : Tensor or array-like, shape (n_joints,) or (B, n_joints), optional
        Initial guess of the first sample (default ``arm.home``); clamped into the limits.
    lengths : array-like, shape (B,), optional
        Valid samples per trajectory (ragged batch); later samples are padding and ignored.
    tol : float, optional
        Position tolerance in metres (default :func:`default_tolerance` of the arm's dtype).
    max_iter : int
        Damped-least-squares iterations per sample (after the first).
    max_iter_first : int
        Iterations for the first sample (which starts from ``q_init``).
    damping : float
        Damping ``lambda`` (metres); small values give fast, Newton-like convergence, larger
        ones more robust steps near singular configurations.
    max_step : float
        Largest joint step per iteration (radians, Euclidean norm).
    stall_rtol : float
        A row stops iterating on a sample when its error decreases by less than this fraction.
    posture_gain : float
        Redundant arms only: size of the one null-space step per sample that moves the joints
        towards the middle of their ranges, ``(I - J^+ J) posture_gain (c - q) / r^2`` (``c``
        middle, ``r`` half range of each joint), which keeps long trajectories away from the
        joint limits without changing the hand position (0: off).
    limit_weighting : bool
        Weighted least-norm steps that slow down joints approaching a limit (Chan & Dubey,
        1995), so a redundant arm makes way with its other joints.
    ids : sequence of str, shape (B,), optional
        Names of the trajectories for error messages.
    on_error : {"raise", "skip"}
        What to do with trajectories that have non-finite or unreachable targets.
    progress : bool
        Show a tqdm progress bar over the time steps.
    num_threads : int or None
        Torch intra-op threads during the solve (restored afterwards; None leaves the global
        setting). The default 1 is fastest for these small batched operations.

    Returns
    -------
    IKResult

    Raises
    ------
    InvalidTrajectoryError
        Non-finite targets (``on_error="raise"``).
    UnreachableTargetError
        A target could not be reached within ``tol`` (``on_error="raise"``); its ``problems``
        attribute lists every failing trajectory with its first failing sample.
    """
    check_on_error(on_error)
    tgt, tgt_z = _prepare_targets(arm, targets)
    b, k_max, m = tgt.shape
    lens = _prepare_lengths(lengths, b, k_max, arm.device)
    tol = default_tolerance(arm.dtype) if tol is None else float(tol)
    if ids is not None and len(ids) != b:
        raise KinematicsError(f"ids must have {b} entries, got {len(ids)}")
    name = [None if ids is None else str(ids[i]) for i in range(b)]

    steps = torch.arange(k_max, device=arm.device)
    in_traj = steps.unsqueeze(0) < lens.unsqueeze(1)  # (B, K)
    finite = torch.isfinite(tgt).all(dim=-1)
    if tgt_z is not None:
        finite = finite & torch.isfinite(tgt_z)
    bad_input = (in_traj & ~finite).any(dim=1)
    problems: list[TrajectoryProblem] = []
    for i in torch.nonzero(bad_input).flatten().tolist():
        first = int(torch.nonzero(in_traj[i] & ~finite[i]).flatten()[0])
        problems.append(
            TrajectoryProblem(
                index=i,
                sample=first,
                trajectory_id=name[i],
                reason="non-finite (NaN/Inf) target position; interpolate or drop the sample",
            )
        )
    if problems and on_error == "raise":
        raise InvalidTrajectoryError(problems)

    q = _prepare_q_init(arm, q_init, b)
    home_pos = arm.fk(q)[:, :m]
    # rows with bad input follow a harmless target (their own start) and are NaN at the end
    tgt = torch.where(bad_input.view(b, 1, 1), home_pos.unsqueeze(1).expand_as(tgt), tgt)
    off_plane = None
    if tgt_z is not None:
        off_plane = torch.where(in_traj & finite, (tgt_z - arm.plane_z).abs(), 0.0)

    q_out = torch.empty((b, k_max, arm.n_joints), dtype=arm.dtype, device=arm.device)
    err_out = torch.zeros((b, k_max), dtype=arm.dtype, device=arm.device)
    it_out = torch.zeros((b, k_max), dtype=torch.long, device=arm.device)
    with intra_op_threads(num_threads):
        steps_iter = tqdm(range(k_max), desc=f"IK {arm.name}", disable=not progress, leave=False)
        for k in steps_iter:
            active = in_traj[:, k] & ~bad_input
            solver = dict(
                tol=tol,
                damping=damping,
                max_step=max_step,
                stall_rtol=stall_rtol,
                posture_gain=posture_gain,
                limit_weighting=limit_weighting,
            )
            if k == 0:
                q, err, iters = _solve_first(arm, q, tgt[:, 0], active, max_iter_first, solver)
            else:
                q, err, iters = _solve_step(arm, q, tgt[:, k], active, max_iter=max_iter, **solver)
            if off_plane is not None:
                err = torch.sqrt(err**2 + off_plane[:, k] ** 2)
            q_out[:, k] = q
            err_out[:, k] = torch.where(active, err, torch.zeros_like(err))
            it_out[:, k] = iters

    err_out[bad_input] = float("nan")
    converged = err_out <= tol
    failed = in_traj & ~converged & ~bad_input.unsqueeze(1)
    unreachable = failed.any(dim=1)
    unreachable_problems: list[TrajectoryProblem] = []
    for i in torch.nonzero(unreachable).flatten().tolist():
        bad_k = torch.nonzero(failed[i]).flatten()
        first = int(bad_k[0])
        full_target = (
            tgt[i, first] if tgt_z is None else torch.cat([tgt[i, first], tgt_z[i, first, None]])
        )
        reason = _describe_failure(
            arm,
            full_target,
            float(err_out[i, first]),
            int(bad_k.numel()),
            tol,
            None if off_plane is None else float(off_plane[i, first]),
        )
        unreachable_problems.append(
            TrajectoryProblem(index=i, sample=first, trajectory_id=name[i], reason=reason)
        )
    if unreachable_problems and on_error == "raise":
        lines = [p.describe() for p in unreachable_problems[:10]]
        extra = len(unreachable_problems) - 10
        more = f"\n  ... and {extra} more" if extra > 0 else ""
        exc = UnreachableTargetError(
            f"{len(unreachable_problems)} trajector"
            f"{'y has' if len(unreachable_problems) == 1 else 'ies have'} unreachable targets "
            f"for arm {arm.name!r}:\n  " + "\n  ".join(lines) + more + "\nPass on_error='skip' "
            "to solve the reachable trajectories and get these reported instead."
        )
        exc.problems = unreachable_problems
        raise exc
    problems = sorted(problems + unreachable_problems, key=lambda p: p.index)

    valid = ~(bad_input | unreachable)
    q_out = torch.where(valid.view(b, 1, 1), q_out, torch.full_like(q_out, float("nan")))
    max_error = err_out.max(dim=1).values if k_max else torch.zeros(b, dtype=arm.dtype)
    return IKResult(
        q=q_out,
        position_error=err_out,
        converged=converged,
        iterations=it_out,
        max_error=max_error,
        valid=valid,
        problems=problems,
        tol=tol,
    )
