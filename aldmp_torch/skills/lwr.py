r"""Locally weighted regression over query points (Section 5, eqs. 42-45).

The generalization function of the paper maps a query :math:`\mathbf{q} \in \mathbb{R}^m` to the
parameters of a movement primitive (eq. 41). Every parameter is estimated by locally weighted
regression (LWR) over the training examples :math:`(\mathbf{q}_n, \theta_n)`, with the tricube
kernel (eq. 43) of the Euclidean query distance as weight:

.. math::

    K_{qn} = K(\lVert \mathbf{q} - \mathbf{q}_n \rVert), \qquad
    K(d) = (1 - |d/h|^3)^3 \ \text{for}\ |d/h| < 1, \ 0 \ \text{otherwise}.

Two estimators are provided, both batched over queries (``Q`` queries at once):

``"constant"`` (the paper, default)
    Eq. 42 fits one parameter vector per query, :math:`\min_b \sum_n K_{qn} \lVert A b - f_n
    \rVert^2`. With the shared design matrix :math:`A` that uniform resampling along the phase
    gives every example, its minimiser is the kernel-weighted average of the per-example least
    squares solutions, :math:`b = \sum_n K_{qn} b_n / \sum_n K_{qn}`, the same form as eqs. 44-45
    for :math:`L` and :math:`\mathbf{g}` (:func:`kernel_average`). The general form with a design
    matrix per example, :math:`b = (\sum_n K_{qn} A_n^T A_n)^{-1} \sum_n K_{qn} A_n^T f_n`, is
    :func:`locally_weighted_lstsq` (stacked rows) or, from the per-example solutions and Gram
    matrices, :func:`gram_weighted_average`.
``"linear"``
    Local-linear regression: the parameters are modelled as :math:`b + B(\mathbf{q}_n -
    \mathbf{q})` near the query and :math:`b` is returned (:func:`local_linear`). It reproduces
    parameter fields that are linear in the query exactly and has no first-order bias at the edge
    of the data, at the price of a larger variance where few examples carry weight. Directions in
    which the weighted examples barely spread get no slope (``rank_tol``).

Bandwidth
---------
``bandwidth="auto"`` (:func:`knn_bandwidth`) sets, for every query separately,
:math:`h_q = \text{factor} \cdot d_{(k)}(\mathbf{q})`, the distance from the query to its
``k``-th nearest usable example times ``factor``. The defaults, ``k = 2(m + 1)`` and
``factor = 1.5``, depend only on the query dimension ``m``: ``m + 1`` examples are the fewest that
determine a local-linear fit, twice that many leaves the fit overdetermined, and the factor keeps
the ``k``-th example at a kernel weight of :math:`(1 - 1.5^{-3})^3 \approx 0.35` instead of zero,
so that at least ``k`` examples always carry weight, wherever the query lies. A number instead of
``"auto"`` is a fixed bandwidth in query units, as in the paper.

A fixed bandwidth can leave a query with no example inside the kernel support. Then
``on_empty="raise"`` raises :class:`QueryOutsideSupportError` naming the queries, and
``on_empty="widen"`` replaces the bandwidth of those queries (and only those) by the automatic one.
No estimator ever divides by a zero kernel sum, so no result is NaN.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import torch
from torch import Tensor

from aldmp_torch.errors import ALDMPError, ConfigError

__all__ = [
    "QueryOutsideSupportError",
    "tricube",
    "tricube_kernel",
    "query_distances",
    "default_k",
    "knn_bandwidth",
    "kernel_weights",
    "kernel_average",
    "local_linear",
    "locally_weighted_lstsq",
    "gram_weighted_average",
    "regress",
    "as_query_tensor",
    "LocallyWeightedRegression",
]

Method = Literal["constant", "linear"]
METHODS = ("constant", "linear")
ON_EMPTY = ("raise", "widen")


class QueryOutsideSupportError(ALDMPError, ValueError):
    """No training example lies inside the kernel support of one or more queries.

    Attributes
    ----------
    indices : list of int
        0-based positions of the offending queries in the query batch.
    """

    def __init__(self, message: str, indices: Sequence[int]):
        self.indices = list(indices)
        super().__init__(message)


def tricube(u: Tensor) -> Tensor:
    r"""Tricube kernel of a scaled distance (eq. 43).

    .. math:: K(u) = (1 - |u|^3)^3 \ \text{if}\ |u| < 1, \ 0 \ \text{otherwise}

    :math:`K(0) = 1`, the support is :math:`|u| < 1`, and the first and second derivatives are
    continuous everywhere (both vanish at :math:`|u| = 1`).

    Parameters
    ----------
    u : Tensor, shape (...)
        Distance divided by the bandwidth, ``d / h``.

    Returns
    -------
    Tensor, shape (...)
        Kernel values in ``[0, 1]``, same dtype and device as ``u``.
    """
    a = torch.clamp(1.0 - torch.abs(u) ** 3, min=0.0)
    return a**3


def tricube_kernel(distances: Tensor, bandwidth: Tensor | float) -> Tensor:
    """Tricube weights ``K(d)`` for distances ``d`` and bandwidth ``h`` (eq. 43).

    Parameters
    ----------
    distances : Tensor, shape (Q, n)
        Non-negative query-to-example distances.
    bandwidth : float or Tensor, shape (Q,) or broadcastable to (Q, n)
        Positive bandwidth ``h``; a tensor of shape (Q,) gives one bandwidth a query.

    Returns
    -------
    Tensor, shape (Q, n)
    """
    h = torch.as_tensor(bandwidth, dtype=distances.dtype, device=distances.device)
    if h.ndim == 1 and distances.ndim == 2:
        h = h[:, None]
    return tricube(distances / h)


def query_distances(queries: Tensor, examples: Tensor) -> Tensor:
    """Euclidean distances between query points and example queries.

    Parameters
    ----------
    queries : Tensor, shape (Q, m)
    examples : Tensor, shape (n, m)

    Returns
    -------
    Tensor, shape (Q, n)
        ``d(q, q_n) = ||q - q_n||`` (computed from differences, exact also in float32).
    """
    if queries.ndim != 2 or examples.ndim != 2 or queries.shape[1] != examples.shape[1]:
        raise ConfigError(
            f"queries must be (Q, m) and example queries (n, m) with the same m; got "
            f"{tuple(queries.shape)} and {tuple(examples.shape)}"
        )
    return torch.linalg.vector_norm(queries[:, None, :] - examples[None, :, :], dim=-1)


def default_k(query_dim: int) -> int:
    """Number of neighbours used by the automatic bandwidth: ``2 (m + 1)``."""
    return 2 * (int(query_dim) + 1)


def knn_bandwidth(
    distances: Tensor,
    k: int,
    factor: float = 1.5,
    exclude: Tensor | None = None,
) -> Tensor:
    """Per-query bandwidth ``factor`` x distance to the ``k``-th nearest usable example.

    With ``factor > 1`` at least ``min(k, n_usable)`` examples get a positive tricube weight. When
    fewer than ``k`` examples are usable, the farthest usable one sets the scale. When the
    ``k``-th distance is zero (duplicated queries), the nearest positive distance is used; when
    every usable example sits exactly at the query, the bandwidth is 1 (any positive value gives
    all of them weight 1).

    Parameters
    ----------
    distances : Tensor, shape (Q, n)
    k : int
        Neighbour rank, ``k >= 1``.
    factor : float
        Multiplier, ``> 1`` so that the ``k``-th neighbour keeps a positive weight.
    exclude : bool Tensor, shape (Q, n), optional
        True where an example must not be used for a query (leave-one-out, invalid examples).

    Returns
    -------
    Tensor, shape (Q,)
        Positive bandwidths; the rows of queries without any usable example are 1 (their kernel
        sum is zero whatever the bandwidth, which :func:`kernel_weights` reports).
    """
    if int(k) < 1:
        raise ConfigError(f"skill.bandwidth_k must be >= 1, got {k}")
    if not float(factor) > 1.0:
        raise ConfigError(
            f"skill.bandwidth_factor must be > 1 (the k-th neighbour gets weight 0 at factor 1), "
            f"got {factor}"
        )
    d = distances
    inf = torch.tensor(float("inf"), dtype=d.dtype, device=d.device)
    if exclude is not None:
        d = torch.where(exclude, inf, d)
    n_usable = torch.isfinite(d).sum(dim=1)
    sorted_d, _ = torch.sort(d, dim=1)
    kk = torch.clamp(torch.clamp(n_usable, max=int(k)) - 1, min=0)
    dk = sorted_d.gather(1, kk[:, None])[:, 0]
    positive = torch.where(d > 0, d, inf).min(dim=1).values
    dk = torch.where((dk > 0) & torch.isfinite(dk), dk, positive)
    dk = torch.where(torch.isfinite(dk) & (dk > 0), dk, torch.ones_like(dk))
    return float(factor) * dk


def kernel_weights(
    queries: Tensor,
    examples: Tensor,
    bandwidth: float | str | Tensor = "auto",
    *,
    k: int | None = None,
    factor: float = 1.5,
    exclude: Tensor | None = None,
    on_empty: str = "raise",
) -> tuple[Tensor, Tensor]:
    """Tricube kernel weights of every example for every query (eq. 43).

    Parameters
    ----------
    queries : Tensor, shape (Q, m)
    examples : Tensor, shape (n, m)
        Queries of the training examples, ``q_n``.
    bandwidth : "auto", float or Tensor, shape (Q,)
        ``"auto"``: :func:`knn_bandwidth` per query; a number or tensor: fixed bandwidth(s).
    k : int, optional
        Neighbour rank of the automatic bandwidth; default :func:`default_k` of ``m``.
    factor : float
        Multiplier of the automatic bandwidth.
    exclude : bool Tensor, shape (Q, n) or (n,), optional
        Examples not to use (weight exactly 0): held-out or invalid examples.
    on_empty : {"raise", "widen"}
        What to do for a query whose kernel support holds no usable example (only possible with
        a fixed bandwidth): raise :class:`QueryOutsideSupportError`, or use the automatic
        bandwidth for that query.

    Returns
    -------
    weights : Tensor, shape (Q, n)
        Non-negative weights; every row has a positive sum.
    bandwidth : Tensor, shape (Q,)
        Bandwidth used for each query.

    Raises
    ------
    QueryOutsideSupportError
        A query has no usable example in its support (``on_empty="raise"``), or no example is
        usable at all.
    """
    if on_empty not in ON_EMPTY:
        raise ConfigError(f"skill.on_empty must be one of {ON_EMPTY}, got {on_empty!r}")
    dist = query_distances(queries, examples)
    n_q, n_ex = dist.shape
    if exclude is not None:
        exclude = torch.as_tensor(exclude, dtype=torch.bool, device=dist.device)
        exclude = exclude.expand(n_q, n_ex)
    usable = torch.ones_like(dist, dtype=torch.bool) if exclude is None else ~exclude
    no_example = ~usable.any(dim=1)
    if bool(no_example.any()):
        bad = torch.nonzero(no_example)[:, 0].tolist()
        raise QueryOutsideSupportError(
            f"queries {bad[:10]}{' ...' if len(bad) > 10 else ''} have no usable training example "
            f"(all {n_ex} are excluded or invalid); provide more demonstrations.",
            bad,
        )
    kk = default_k(queries.shape[1]) if k is None else int(k)
    if isinstance(bandwidth, str):
        if bandwidth != "auto":
            raise ConfigError(
                f"skill.bandwidth must be 'auto' or a positive number, got {bandwidth!r}"
            )
        h = knn_bandwidth(dist, kk, factor, exclude)
    else:
        h = torch.as_tensor(bandwidth, dtype=dist.dtype, device=dist.device).expand(n_q).clone()
        if not bool((h > 0).all()) or not bool(torch.isfinite(h).all()):
            raise ConfigError(f"skill.bandwidth must be positive and finite, got {bandwidth}")
    w = tricube_kernel(dist, h)
    if exclude is not None:
        w = torch.where(exclude, torch.zeros_like(w), w)
    empty = w.sum(dim=1) <= 0
    if bool(empty.any()):
        bad = torch.nonzero(empty)[:, 0].tolist()
        if on_empty == "raise":
            nearest = torch.where(usable, dist, torch.full_like(dist, float("inf"))).min(dim=1)
            lines = [
                f"query {i} at {np.round(queries[i].detach().cpu().numpy(), 6).tolist()}: nearest "
                f"example {int(nearest.indices[i])} at distance {float(nearest.values[i]):.6g} "
                f">= bandwidth {float(h[i]):.6g}"
                for i in bad[:10]
            ]
            raise QueryOutsideSupportError(
                f"{len(bad)} quer{'y lies' if len(bad) == 1 else 'ies lie'} outside the kernel "
                "support of every training example:\n  " + "\n  ".join(lines) + "\nUse a larger "
                "bandwidth, bandwidth='auto', or on_empty='widen'.",
                bad,
            )
        h_auto = knn_bandwidth(dist, kk, factor, exclude)
        h = torch.where(empty, torch.maximum(h, h_auto), h)
        w = tricube_kernel(dist, h)
        if exclude is not None:
            w = torch.where(exclude, torch.zeros_like(w), w)
    return w, h


def _zero_invalid(values: Tensor, weights: Tensor) -> Tensor:
    """Replace values of examples that no query uses by 0 (so that 0 x NaN never enters a sum)."""
    used = (weights > 0).any(dim=0)
    shape = (-1,) + (1,) * (values.ndim - 1)
    return torch.where(used.reshape(shape), values, torch.zeros_like(values))


def kernel_average(values: Tensor, weights: Tensor) -> Tensor:
    r"""Kernel-weighted average over examples (eqs. 44-45, and eq. 42 with a shared design).

    .. math:: \theta(\mathbf{q}) = \sum_n K_{qn} \theta_n \Big/ \sum_n K_{qn}

    Parameters
    ----------
    values : Tensor, shape (n, ...)
        One parameter array per example. Rows with zero weight for every query may hold NaN.
    weights : Tensor, shape (Q, n)
        Kernel weights with positive row sums (:func:`kernel_weights`).

    Returns
    -------
    Tensor, shape (Q, ...)
    """
    values = _zero_invalid(values, weights)
    flat = values.reshape(values.shape[0], -1)
    out = (weights @ flat) / weights.sum(dim=1, keepdim=True)
    return out.reshape((weights.shape[0],) + tuple(values.shape[1:]))


def local_linear(
    values: Tensor,
    examples: Tensor,
    queries: Tensor,
    weights: Tensor,
    rank_tol: float = 0.1,
) -> Tensor:
    r"""Local-linear kernel regression over examples.

    For each query solves
    :math:`\min_{b, B} \sum_n K_{qn} \lVert b + B (\mathbf{q}_n - \mathbf{q}) - \theta_n \rVert^2`
    and returns :math:`b`. With a shared design matrix this is also the minimiser of eq. 42 with a
    locally linear parameter model (the Gram matrix ``A^T A`` cancels).

    The slope is estimated only along the directions in which the weighted examples actually
    spread: principal directions of their weighted covariance whose standard deviation is below
    ``rank_tol`` times the largest one are dropped (a truncated pseudo-inverse), and along those
    the estimate is the kernel average. Without this, examples that lie almost on a line, or
    query points measured in 3-D on a plane with millimetres of scatter across it, give slopes
    fitted to noise that extrapolate wildly.

    Parameters
    ----------
    values : Tensor, shape (n, ...)
    examples : Tensor, shape (n, m)
    queries : Tensor, shape (Q, m)
    weights : Tensor, shape (Q, n)
    rank_tol : float
        Relative spread below which a direction gets no slope, in ``[0, 1)``.

    Returns
    -------
    Tensor, shape (Q, ...)
        Computed in float64, returned in the dtype of ``values``.
    """
    if not 0.0 <= float(rank_tol) < 1.0:
        raise ConfigError(f"skill.rank_tol must lie in [0, 1), got {rank_tol}")
    out_dtype = values.dtype
    values = _zero_invalid(values, weights).to(torch.float64)
    examples, queries, weights = (t.to(torch.float64) for t in (examples, queries, weights))
    flat = values.reshape(values.shape[0], -1)
    n_q, m = queries.shape
    wn = weights / weights.sum(dim=1, keepdim=True)  # (Q, n), rows sum to 1
    offsets = examples[None, :, :] - queries[:, None, :]  # (Q, n, m)
    # Centre the offsets at their weighted mean: the intercept then decouples from the slope.
    mean_off = torch.einsum("qn,qnm->qm", wn, offsets)
    centred = offsets - mean_off[:, None, :]
    cov = torch.einsum("qn,qni,qnj->qij", wn, centred, centred)  # (Q, m, m)
    evals, evecs = torch.linalg.eigh(cov)  # ascending
    top = evals[:, -1:].clamp_min(0.0)
    keep = (evals > (float(rank_tol) ** 2) * top) & (evals > 0)
    safe = torch.where(keep, evals, torch.ones_like(evals))
    inv = torch.where(keep, 1.0 / safe, torch.zeros_like(evals))
    mean_val = wn @ flat  # (Q, P)
    cross = torch.einsum("qn,qnm,np->qmp", wn, centred, flat)  # (Q, m, P)
    proj = torch.einsum("qij,qj,qkj->qik", evecs, inv, evecs)  # truncated inverse, (Q, m, m)
    slope = proj @ cross  # (Q, m, P)
    # Fitted value at the query (offset 0) = mean - slope^T mean_offset.
    out = mean_val - torch.einsum("qm,qmp->qp", mean_off, slope)
    return out.reshape((n_q,) + tuple(values.shape[1:])).to(out_dtype)


def locally_weighted_lstsq(
    design: Tensor,
    targets: Tensor,
    weights: Tensor,
    *,
    sample_mask: Tensor | None = None,
    regularization: float = 1e-8,
) -> Tensor:
    r"""Locally weighted least squares of eq. 42 in its general form, batched over queries.

    For each query ``q`` and each output dimension ``l`` solves

    .. math::

        \min_{\mathbf{b}_l} \sum_n K_{qn} \lVert \mathbf{A}_n \mathbf{b}_l - \mathbf{f}_{n,l}
        \rVert^2 \;\Rightarrow\;
        \mathbf{b}_l = \Big(\sum_n K_{qn} \mathbf{A}_n^T \mathbf{A}_n + \lambda I\Big)^{-1}
        \sum_n K_{qn} \mathbf{A}_n^T \mathbf{f}_{n,l},

    i.e. the rows of all examples stacked, each example's rows weighted by its kernel weight.
    With one shared design matrix the solution equals :func:`kernel_average` of the per-example
    solutions.

    Parameters
    ----------
    design : Tensor, shape (K, P) or (n, K, P)
        Design matrix ``A`` (eq. 22), shared or one per example.
    targets : Tensor, shape (n, K, d) or (n, K)
        Targets ``f_{n,l}`` (eq. 23 or 28), one column per output dimension.
    weights : Tensor, shape (Q, n)
        Kernel weights.
    sample_mask : bool Tensor, shape (n, K), optional
        False for padding rows of ragged examples (ignored).
    regularization : float
        Ridge term relative to the mean diagonal of the weighted Gram matrix.

    Returns
    -------
    Tensor, shape (Q, P, d) (or (Q, P) for 2-D ``targets``)
    """
    squeeze = targets.ndim == 2
    if squeeze:
        targets = targets[..., None]
    n_ex, n_rows, _ = targets.shape
    if design.ndim == 2:
        design = design.expand(n_ex, -1, -1)
    if design.shape[:2] != (n_ex, n_rows):
        raise ConfigError(
            f"design {tuple(design.shape)} does not match targets {tuple(targets.shape)}: need "
            "(K, P) or (n, K, P) with the targets' n and K"
        )
    out_dtype = targets.dtype
    design, targets, weights = (t.to(torch.float64) for t in (design, targets, weights))
    used = (weights > 0).any(dim=0)
    row_ok = used[:, None].expand(n_ex, n_rows)
    if sample_mask is not None:
        row_ok = row_ok & sample_mask.to(torch.bool)
    a = torch.where(row_ok[..., None], design, torch.zeros_like(design))
    f = torch.where(row_ok[..., None], targets, torch.zeros_like(targets))
    gram = torch.einsum("nki,nkj->nij", a, a)  # (n, P, P)
    moment = torch.einsum("nki,nkd->nid", a, f)  # (n, P, d)
    g = torch.einsum("qn,nij->qij", weights, gram)
    rhs = torch.einsum("qn,nid->qid", weights, moment)
    p = g.shape[-1]
    diag_mean = torch.diagonal(g, dim1=1, dim2=2).mean(dim=1)
    diag_mean = torch.where(diag_mean > 0, diag_mean, torch.ones_like(diag_mean))
    eye = torch.eye(p, dtype=g.dtype, device=g.device)
    g = g + (float(regularization) * diag_mean)[:, None, None] * eye
    out = torch.linalg.solve(g, rhs).to(out_dtype)
    return out[..., 0] if squeeze else out


def gram_weighted_average(
    solutions: Tensor,
    grams: Tensor,
    weights: Tensor,
    regularization: float = 1e-8,
) -> Tensor:
    r"""Eq. 42 from the per-example solutions when every example has its own design matrix.

    With the normal equations of each example's fit, :math:`A_n^T f_n = A_n^T A_n b_n`, the
    minimiser of eq. 42 is the Gram-weighted average

    .. math:: \mathbf{b} = \Big(\sum_n K_{qn} G_n\Big)^{-1} \sum_n K_{qn} G_n \mathbf{b}_n,
        \qquad G_n = A_n^T A_n,

    identical to :func:`locally_weighted_lstsq` on the stacked rows (exactly so for unregularised
    per-example fits) and to :func:`kernel_average` when all ``G_n`` are equal.

    Parameters
    ----------
    solutions : Tensor, shape (n, d, P) or (n, P)
        Per-example parameters ``b_n`` (e.g. ``ALDMPParams.weights``, one row a dimension).
    grams : Tensor, shape (n, P, P)
        ``A_n^T A_n`` of each example's design matrix (eq. 22).
    weights : Tensor, shape (Q, n)
    regularization : float
        Ridge term relative to the mean diagonal of the weighted Gram matrix.

    Returns
    -------
    Tensor, shape (Q, d, P) or (Q, P); computed in float64, returned in the input dtype.
    """
    squeeze = solutions.ndim == 2
    sol = solutions[:, None, :] if squeeze else solutions
    if grams.shape != (sol.shape[0], sol.shape[-1], sol.shape[-1]):
        raise ConfigError(
            f"grams must have shape (n, P, P) = ({sol.shape[0]}, {sol.shape[-1]}, "
            f"{sol.shape[-1]}), got {tuple(grams.shape)}"
        )
    out_dtype = solutions.dtype
    sol = _zero_invalid(sol, weights).to(torch.float64)
    grams = _zero_invalid(grams, weights).to(torch.float64)
    w = weights.to(torch.float64)
    g = torch.einsum("qn,nij->qij", w, grams)  # (Q, P, P)
    rhs = torch.einsum("qn,nij,ndj->qid", w, grams, sol)  # (Q, P, d)
    p = g.shape[-1]
    diag_mean = torch.diagonal(g, dim1=1, dim2=2).mean(dim=1)
    diag_mean = torch.where(diag_mean > 0, diag_mean, torch.ones_like(diag_mean))
    eye = torch.eye(p, dtype=g.dtype, device=g.device)
    g = g + (float(regularization) * diag_mean)[:, None, None] * eye
    out = torch.linalg.solve(g, rhs).transpose(1, 2).to(out_dtype)  # (Q, d, P)
    return out[:, 0] if squeeze else out


def regress(
    values: Tensor,
    examples: Tensor,
    queries: Tensor,
    weights: Tensor,
    method: str = "constant",
    rank_tol: float = 0.1,
) -> Tensor:
    """Dispatch to :func:`kernel_average` (``"constant"``) or :func:`local_linear` (``"linear"``).

    Parameters
    ----------
    values : Tensor, shape (n, ...)
    examples : Tensor, shape (n, m)
    queries : Tensor, shape (Q, m)
    weights : Tensor, shape (Q, n)
    method : {"constant", "linear"}
    rank_tol : float
        Relative spread below which the local-linear method fits no slope.

    Returns
    -------
    Tensor, shape (Q, ...)
    """
    if method == "constant":
        return kernel_average(values, weights)
    if method == "linear":
        return local_linear(values, examples, queries, weights, rank_tol)
    raise ConfigError(f"skill.method must be one of {METHODS}, got {method!r}")


def as_query_tensor(x: Any, like: Tensor, name: str = "queries") -> Tensor:
    """Convert queries (array-like, shape (Q, m) or (m,)) to a 2-D tensor like ``like``."""
    t = torch.as_tensor(np.asarray(x) if not isinstance(x, Tensor) else x)
    t = t.to(dtype=like.dtype, device=like.device)
    if t.ndim == 1:
        t = t[None, :]
    if t.ndim != 2:
        raise ConfigError(f"{name} must have shape (Q, m) or (m,), got {tuple(t.shape)}")
    if not bool(torch.isfinite(t).all()):
        bad = torch.nonzero(~torch.isfinite(t).all(dim=1))[:, 0].tolist()
        raise ConfigError(f"{name} rows {bad[:10]} are not finite; remove or fix them")
    return t


class LocallyWeightedRegression:
    """Thin estimator over the LWR functions (scikit-learn conventions, torch inside).

    Parameters
    ----------
    bandwidth : "auto" or float
        See :func:`kernel_weights`.
    k : int, optional
        Neighbour rank of the automatic bandwidth (default ``2 (m + 1)``).
    factor : float
        Multiplier of the automatic bandwidth.
    method : {"constant", "linear"}
        Local-constant (eq. 42/45) or local-linear regression.
    on_empty : {"raise", "widen"}
        Policy for queries outside the support of every example.

    Attributes
    ----------
    queries_ : Tensor, shape (n, m)
    values_ : Tensor, shape (n, ...)
    """

    def __init__(
        self,
        bandwidth: float | str = "auto",
        k: int | None = None,
        factor: float = 1.5,
        method: str = "constant",
        on_empty: str = "raise",
    ):
        self.bandwidth = bandwidth
        self.k = k
        self.factor = factor
        self.method = method
        self.on_empty = on_empty

    def fit(self, queries: Any, values: Any) -> LocallyWeightedRegression:
        """Store the examples ``(q_n, theta_n)``; ``values`` has shape (n, ...)."""
        v = torch.as_tensor(values) if not isinstance(values, Tensor) else values
        if not v.is_floating_point():
            v = v.to(torch.get_default_dtype())
        q = as_query_tensor(queries, v, "queries")
        if q.shape[0] != v.shape[0]:
            raise ConfigError(f"{q.shape[0]} queries but {v.shape[0]} value rows")
        if self.method not in METHODS:
            raise ConfigError(f"method must be one of {METHODS}, got {self.method!r}")
        self.queries_ = q
        self.values_ = v
        return self

    def predict(self, queries: Any) -> Tensor:
        """Generalized values at ``queries`` (Q, m) -> (Q, ...)."""
        q = as_query_tensor(queries, self.values_, "queries")
        w, _ = kernel_weights(
            q,
            self.queries_,
            self.bandwidth,
            k=self.k,
            factor=self.factor,
            on_empty=self.on_empty,
        )
        return regress(self.values_, self.queries_, q, w, self.method)
