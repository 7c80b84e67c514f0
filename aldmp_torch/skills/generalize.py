r"""Generalization of movement primitives to new queries and its leave-one-out evaluation (Sec. 5).

The generalization function (eq. 41) maps a query ``q`` to a complete primitive:

- AL-DMP: :math:`\mathbf{q} \mapsto [L, \mathbf{g}, \mathbf{w}, \mathbf{v}]` by
  :func:`generalize_aldmp`: the forcing-term weights ``w`` per dimension (eq. 42) and the speed
  weights ``v`` by locally weighted regression, ``L`` and ``g`` as kernel-weighted averages
  (eqs. 44-45); start, initial tangent, duration and pause time the same way.
- DMP, for the paper's comparison: :math:`\mathbf{q} \mapsto [\tau, \mathbf{g}, \mathbf{w}]` by
  :func:`generalize_dmp`.

Fits with the primitives' ``"uniform"`` method share one phase grid and so one design matrix,
and eq. 42 reduces to the weighted average of the per-example weights
(:mod:`aldmp_torch.skills.lwr`); for fits with a design matrix per example, pass their Gram
matrices (``grams=``) to get the exact eq. 42 solution. ``method="linear"`` replaces the local
average by local-linear regression. Both primitives are generalized with the same kernel weights.

The generalized AL-DMP is integrated with Algorithm 1 (speed from the generalized ``v``), the DMP
with its Euler scheme, and each result is compared with the true trajectory by the mean squared
error along arc length (eq. 46): both paths are resampled at the same fractions ``s / L`` of their
own lengths (:func:`arc_length_mse`). The leave-one-out protocol of Sec. 5.2
(:func:`leave_one_out`) removes each *internal* demonstration (its query inside the convex hull of
the other queries, :func:`internal_queries`), generalizes at its query and measures that error.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import Tensor
from tqdm.auto import tqdm

from aldmp_torch.errors import ConfigError, TrajectoryProblem, check_on_error
from aldmp_torch.primitives import (
    ALDMPConfig,
    ALDMPParams,
    DMPConfig,
    DMPParams,
    amplitude_of,
    fit_aldmp,
    fit_dmp,
    rollout_aldmp,
    rollout_dmp,
    speed_profile,
)
from aldmp_torch.skills.lwr import (
    METHODS,
    as_query_tensor,
    gram_weighted_average,
    kernel_weights,
    regress,
)

__all__ = [
    "generalization_weights",
    "generalize_aldmp",
    "generalize_dmp",
    "reproduce_aldmp",
    "reproduce_dmp",
    "resample_arc_length",
    "arc_length_mse",
    "principal_subspace",
    "internal_queries",
    "LeaveOneOutResult",
    "leave_one_out",
]


# --------------------------------------------------------------------------------------------
# generalization G: q -> parameters (eq. 41)
# --------------------------------------------------------------------------------------------


def generalization_weights(
    params_train: ALDMPParams | DMPParams,
    queries_train: Any,
    query: Any,
    *,
    bandwidth: float | str | Tensor = "auto",
    k: int | None = None,
    factor: float = 1.5,
    exclude: Tensor | None = None,
    on_empty: str = "raise",
) -> tuple[Tensor, Tensor]:
    """Kernel weights of the training examples for each query (eq. 43), invalid fits excluded.

    Parameters
    ----------
    params_train : ALDMPParams or DMPParams
        Fitted training examples (n of them); those with ``valid`` False never get weight.
    queries_train : array-like, shape (n, m)
    query : array-like, shape (Q, m) or (m,)
    bandwidth, k, factor, on_empty
        See :func:`aldmp_torch.skills.lwr.kernel_weights`.
    exclude : bool Tensor, shape (Q, n) or (n,), optional
        Further examples to leave out (leave-one-out).

    Returns
    -------
    weights : Tensor, shape (Q, n)
    bandwidth : Tensor, shape (Q,)
    """
    like = params_train.weights
    q_train = as_query_tensor(queries_train, like, "queries_train")
    q = as_query_tensor(query, like, "query")
    n = params_train.batch_size
    if q_train.shape[0] != n:
        raise ConfigError(
            f"queries_train has {q_train.shape[0]} rows but params_train holds {n} examples"
        )
    invalid = ~params_train.valid.to(like.device)
    excl = invalid.expand(q.shape[0], n)
    if exclude is not None:
        excl = excl | torch.as_tensor(exclude, dtype=torch.bool, device=like.device)
    return kernel_weights(
        q, q_train, bandwidth, k=k, factor=factor, exclude=excl, on_empty=on_empty
    )


def _resolve_weights(
    params_train, queries_train, query, weights, options
) -> tuple[Tensor, Tensor, Tensor]:
    like = params_train.weights
    q_train = as_query_tensor(queries_train, like, "queries_train")
    q = as_query_tensor(query, like, "query")
    if weights is None:
        weights, _ = generalization_weights(params_train, q_train, q, **options)
    else:
        weights = torch.as_tensor(weights, dtype=like.dtype, device=like.device)
        if weights.shape != (q.shape[0], params_train.batch_size):
            raise ConfigError(
                f"weights must have shape ({q.shape[0]}, {params_train.batch_size}), "
                f"got {tuple(weights.shape)}"
            )
        invalid = ~params_train.valid.to(like.device)
        weights = torch.where(invalid[None, :], torch.zeros_like(weights), weights)
        if not bool((weights.sum(1) > 0).all()):
            raise ConfigError("every row of weights needs a positive weight on a valid example")
    return weights, q_train, q


def _weights_regression(
    name: str, values: Tensor, grams: Mapping[str, Tensor] | None, kw: Tensor, method: str, reg
) -> Tensor:
    """Eq. 42 for one weight array: Gram-weighted when ``grams[name]`` is given."""
    if grams is None or name not in grams:
        return reg(values)
    if method != "constant":
        raise ConfigError("per-example Gram matrices (grams=...) need method='constant'")
    g = torch.as_tensor(grams[name], dtype=values.dtype, device=values.device)
    return gram_weighted_average(values, g, kw)


def generalize_aldmp(
    params_train: ALDMPParams,
    queries_train: Any,
    query: Any,
    *,
    bandwidth: float | str | Tensor = "auto",
    k: int | None = None,
    factor: float = 1.5,
    method: str = "constant",
    rank_tol: float = 0.1,
    exclude: Tensor | None = None,
    on_empty: str = "raise",
    weights: Tensor | None = None,
    grams: Mapping[str, Tensor] | None = None,
) -> ALDMPParams:
    r"""Generalized AL-DMPs at new queries, :math:`G(\mathbf{q}) = [L, \mathbf{g}, \mathbf{w},
    \mathbf{v}]` (eqs. 41-45).

    Every parameter is regressed over the training examples with the same kernel weights:
    ``w`` (per dimension, eq. 42), ``v``, ``L`` and ``g`` (eqs. 44-45), the start ``y0``, the
    duration and the pause time. The initial state ``z0 = L y'(0)`` is rebuilt from the
    regressed initial tangent ``y'(0) = z0 / L`` and the regressed ``L``; the amplitude of the
    forcing term follows ``config.scaling`` from the regressed ``g``, ``y0`` and ``L``.

    Parameters
    ----------
    params_train : ALDMPParams
        AL-DMPs of the n training demonstrations (``"uniform"`` fits share the design matrix of
        eq. 42). Invalid ones are ignored.
    queries_train : array-like, shape (n, m)
        Query ``q_n`` of each demonstration.
    query : array-like, shape (Q, m) or (m,)
    bandwidth, k, factor, on_empty
        Kernel options, see :func:`aldmp_torch.skills.lwr.kernel_weights`.
    method : {"constant", "linear"}
        Local-constant (the paper's eqs. 42, 45) or local-linear regression.
    rank_tol : float
        Local-linear only: directions in which the weighted queries spread less than this
        fraction of the largest spread get no slope (:func:`~aldmp_torch.skills.lwr.local_linear`).
    exclude : bool Tensor, shape (Q, n) or (n,), optional
        Examples to leave out for each query.
    weights : Tensor, shape (Q, n), optional
        Precomputed kernel weights (then the kernel options are ignored).
    grams : mapping, optional
        For fits without a shared design matrix (e.g. the ``"adaptive"`` method): ``A_n^T A_n``
        of each example's design, ``{"weights": (n, N, N), "speed_weights": (n, M, M)}`` (either
        key may be left out). The weights are then the exact eq. 42 solution, the Gram-weighted
        average (:func:`~aldmp_torch.skills.lwr.gram_weighted_average`); ``method="constant"``
        only. Without it the (shared-design) kernel average is used.

    Returns
    -------
    ALDMPParams
        Q primitives, all valid, with the configuration of ``params_train``; dtype and device
        follow ``params_train``.
    """
    if method not in METHODS:
        raise ConfigError(f"skill.method must be one of {METHODS}, got {method!r}")
    options = dict(bandwidth=bandwidth, k=k, factor=factor, exclude=exclude, on_empty=on_empty)
    kw, q_train, q = _resolve_weights(params_train, queries_train, query, weights, options)
    p = params_train

    def reg(values: Tensor) -> Tensor:
        return regress(values, q_train, q, kw, method, rank_tol)

    length = reg(p.length)
    start = reg(p.start)
    goal = reg(p.goal)
    z0 = length[:, None] * reg(p.z0 / p.length[:, None])
    duration = reg(p.duration)
    pause = reg(p.pause_duration)
    n_q = q.shape[0]
    valid = torch.ones(n_q, dtype=torch.bool, device=p.valid.device)
    return ALDMPParams(
        weights=_weights_regression("weights", p.weights, grams, kw, method, reg),
        speed_weights=_weights_regression("speed_weights", p.speed_weights, grams, kw, method, reg),
        length=length,
        goal=goal,
        start=start,
        z0=z0,
        amplitude=amplitude_of(p.config.scaling, start, goal, length),
        duration=duration,
        pause_duration=pause,
        valid=valid,
        problems=[],
        config=p.config,
    )


def generalize_dmp(
    params_train: DMPParams,
    queries_train: Any,
    query: Any,
    *,
    bandwidth: float | str | Tensor = "auto",
    k: int | None = None,
    factor: float = 1.5,
    method: str = "constant",
    rank_tol: float = 0.1,
    exclude: Tensor | None = None,
    on_empty: str = "raise",
    weights: Tensor | None = None,
    grams: Mapping[str, Tensor] | None = None,
) -> DMPParams:
    r"""Generalized standard DMPs at new queries, :math:`\mathbf{q} \mapsto [\tau, \mathbf{g},
    \mathbf{w}]`.

    The same regression as :func:`generalize_aldmp` applied to the time-parametrised DMP
    parameters: ``w`` (eq. 42 with the time-phase design), ``tau`` and ``g`` as weighted averages,
    and the start, path length and initial velocity ``y_dot(0) = z0 / tau`` the same way
    (``z0 = tau y_dot(0)`` is rebuilt from the regressed values).

    Parameters
    ----------
    params_train : DMPParams
    queries_train, query, bandwidth, k, factor, method, rank_tol, exclude, on_empty, weights
        As in :func:`generalize_aldmp`.
    grams : mapping, optional
        ``{"weights": (n, N, N)}``, as in :func:`generalize_aldmp`.

    Returns
    -------
    DMPParams
        Q primitives, all valid.
    """
    if method not in METHODS:
        raise ConfigError(f"skill.method must be one of {METHODS}, got {method!r}")
    options = dict(bandwidth=bandwidth, k=k, factor=factor, exclude=exclude, on_empty=on_empty)
    kw, q_train, q = _resolve_weights(params_train, queries_train, query, weights, options)
    p = params_train

    def reg(values: Tensor) -> Tensor:
        return regress(values, q_train, q, kw, method, rank_tol)

    tau = reg(p.tau)
    start = reg(p.start)
    goal = reg(p.goal)
    length = reg(p.length)
    z0 = tau[:, None] * reg(p.z0 / p.tau[:, None])
    valid = torch.ones(q.shape[0], dtype=torch.bool, device=p.valid.device)
    return DMPParams(
        weights=_weights_regression("weights", p.weights, grams, kw, method, reg),
        goal=goal,
        start=start,
        z0=z0,
        tau=tau,
        amplitude=amplitude_of(p.config.scaling, start, goal, length),
        length=length,
        valid=valid,
        problems=[],
        config=p.config,
    )


# --------------------------------------------------------------------------------------------
# reproduction and the error along arc length (eq. 46)
# --------------------------------------------------------------------------------------------


def reproduce_aldmp(
    params: ALDMPParams, steps: int = 1000, min_speed: float = 0.05, max_speed: float = 10.0
):
    """Integrate AL-DMPs with Algorithm 1, speed from their speed weights ``v`` (eq. 27).

    Parameters
    ----------
    params : ALDMPParams
    steps : int
        Time step ``dt = duration / steps``, i.e. about ``steps`` servo cycles a movement.
    min_speed, max_speed : float
        The speed of eq. 27 is clipped to ``[min_speed, max_speed] x L / T`` (the mean speed of
        the movement). A generalized speed profile is a regression, not the fit of one movement:
        it may dip to zero or below, and profiles fitted across pauses can spike to thousands of
        times the mean speed. By eqs. 37-39 the speed scales all derivatives alike, so the clip
        changes only the timing, never the path: it bounds the integration to at most
        ``steps / min_speed`` steps and every Euler step to at most ``max_speed L / steps`` of arc
        length. (Point-to-point movements peak near twice their mean speed, e.g. 1.875 for
        minimum jerk, so the default 10 touches only pathological profiles.)

    Returns
    -------
    aldmp_torch.primitives.Rollout
    """
    if int(steps) < 2:
        raise ConfigError(f"skill.steps must be >= 2, got {steps}")
    if not 0.0 < float(min_speed) <= 1.0:
        raise ConfigError(f"skill.min_speed must lie in (0, 1], got {min_speed}")
    if not float(max_speed) >= 1.0:
        raise ConfigError(f"skill.max_speed must be >= 1, got {max_speed}")
    duration = torch.nan_to_num(params.duration, nan=1.0).clamp_min(1e-12)
    mean_speed = torch.nan_to_num(params.length / duration, nan=1.0).clamp_min(1e-300)
    lo, hi = float(min_speed) * mean_speed, float(max_speed) * mean_speed
    cfg = params.config

    def speed(phase: Tensor) -> Tensor:
        v = speed_profile(phase, params.speed_weights, cfg.alpha_x, cfg.basis, cfg.basis_options)
        return torch.minimum(torch.maximum(v, lo), hi)

    max_steps = int(np.ceil(1.1 * int(steps) / float(min_speed))) + 10
    return rollout_aldmp(
        params, duration / int(steps), speed=speed, min_speed=float(min_speed), max_steps=max_steps
    )


def reproduce_dmp(params: DMPParams, steps: int = 1000):
    """Integrate DMPs over their duration ``tau`` with ``dt = tau / steps``."""
    if int(steps) < 2:
        raise ConfigError(f"skill.steps must be >= 2, got {steps}")
    tau = torch.nan_to_num(params.tau, nan=1.0).clamp_min(1e-12)
    return rollout_dmp(params, tau / int(steps))


def resample_arc_length(
    positions: Tensor, lengths: Tensor | None = None, n_samples: int = 200
) -> Tensor:
    """Resample paths at ``n_samples`` fractions ``s / L`` uniform in ``[0, 1]``.

    The arc length is the cumulative chord length of the polyline through the samples (exact
    for the piecewise-linear interpolant); stationary samples add no length and do not distort
    the resampling.

    Parameters
    ----------
    positions : Tensor, shape (B, K, d)
    lengths : Tensor, shape (B,), optional
        Valid samples of each path (padding ignored).
    n_samples : int

    Returns
    -------
    Tensor, shape (B, n_samples, d)
        ``out[b, j] = y_b(s = j / (n_samples - 1) * L_b)``. A path that never moves gives its
        first sample everywhere.
    """
    if int(n_samples) < 2:
        raise ConfigError(f"n_samples must be >= 2, got {n_samples}")
    b, k, d = positions.shape
    dev = positions.device
    if lengths is None:
        lengths = torch.full((b,), k, dtype=torch.long, device=dev)
    lengths = torch.as_tensor(lengths, device=dev).to(torch.long)
    chords = torch.linalg.vector_norm(positions[:, 1:] - positions[:, :-1], dim=-1)
    pair = torch.arange(1, k, device=dev)[None, :] < lengths[:, None]
    chords = torch.where(pair, chords, torch.zeros_like(chords))
    s = torch.cat([torch.zeros_like(chords[:, :1]), torch.cumsum(chords, dim=1)], dim=1)
    total = s[:, -1]
    u = torch.linspace(0.0, 1.0, int(n_samples), dtype=positions.dtype, device=dev)
    targets = u[None, :] * total[:, None]
    idx = torch.searchsorted(s.contiguous(), targets.contiguous(), right=True) - 1
    hi = (lengths - 2).clamp_min(0)[:, None]
    idx = torch.minimum(idx.clamp_min(0), hi)
    s0, s1 = s.gather(1, idx), s.gather(1, (idx + 1).clamp_max(k - 1))
    frac = ((targets - s0) / (s1 - s0).clamp_min(torch.finfo(s.dtype).tiny)).clamp(0.0, 1.0)
    gi = idx[..., None].expand(-1, -1, d)
    y0 = positions.gather(1, gi)
    y1 = positions.gather(1, (gi + 1).clamp_max(k - 1))
    return y0 + frac[..., None] * (y1 - y0)


def arc_length_mse(
    positions: Tensor,
    reference: Tensor,
    lengths: Tensor | None = None,
    reference_lengths: Tensor | None = None,
    n_samples: int = 200,
) -> Tensor:
    r"""Mean squared error along arc length between paths and reference paths (eq. 46).

    .. math:: \text{MSE} = \frac{1}{K} \sum_{k=1}^K \lVert \mathbf{y}(s_k) - \mathbf{y}^*(s^*_k)
        \rVert^2, \qquad s_k / L = s^*_k / L^* = \frac{k - 1}{K - 1}

    Both are resampled at the same fractions of their own length, so the error measures the
    spatial course only, independent of timing. The paper takes ``K`` = number of integration
    steps; with uniform resampling the sum is a Riemann sum of the same integral and hardly
    depends on ``K`` once it is large.

    Parameters
    ----------
    positions : Tensor, shape (B, T, d)
        Generalized (reproduced) paths.
    reference : Tensor, shape (B, K, d)
        True paths.
    lengths, reference_lengths : Tensor, shape (B,), optional
        Valid samples of each.
    n_samples : int

    Returns
    -------
    Tensor, shape (B,)
    """
    a = resample_arc_length(positions, lengths, n_samples)
    b = resample_arc_length(reference.to(positions.dtype), reference_lengths, n_samples)
    return ((a - b) ** 2).sum(-1).mean(-1)


# --------------------------------------------------------------------------------------------
# internal queries and leave-one-out (Sec. 5.2)
# --------------------------------------------------------------------------------------------


def principal_subspace(
    queries: np.ndarray, rank_tol: float = 0.1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Affine subspace spanned by the queries, ignoring thin directions.

    Directions whose singular value (of the centred queries) is below ``rank_tol`` times the
    largest are treated as noise: goal positions measured on a table top or a wall are 3-D
    numbers with a small spread across the plane, and a convex hull in 3-D would call a query
    internal or not by that spread alone.

    Parameters
    ----------
    queries : array, shape (n, m)
    rank_tol : float
        Relative singular-value threshold in ``[0, 1)``.

    Returns
    -------
    coords : array, shape (n, r)
        Coordinates of the queries in the subspace (``r`` >= 1 unless all queries coincide).
    mean : array, shape (m,)
    basis : array, shape (r, m)
        Orthonormal directions (principal axes, largest spread first).
    """
    q = np.asarray(queries, dtype=np.float64)
    mean = q.mean(axis=0)
    c = q - mean
    if len(q) < 2:
        return np.zeros((len(q), 0)), mean, np.zeros((0, q.shape[1]))
    _, sv, vt = np.linalg.svd(c, full_matrices=False)
    if sv.size == 0 or sv[0] <= 0:
        return np.zeros((len(q), 0)), mean, np.zeros((0, q.shape[1]))
    r = int(np.sum(sv > float(rank_tol) * sv[0]))
    basis = vt[:r]
    return c @ basis.T, mean, basis


