"""Which runs and what they hold: finished runs read from a tracking store (through
:func:`aldmp_torch.tracking.load_runs`; this module never imports MLflow itself), their metric
names parsed (:func:`aldmp_torch.recognition.experiment.parse_result_key`) into one long
DataFrame, and a variant label for runs of one data set that differ in more than their seeds.

Public names are re-exported by :mod:`aldmp_torch.reporting.compare`.
"""

from __future__ import annotations

import logging
import re
import time
from collections.abc import Sequence

import pandas as pd

log = logging.getLogger(__name__)

__all__ = [
    "RESULT_COLUMNS",
    "run_variants",
    "results_from_metrics",
    "feature_times_from_metrics",
    "load_results",
]

#: Columns of the long result frame of :func:`results_from_metrics`.
RESULT_COLUMNS = [
    "run_id",
    "experiment",
    "sweep_id",
    "dataset",
    "variant",
    "metric",
    "testset",
    "feature",
    "classifier",
    "split",
    "ratio",
    "strength",
    "seed",
    "value",
]
#: Parameters that may differ between runs whose results are pooled: seeds (pooling over them is
#: the point), run bookkeeping, and what the loaders compute (fingerprint, counts).
_POOLED_PARAMS = {"split.seeds", "seed", "name", "progress", "quiet", "print_table", "objective"}
_COMPUTED_DATASET_PARAMS = {
    "dataset.name",
    "dataset.fingerprint",
    "dataset.n_trajectories",
    "dataset.n_classes",
    "dataset.dim",
    "dataset.min_class_size",
    "dataset.length_min",
    "dataset.length_median",
    "dataset.length_max",
    "dataset.loaded_name",
    "dataset.n_used",
    "dataset.n_skipped",
}
_FEATURE_TIME = re.compile(
    r"^time/features_per_trajectory(?:_(?P<testset>warped[^/]*))?/(?P<f>[^/]+)$"
)
_ORIGINAL = "original"


def _dataset_names(runs: pd.DataFrame) -> dict[str, str]:
    names: dict[str, str] = {}
    for _, run in runs.iterrows():
        name = ""
        for column in ("params.dataset.name", "params.dataset.loaded_name"):
            value = run.get(column)
            if isinstance(value, str) and value:
                name = value
                break
        names[run["run_id"]] = name or "dataset"
    return names


def run_variants(runs: pd.DataFrame) -> dict[str, str]:
    """A label per run naming the parameters in which it differs from the other runs of its
    data set.

    Runs of one data set that differ only in their seeds are pooled (label ``""``); runs that
    differ in anything else (a swept ``features.aldmp.n_basis``, the warp, the loader's joints,
    ...) are kept apart, labelled ``"key=value, ..."``. A parameter that a run does not have
    (a feature type it did not compute) does not count as a difference.
    """
    datasets = _dataset_names(runs)
    labels: dict[str, str] = {}
    by_dataset = runs.assign(_dataset=runs["run_id"].map(datasets)).groupby("_dataset", sort=False)
    for _, group in by_dataset:
        columns = []
        for column in group.columns:
            if not column.startswith("params."):
                continue
            key = column[len("params.") :]
            if key in _POOLED_PARAMS or key in _COMPUTED_DATASET_PARAMS:
                continue
            if group[column].dropna().nunique() > 1:
                columns.append(column)
        for _, run in group.iterrows():
            parts = [
                f"{c[len('params.') :]}={run[c]}"
                for c in columns
                if isinstance(run[c], str) or pd.notna(run[c])
            ]
            labels[run["run_id"]] = ", ".join(parts)
    return labels


def results_from_metrics(runs: pd.DataFrame, metrics: pd.DataFrame) -> pd.DataFrame:
    """Per-seed results from the runs and long metrics of :func:`aldmp_torch.tracking.load_runs`.

    Parameters
    ----------
    runs : DataFrame
        One row a run, with ``run_id``, ``experiment``, ``sweep_id`` and ``params.*`` columns.
    metrics : DataFrame
        ``run_id, key, value``.

    Returns
    -------
    DataFrame
        Columns :data:`RESULT_COLUMNS`; only per-seed values (means logged by the runs are
        recomputed from them, so repeated runs pool correctly).
    """
    from aldmp_torch.recognition.experiment import parse_result_key

    if runs.empty or metrics.empty:
        return pd.DataFrame(columns=RESULT_COLUMNS)
    datasets = _dataset_names(runs)
    variants = run_variants(runs)
    several_experiments = runs["experiment"].nunique() > 1
    info = runs.set_index("run_id")
    rows = []
    for run_id, key, value in metrics[["run_id", "key", "value"]].itertuples(index=False):
        parsed = parse_result_key(key)
        if parsed is None or parsed["stat"] != "value" or run_id not in info.index:
            continue
        rows.append(
            {
                "run_id": run_id,
                "experiment": info.at[run_id, "experiment"],
                "sweep_id": info.at[run_id, "sweep_id"] if "sweep_id" in info.columns else "",
                "dataset": datasets[run_id],
                "variant": (
                    f"{info.at[run_id, 'experiment']}: {variants[run_id]}".rstrip(": ")
                    if several_experiments
                    else variants[run_id]
                ),
                "metric": parsed["metric"],
                "testset": parsed["testset"],
                "feature": parsed["feature"],
                "classifier": parsed["classifier"],
                "split": parsed["split"],
                "ratio": parsed["ratio"],
                "strength": parsed["strength"],
                "seed": parsed["seed"],
                "value": float(value),
            }
        )
    return pd.DataFrame(rows, columns=RESULT_COLUMNS)


def feature_times_from_metrics(runs: pd.DataFrame, metrics: pd.DataFrame) -> pd.DataFrame:
    """Feature-extraction time per trajectory: ``run_id, dataset, feature, testset, seconds``."""
    columns = ["run_id", "dataset", "feature", "testset", "seconds"]
    if runs.empty or metrics.empty:
        return pd.DataFrame(columns=columns)
    datasets = _dataset_names(runs)
    rows = []
    for run_id, key, value in metrics[["run_id", "key", "value"]].itertuples(index=False):
        match = _FEATURE_TIME.match(key)
        if match and run_id in datasets:
            rows.append(
                {
                    "run_id": run_id,
                    "dataset": datasets[run_id],
                    "feature": match["f"],
                    "testset": match["testset"] or _ORIGINAL,
                    "seconds": float(value),
                }
            )
    return pd.DataFrame(rows, columns=columns)


def load_results(
    tracking_uri: str | None = None,
    *,
    experiments: Sequence[str] | str | None = None,
    sweep_id: str | None = None,
    filter_string: str | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Read runs from a tracking store.

    Returns
    -------
    results : DataFrame
        :func:`results_from_metrics`.
    feature_times : DataFrame
        :func:`feature_times_from_metrics`.
    runs : DataFrame
        One row a run (:func:`aldmp_torch.tracking.load_runs`).
    """
    from aldmp_torch.tracking import finished_only, load_runs

    start = time.perf_counter()
    log.info("reading runs from the tracking store ...")
    runs, metrics = load_runs(
        tracking_uri, experiments=experiments, sweep_id=sweep_id, filter_string=filter_string
    )
    runs, metrics, left_out = finished_only(runs, metrics)  # partial results stay out
    runs.attrs["left_out"] = left_out
    log.info(
        "read %d runs, %d metrics in %.1f s", len(runs), len(metrics), time.perf_counter() - start
    )
    return (
        results_from_metrics(runs, metrics),
        feature_times_from_metrics(runs, metrics),
        runs,
    )
