"""Tables of a comparison report (pure: DataFrame -> DataFrame or markdown text): the summary
over seeds and runs, the accuracy table and the timing table.

Public names are re-exported by :mod:`aldmp_torch.reporting.compare`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from aldmp_torch.reporting.runs import _ORIGINAL

__all__ = [
    "summarize_results",
    "markdown_table",
    "timing_table",
]

_SUMMARY_KEYS = [
    "dataset",
    "variant",
    "feature",
    "classifier",
    "split",
    "ratio",
    "testset",
    "strength",
]


def summarize_results(results: pd.DataFrame, metric: str = "accuracy") -> pd.DataFrame:
    """Mean, standard deviation (ddof 0) and count of ``metric`` over seeds and runs.

    Returns
    -------
    DataFrame
        One row per (dataset, feature, classifier, split, ratio, testset, strength) with
        ``mean, std, n``; sorted by data set, feature, classifier, ratio and strength.
    """
    part = results[results["metric"] == metric]
    if part.empty:
        return pd.DataFrame(columns=[*_SUMMARY_KEYS, "mean", "std", "n"])
    grouped = part.groupby(_SUMMARY_KEYS, dropna=False, sort=False)["value"]
    out = pd.DataFrame(
        {
            "mean": grouped.mean(),
            "std": grouped.std(ddof=0).fillna(0.0),
            "n": grouped.count(),
        }
    ).reset_index()
    # keep the order in which data sets, features and classifiers first appear (config order)
    helpers = []
    for column in ("dataset", "variant", "feature", "classifier"):
        order = {v: i for i, v in enumerate(dict.fromkeys(part[column]))}
        out[f"_{column}"] = out[column].map(order)
        helpers.append(f"_{column}")
    out["_original"] = out["testset"] != _ORIGINAL
    helpers.append("_original")
    out = out.sort_values(
        [
            "_dataset",
            "_variant",
            "_feature",
            "_classifier",
            "ratio",
            "split",
            "_original",
            "strength",
        ],
        kind="stable",
    )
    return out.drop(columns=helpers).reset_index(drop=True)


def _fmt(mean: float, std: float, n: int, scale: float = 100.0) -> str:
    if not np.isfinite(mean):
        return "-"
    text = f"{scale * mean:.1f}"
    return text + (f" ± {scale * std:.1f}" if n > 1 else "") + f" (n={n})"


def markdown_table(summary: pd.DataFrame, dataset: str | None = None) -> str:
    """Markdown table: one row per feature x classifier x test set, one column per split,
    cells ``mean ± std (n=...)`` in percent; a leading ``variant`` column when the summary holds
    several run variants (see :func:`run_variants`)."""
    part = summary if dataset is None else summary[summary["dataset"] == dataset]
    if part.empty:
        return "(no results)\n"
    with_variant = "variant" in part.columns and part["variant"].nunique() > 1
    keys = (["variant"] if with_variant else []) + ["feature", "classifier", "testset"]
    splits = list(part.sort_values(["ratio", "split"], kind="stable")["split"].drop_duplicates())
    head = " | ".join([*keys, *splits]).replace("testset", "test set")
    lines = [f"| {head} |", "|" + "---|" * (len(keys) + len(splits))]
    for values, rows in part.groupby(keys, sort=False):
        cells = []
        for split in splits:
            hit = rows[rows["split"] == split]
            cells.append(
                _fmt(hit["mean"].iloc[0], hit["std"].iloc[0], int(hit["n"].iloc[0]))
                if len(hit)
                else "-"
            )
        lines.append("| " + " | ".join([*map(str, values), *cells]) + " |")
    return "\n".join(lines) + "\n"


def timing_table(
    results: pd.DataFrame, feature_times: pd.DataFrame, dataset: str | None = None
) -> str:
    """Markdown table of mean fit / predict time (s) per feature x classifier and mean feature
    extraction time per trajectory (ms) on the original set."""
    part = results if dataset is None else results[results["dataset"] == dataset]
    part = part[part["testset"] == _ORIGINAL]
    if part.empty:
        return "(no timings)\n"
    fit = part[part["metric"] == "time_fit"].groupby(["feature", "classifier"])["value"].mean()
    pred = part[part["metric"] == "time_predict"].groupby(["feature", "classifier"])["value"].mean()
    ft = feature_times
    if dataset is not None and not ft.empty:
        ft = ft[ft["dataset"] == dataset]
    ft = ft[ft["testset"] == _ORIGINAL].groupby("feature")["seconds"].mean() if len(ft) else {}
    lines = [
        "| feature | classifier | fit (s) | predict (s) | features (ms / trajectory) |",
        "|---|---|---|---|---|",
    ]
    for feature, classifier in sorted(set(fit.index) | set(pred.index)):
        f = fit.get((feature, classifier), np.nan)
        p = pred.get((feature, classifier), np.nan)
        e = 1000 * ft[feature] if feature in getattr(ft, "index", []) else np.nan
        lines.append(
            f"| {feature} | {classifier} | {f:.3g} | {p:.3g} | "
            + ("-" if not np.isfinite(e) else f"{e:.3g}")
            + " |"
        )
    return "\n".join(lines) + "\n"