def internal_queries(
    queries: Any,
    valid: Any | None = None,
    *,
    rank_tol: float = 0.1,
    tol: float = 1e-6,
) -> np.ndarray:
    """Which queries lie strictly inside the convex hull of the *other* (valid) queries.

    Computed in the principal subspace of the valid queries (:func:`principal_subspace`). In one
    dimension "inside" means strictly between the smallest and largest other query; otherwise
    every facet of ``scipy.spatial.ConvexHull(others)`` must have the query on its inner side by
    more than ``tol`` times the spread of the queries. Points on the hull boundary (e.g. the
    edge of a grid of goals) are *not* internal: generalizing there would extrapolate on one
    side, which the paper's protocol avoids by testing "query points inside the training space".

    Parameters
    ----------
    queries : array-like, shape (n, m)
    valid : bool array-like, shape (n,), optional
        Invalid examples are neither tested nor part of any hull.
    rank_tol : float
        See :func:`principal_subspace`.
    tol : float
        Margin, relative to the largest standard deviation of the queries.

    Returns
    -------
    bool array, shape (n,)
    """
    from scipy.spatial import ConvexHull, QhullError

    q = np.asarray(queries.cpu() if isinstance(queries, Tensor) else queries, dtype=np.float64)
    n = len(q)
    ok = np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool).copy()
    out = np.zeros(n, dtype=bool)
    idx = np.flatnonzero(ok)
    if len(idx) < 2:
        return out
    coords, _, _ = principal_subspace(q[idx], rank_tol)
    r = coords.shape[1]
    if r == 0:
        return out
    margin = float(tol) * float(coords.std(axis=0).max())
    for j, i in enumerate(idx):
        others = np.delete(coords, j, axis=0)
        if r == 1:
            lo, hi = others[:, 0].min(), others[:, 0].max()
            out[i] = bool(lo + margin < coords[j, 0] < hi - margin)
            continue
        if len(others) < r + 1:
            continue
        try:
            hull = ConvexHull(others)
        except QhullError:
            continue  # the others are degenerate in this subspace: no interior
        side = hull.equations[:, :-1] @ coords[j] + hull.equations[:, -1]
        out[i] = bool(np.all(side < -margin))
    return out


