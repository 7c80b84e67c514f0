"""Statistical skill learning with AL-DMPs (Sec. 5): generalization to new queries.

Notation: training data ``{y_{n,k}, t_{n,k}; q_n}`` (eq. 40) of ``n`` demonstrations with query
points ``q_n`` (m-D, e.g. the goal on a table); the generalization function
``G: q -> [L, g, w, v]`` (eq. 41) is estimated by locally weighted regression with the tricube
kernel (eqs. 42-45).

- :mod:`aldmp_torch.skills.lwr`: kernel, bandwidth, local-constant / local-linear regression and
  the general weighted least squares of eq. 42 (pure torch).
- :mod:`aldmp_torch.skills.generalize`: generalized AL-DMPs and DMPs, their reproduction, the
  error along arc length (eq. 46) and the leave-one-out protocol of Sec. 5.2.
- :mod:`aldmp_torch.skills.experiment`: the experiment function run by ``aldmp-run task=skills``
  (imported on first use).
"""

from aldmp_torch.skills.generalize import (
    LeaveOneOutResult,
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
from aldmp_torch.skills.lwr import (
    LocallyWeightedRegression,
    QueryOutsideSupportError,
    kernel_average,
    kernel_weights,
    knn_bandwidth,
    local_linear,
    locally_weighted_lstsq,
    query_distances,
    regress,
    tricube,
    tricube_kernel,
)

__all__ = [
    "LeaveOneOutResult",
    "LocallyWeightedRegression",
    "QueryOutsideSupportError",
    "arc_length_mse",
    "generalization_weights",
    "generalize_aldmp",
    "generalize_dmp",
    "internal_queries",
    "kernel_average",
    "kernel_weights",
    "knn_bandwidth",
    "leave_one_out",
    "local_linear",
    "locally_weighted_lstsq",
    "principal_subspace",
    "query_distances",
    "regress",
    "reproduce_aldmp",
    "reproduce_dmp",
    "resample_arc_length",
    "tricube",
    "tricube_kernel",
]
