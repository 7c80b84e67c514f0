"""The forcing-term scaling of eq. (4), shared by the AL-DMP and the DMP fits.

``amplitude_of`` gives the diagonal scaling, :func:`scaling_codes` the trajectories it cannot
handle as :class:`~aldmp_torch.problems.Problem` codes (branch-free: the feature graph uses it
as it is), :func:`scaling_problems` the same trajectories as problem reports (the eager fits),
and :func:`warn_ill_conditioned` the warning for valid but ill-conditioned ``scaling="goal"``.
"""

from __future__ import annotations

import warnings

import torch
from torch import Tensor

from ..errors import TrajectoryProblem
from ..problems import Problem

__all__ = [
    "SCALINGS",
    "GOAL_CONDITIONING_LIMIT",
    "IllConditionedWarning",
    "amplitude_of",
    "scaling_codes",
    "scaling_problems",
    "scaling_reports",
    "warn_ill_conditioned",
]

SCALINGS = ("length", "goal", "none")


def amplitude_of(scaling: str, start: Tensor, goal: Tensor, length: Tensor) -> Tensor:
    """Diagonal of the forcing-term scaling (eq. 4) for a scaling mode, shape (B, d)."""
    if scaling == "goal":
        return goal - start
    if scaling == "length":
        return length.unsqueeze(-1).expand_as(goal).clone()
    return torch.ones_like(goal)


def scaling_codes(
    ok: Tensor,
    L: Tensor,
    start: Tensor,
    goal: Tensor,
    scaling: str,
    *,
    require_motion: bool,
    eps: float,
) -> tuple[Tensor, Tensor, Tensor]:
    """Trajectories the forcing-term scaling (eq. 4) cannot handle, as problem codes.

    ``require_motion``: a path of zero length (at most ``100 eps`` times the size of its
    coordinates) is a problem, :attr:`~Problem.NEVER_MOVES` or, when it moves by less than the
    rounding, :attr:`~Problem.BELOW_ROUNDING` (always for AL-DMPs, which divide by L; for DMPs
    only with ``scaling="length"``). With ``scaling="goal"`` a start that equals the goal in
    some dimension (within ``1e-6 L``) is :attr:`~Problem.START_IS_GOAL` (the paper's
    ``diag(g - y0)`` divides by zero there). ``eps``: the rounding of the dtype the data were
    given in. Shapes-only control flow (it traces).

    Parameters
    ----------
    ok : Tensor of bool, shape (B,)
        The trajectories to test (the others get code 0).
    L : Tensor, shape (B,)
    start, goal : Tensor, shape (B, d)

    Returns
    -------
    codes : Tensor of int64, shape (B,)
        0 or the problem's code.
    scale : Tensor, shape (B,)
        The size of the coordinates, ``max(|y0|, |g|)``.
    coincide : Tensor of bool, shape (B, d)
        The dimensions where start and goal coincide (``scaling="goal"``; else all False).
    """
    scale = torch.maximum(start.abs().amax(-1), goal.abs().amax(-1)).clamp_min(1e-30)
    codes = torch.zeros(ok.shape, dtype=torch.long, device=ok.device)
    if require_motion:
        zero = ok & (L <= 100 * eps * scale)
        moved = torch.where(L > 0, int(Problem.BELOW_ROUNDING), int(Problem.NEVER_MOVES))
        codes = torch.where(zero, moved, codes)
    coincide = torch.zeros_like(start, dtype=torch.bool)
    if scaling == "goal":
        limit = 1e-6 * L.clamp_min(scale * eps).unsqueeze(-1)
        coincide = (goal - start).abs() <= limit
        degenerate = ok & (codes == 0) & coincide.any(-1)
        codes = torch.where(degenerate, int(Problem.START_IS_GOAL), codes)
    return codes, scale, coincide