@dataclass
class LeaveOneOutResult:
    """Results of the leave-one-out generalization of Sec. 5.2.

    Attributes
    ----------
    index : array, shape (Q,)
        Positions (in the data) of the held-out internal demonstrations.
    queries : array, shape (Q, m)
    mse_aldmp, mse_dmp : array, shape (Q,)
        Eq. 46 for the generalized AL-DMP and DMP against the held-out demonstration.
    paths_aldmp, paths_dmp, paths_true : Tensor, shape (Q, n_eval, d)
        The three paths resampled at uniform fractions of their arc length.
    weights : Tensor, shape (Q, n)
        Kernel weights used for each held-out query (zero for the held-out one).
    bandwidth : Tensor, shape (Q,)
    internal : bool array, shape (n,)
    problems : list of TrajectoryProblem
        Demonstrations whose fit failed (skipped, never held out nor used).
    """

    index: np.ndarray
    queries: np.ndarray
    mse_aldmp: np.ndarray
    mse_dmp: np.ndarray
    paths_aldmp: Tensor
    paths_dmp: Tensor
    paths_true: Tensor
    weights: Tensor
    bandwidth: Tensor
    internal: np.ndarray
    problems: list[TrajectoryProblem] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.index)


def leave_one_out(
    positions: Tensor,
    queries: Any,
    timestamps: Tensor | None = None,
    lengths: Tensor | None = None,
    *,
    aldmp_config: ALDMPConfig | None = None,
    dmp_config: DMPConfig | None = None,
    bandwidth: float | str = "auto",
    k: int | None = None,
    factor: float = 1.5,
    method: str = "constant",
    on_empty: str = "raise",
    internal_only: bool = True,
    rank_tol: float = 0.1,
    steps: int = 1000,
    min_speed: float = 0.05,
    max_speed: float = 10.0,
    n_eval: int = 200,
    chunk_size: int = 32,
    dt: float = 1.0,
    on_error: str = "raise",
    ids: Sequence[str] | None = None,
    progress: bool = True,
) -> LeaveOneOutResult:
    """Leave-one-out generalization with AL-DMPs and DMPs (Sec. 5.2).

    Every demonstration is fitted once (the fits are per-trajectory, so removing one
    demonstration leaves the others' parameters unchanged). For each internal demonstration the
    kernel weights are computed with it excluded, both primitives are generalized at its query
    with those same weights, integrated (Algorithm 1 for the AL-DMP) and compared with it by
    eq. 46. Queries are processed in batches of ``chunk_size``.

    Parameters
    ----------
    positions : Tensor, shape (n, K, d)
    queries : array-like, shape (n, m)
    timestamps : Tensor, shape (n, K), optional
    lengths : Tensor, shape (n,), optional
    aldmp_config, dmp_config : optional
        Fit options of the two primitives (``"uniform"`` method for the shared design).
    bandwidth, k, factor, method, on_empty
        Generalization options (:func:`generalize_aldmp`).
    internal_only : bool
        Test only internal queries (the paper's protocol); False tests every demonstration.
    rank_tol : float
        Thin-direction threshold of :func:`principal_subspace` (internal queries) and of the
        local-linear slope.
    steps : int
        Integration steps per movement (:func:`reproduce_aldmp`).
    min_speed, max_speed : float
        Speed clip of :func:`reproduce_aldmp` (timing only).
    n_eval : int
        Samples along arc length for eq. 46.
    chunk_size : int
        Queries generalized and integrated together.
    dt : float
        Time step when ``timestamps`` is None.
    on_error : {"raise", "skip"}
        Policy for demonstrations that cannot be fitted; skipped ones are listed in
        ``result.problems``.
    ids : sequence of str, optional
        Trajectory ids, used to name skipped demonstrations.
    progress : bool
        Show a progress bar over the held-out queries.

    Returns
    -------
    LeaveOneOutResult
    """
    check_on_error(on_error)
    if int(chunk_size) < 1:
        raise ConfigError(f"skill.chunk_size must be >= 1, got {chunk_size}")
    positions = torch.as_tensor(positions)
    aldmp = fit_aldmp(positions, timestamps, lengths, aldmp_config, dt=dt, on_error=on_error)
    dmp = fit_dmp(positions, timestamps, lengths, dmp_config, dt=dt, on_error=on_error)
    valid = (aldmp.valid & dmp.valid).cpu().numpy()
    problems = _merge_problems(aldmp.problems, dmp.problems, ids)
    q_all = as_query_tensor(queries, aldmp.weights, "queries")
    n = positions.shape[0]
    if q_all.shape[0] != n:
        raise ConfigError(f"{q_all.shape[0]} queries for {n} demonstrations")
    if internal_only:
        internal = internal_queries(q_all.cpu().numpy(), valid, rank_tol=rank_tol)
    else:
        internal = valid.copy()
    test = np.flatnonzero(internal)
    dev = aldmp.weights.device
    if lengths is None:
        lengths = torch.full((n,), positions.shape[1], dtype=torch.long, device=positions.device)
    lengths = torch.as_tensor(lengths).to(torch.long)
    valid_t = torch.as_tensor(valid, device=dev)
    aldmp_ok = dataclasses.replace(aldmp, valid=valid_t)
    dmp_ok = dataclasses.replace(dmp, valid=valid_t)
    out: dict[str, list] = {k_: [] for k_ in ("mse_a", "mse_d", "pa", "pd", "pt", "w", "h")}
    bar = tqdm(total=len(test), desc="leave-one-out", unit="query", disable=not progress)
    for start in range(0, len(test), int(chunk_size)):
        idx = torch.as_tensor(test[start : start + int(chunk_size)], device=dev)
        excl = torch.zeros(len(idx), n, dtype=torch.bool, device=dev)
        excl[torch.arange(len(idx), device=dev), idx] = True
        w, h = generalization_weights(
            aldmp_ok,
            q_all,
            q_all[idx],
            bandwidth=bandwidth,
            k=k,
            factor=factor,
            exclude=excl,
            on_empty=on_empty,
        )
        opts = dict(method=method, rank_tol=rank_tol, weights=w)
        gen_a = generalize_aldmp(aldmp_ok, q_all, q_all[idx], **opts)
        gen_d = generalize_dmp(dmp_ok, q_all, q_all[idx], **opts)
        roll_a = reproduce_aldmp(gen_a, steps, min_speed, max_speed)
        roll_d = reproduce_dmp(gen_d, steps)
        true_pos = positions[idx.to(positions.device)].to(aldmp.weights.dtype).to(dev)
        true_len = lengths[idx.to(lengths.device)].to(dev)
        pa = resample_arc_length(roll_a.positions, roll_a.lengths, n_eval)
        pd = resample_arc_length(roll_d.positions, roll_d.lengths, n_eval)
        pt = resample_arc_length(true_pos, true_len, n_eval)
        out["mse_a"].append(((pa - pt) ** 2).sum(-1).mean(-1))
        out["mse_d"].append(((pd - pt) ** 2).sum(-1).mean(-1))
        for key, val in (("pa", pa), ("pd", pd), ("pt", pt), ("w", w), ("h", h)):
            out[key].append(val)
        bar.update(len(idx))
    bar.close()
    d = positions.shape[2]
    dtype = aldmp.weights.dtype

    def cat(key: str, shape: tuple[int, ...]) -> Tensor:
        if out[key]:
            return torch.cat(out[key])
        return torch.zeros(shape, dtype=dtype, device=dev)

    return LeaveOneOutResult(
        index=test,
        queries=q_all[torch.as_tensor(test, dtype=torch.long, device=dev)].cpu().numpy(),
        mse_aldmp=cat("mse_a", (0,)).cpu().numpy(),
        mse_dmp=cat("mse_d", (0,)).cpu().numpy(),
        paths_aldmp=cat("pa", (0, n_eval, d)),
        paths_dmp=cat("pd", (0, n_eval, d)),
        paths_true=cat("pt", (0, n_eval, d)),
        weights=cat("w", (0, n)),
        bandwidth=cat("h", (0,)),
        internal=internal,
        problems=problems,
    )


def _merge_problems(
    a: list[TrajectoryProblem], b: list[TrajectoryProblem], ids: Sequence[str] | None
) -> list[TrajectoryProblem]:
    """Union of the problems of both fits (one record per trajectory and reason), with ids."""
    seen: set[tuple[int | None, str]] = set()
    merged: list[TrajectoryProblem] = []
    for p in [*a, *b]:
        key = (p.index, p.reason)
        if key in seen:
            continue
        seen.add(key)
        if ids is not None and p.index is not None and p.trajectory_id is None:
            p = dataclasses.replace(p, trajectory_id=str(ids[p.index]))
        merged.append(p)
    return sorted(merged, key=lambda p: p.index if p.index is not None else -1)
