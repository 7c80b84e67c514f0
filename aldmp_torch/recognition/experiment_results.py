"""Result names and tables of the recognition experiment (pure functions).

Metric names
------------
``<metric>/<feature>/<classifier>/<split>/s<seed>`` on the original test set and
``<metric>_<testset>/<feature>/<classifier>/<split>/s<seed>`` on a warped one (``testset`` is
``warped`` or ``warped<strength>``), e.g. ``accuracy/aldmp/linear_svm/r0.2/s0`` and
``accuracy_warped/aldmp/linear_svm/r0.2/s0``. ``<split>`` is ``r<ratio>`` for the ratio protocol
and the protocol's name otherwise. Peers use the feature name ``raw``. Means and standard
deviations over seeds end in ``/mean`` and ``/std`` instead of ``/s<seed>``;
:func:`parse_result_key` reads any of them back.

Public names are re-exported by :mod:`aldmp_torch.recognition.experiment`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from aldmp_torch.errors import ConfigError

__all__ = [
    "result_key",
    "parse_result_key",
    "summarize",
    "format_table",
    "RAW_FEATURE",
    "ORIGINAL",
    "RESAMPLED",
    "TABLE_METRICS",
    "COST_COLUMNS",
]

#: Feature name under which peers (methods on raw trajectories) are reported.
RAW_FEATURE = "raw"
#: Name of the unwarped test set.
ORIGINAL = "original"
#: Name of the unwarped test set resampled like the warped ones (``warp.reference``).
RESAMPLED = "resampled"
#: Metrics kept in the result tables (``classification_metrics`` also gives per-class recall).
TABLE_METRICS = ("accuracy", "balanced_accuracy", "macro_f1")
#: Cost columns of the result tables (seconds): the fit, one trajectory's share of a batch
#: prediction (features included) and one ``predict`` call on a single trajectory.
COST_COLUMNS = ("fit_time", "time_per_trajectory", "latency_single")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_KEY = re.compile(
    r"^(?P<metric>[^/]+?)(?:_(?P<testset>warped[^/]*|resampled))?/(?P<feature>[^/]+)/(?P<classifier>[^/]+)"
    r"/(?P<split>[^/]+)/(?P<which>s-?\d+|mean|std)$"
)


def _check_name(name: str, group: str) -> None:
    if not _NAME.match(str(name)) or "_warped" in str(name):
        raise ConfigError(
            f"{group} name {name!r} must start with a letter or digit and contain only letters, "
            "digits, '_', '-', '.' (and not '_warped'); it becomes part of metric names"
        )


def result_key(
    metric: str, feature: str, classifier: str, split: str, seed: int | str, testset: str = ORIGINAL
) -> str:
    """Metric name of one result (see the module docstring); ``seed`` may be "mean" / "std"."""
    which = seed if isinstance(seed, str) else f"s{int(seed)}"
    head = metric if testset == ORIGINAL else f"{metric}_{testset}"
    return f"{head}/{feature}/{classifier}/{split}/{which}"


def parse_result_key(key: str) -> dict[str, Any] | None:
    """Inverse of :func:`result_key`; None for other metric names.

    Returns
    -------
    dict or None
        ``metric, testset, feature, classifier, split, ratio (float or NaN), strength (float or
        NaN; 0 for the original, NaN for an unnamed warp), seed (int or None), stat
        ("value", "mean" or "std")``.
    """
    match = _KEY.match(key)
    if match is None:
        return None
    parts = match.groupdict()
    testset = parts["testset"] or ORIGINAL
    split = parts["split"]
    ratio = float("nan")
    if split.startswith("r"):
        try:
            ratio = float(split[1:])
        except ValueError:
            pass
    strength = 0.0 if testset == ORIGINAL else float("nan")
    if testset.startswith("warped") and len(testset) > len("warped"):
        try:
            strength = float(testset[len("warped") :])
        except ValueError:
            pass
    which = parts["which"]
    per_seed = which not in ("mean", "std")
    return {
        "metric": parts["metric"],
        "testset": testset,
        "feature": parts["feature"],
        "classifier": parts["classifier"],
        "split": split,
        "ratio": ratio,
        "strength": strength,
        "seed": int(which[1:]) if per_seed else None,
        "stat": "value" if per_seed else which,
    }


def summarize(results: pd.DataFrame, metrics: Sequence[str] = TABLE_METRICS) -> pd.DataFrame:
    """Mean and standard deviation over seeds.

    Parameters
    ----------
    results : DataFrame
        One row per (seed, split, feature, classifier, testset) with the metric columns.

    Returns
    -------
    DataFrame
        One row per (feature, classifier, split, testset): ``n_seeds``, ``<metric>_mean``,
        ``<metric>_std`` (0 for a single seed) for each metric present, and the mean of the
        cost columns present (``fit_time``, ``time_per_trajectory``, ``latency_single``).
    """
    keys = ["feature", "classifier", "split", "testset"]
    present = [m for m in metrics if m in results.columns]
    if results.empty:
        return pd.DataFrame(columns=[*keys, "n_seeds"])
    grouped = results.groupby(keys, sort=False, dropna=False)
    out = grouped.size().rename("n_seeds").to_frame()
    for metric in present:
        out[f"{metric}_mean"] = grouped[metric].mean()
        out[f"{metric}_std"] = grouped[metric].std(ddof=0).fillna(0.0)
    for cost in COST_COLUMNS:
        if cost in results.columns:
            out[cost] = grouped[cost].mean()
    return out.reset_index()


def _cell(mean: float, std: float, n: int) -> str:
    if not np.isfinite(mean):
        return "-"
    return f"{100 * mean:5.1f}" + (f" ± {100 * std:4.1f}" if n > 1 else "")


def format_table(summary: pd.DataFrame, metric: str = "accuracy") -> str:
    """A short text table: one row per feature x classifier x split, one column per test set,
    ``mean ± std`` of ``metric`` in percent."""
    if summary.empty or f"{metric}_mean" not in summary.columns:
        return "(no results)"
    testsets = list(dict.fromkeys(summary["testset"]))
    rows = []
    for (feature, classifier, split), part in summary.groupby(
        ["feature", "classifier", "split"], sort=False
    ):
        row = {"feature": feature, "classifier": classifier, "split": split}
        for _, r in part.iterrows():
            row[r["testset"]] = _cell(r[f"{metric}_mean"], r[f"{metric}_std"], int(r["n_seeds"]))
        rows.append(row)
    table = pd.DataFrame(rows, columns=["feature", "classifier", "split", *testsets]).fillna("-")
    header = f"{metric} (%), mean ± std over seeds"
    return header + "\n" + table.to_string(index=False)