def scaling_problems(
    valid: Tensor,
    L: Tensor,
    start: Tensor,
    goal: Tensor,
    scaling: str,
    *,
    require_motion: bool,
    dtype: torch.dtype | None = None,
) -> tuple[Tensor, list[TrajectoryProblem]]:
    """:func:`scaling_codes` as problem reports: ``bad (B,)`` and the problems.

    ``dtype``: the dtype the data were given in, whose rounding the tests allow for (default:
    that of ``start``; a fit done in float64 on float32 data passes float32).
    """
    dtype = start.dtype if dtype is None else dtype
    codes, scale, coincide = scaling_codes(
        valid, L, start, goal, scaling, require_motion=require_motion, eps=torch.finfo(dtype).eps
    )
    return codes > 0, scaling_reports(codes, L, scale, coincide, dtype)


def scaling_reports(
    codes: Tensor, L: Tensor, scale: Tensor, coincide: Tensor, dtype: torch.dtype
) -> list[TrajectoryProblem]:
    """The problem reports of the codes :func:`scaling_codes` returns (with its ``scale`` and
    ``coincide``), in the order of the trajectories."""
    problems: list[TrajectoryProblem] = []
    for i in torch.nonzero(codes).flatten().tolist():
        code = Problem(int(codes[i]))
        if code == Problem.BELOW_ROUNDING:  # it moves, but by less than the rounding
            problems.append(code.at(i, moved=float(L[i]), dtype=dtype, scale=float(scale[i])))
        elif code == Problem.START_IS_GOAL:
            problems.append(code.at(i, dims=torch.nonzero(coincide[i]).flatten().tolist()))
        else:
            problems.append(code.at(i))
    return problems


class IllConditionedWarning(UserWarning):
    """Fitted parameters that are valid but dominated by the conditioning of the problem."""


#: ``scaling="goal"`` warns when ``L / |g - y0|`` exceeds this in some dimension.
GOAL_CONDITIONING_LIMIT = 100.0


def warn_ill_conditioned(
    scaling: str, valid: Tensor, start: Tensor, goal: Tensor, length: Tensor
) -> None:
    """Warn (:class:`IllConditionedWarning`) when ``scaling="goal"`` amplifies the forcing term.

    The paper's scaling ``diag(g - y0)`` (eq. 4) divides the forcing term by ``g - y0``: where a
    trajectory ends almost where it started in some dimension its weights grow like
    ``L / |g - y0|`` (3.5e8 at 1e-6) and describe the noise of that ratio more than the movement.
    Exactly coinciding ends are reported as problems by :func:`scaling_problems`; this warns from
    ``L / |g - y0| > GOAL_CONDITIONING_LIMIT`` on.
    """
    if scaling != "goal" or not bool(valid.any()):
        return
    with torch.no_grad():
        gap = (goal - start).abs().double()
        ratio = length.double().unsqueeze(-1) / gap.clamp_min(torch.finfo(torch.float64).tiny)
        ratio = torch.where(valid.unsqueeze(-1), ratio.nan_to_num(0.0), torch.zeros_like(ratio))
        worst = ratio.amax(-1)
        rows = torch.nonzero(worst > GOAL_CONDITIONING_LIMIT).flatten()
    if rows.numel() == 0:
        return
    i = int(rows[worst[rows].argmax()])
    j = int(ratio[i].argmax())
    listed = rows[:10].tolist()
    warnings.warn(
        f"{rows.numel()} trajector{'y' if rows.numel() == 1 else 'ies'} (index {listed}"
        f"{' ...' if rows.numel() > 10 else ''}) end within "
        f"{100 / GOAL_CONDITIONING_LIMIT:g} % of the path length of their start in some "
        f"dimension (worst: index {i}, dimension {j}, |g - y0| = {float(gap[i, j]):.3g} for "
        f"L = {float(length[i]):.3g}): scaling='goal' divides the forcing term by g - y0 "
        f"(eq. 4), which amplifies their weights by up to {float(worst[i]):.3g} and makes them "
        "mostly noise; use scaling='length'",
        IllConditionedWarning,
        stacklevel=3,
    )
