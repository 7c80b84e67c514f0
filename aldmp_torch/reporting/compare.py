"""Comparison reports: tracked runs -> DataFrames -> markdown tables and figures.

The pipeline has three layers, so that each can be used alone:

1. :func:`load_results` reads runs from a tracking store (through
   :func:`aldmp_torch.tracking.load_runs`; this module never imports MLflow itself) and parses
   their metric names (:func:`aldmp_torch.recognition.experiment.parse_result_key`) into one
   long DataFrame, one row per (run, data set, feature, classifier, split, test set, seed,
   metric).
2. :func:`summarize_results` (mean, std and count over seeds and repeated runs),
   :func:`markdown_table`, :func:`plot_original_vs_warped` (Fig. 9: bars per feature type,
   original vs warped test set), :func:`plot_accuracy_vs_ratio` (Fig. 10: accuracy vs training
   ratio, one line per feature x classifier) and :func:`plot_accuracy_vs_strength` (warp
   strength sweep) take DataFrames only.
3. :func:`write_report` writes ``<output_dir>/<name>/report.md`` and its PNGs;
   :func:`compare` chains the three (the ``aldmp-compare`` command).
"""

from __future__ import annotations

import logging
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from aldmp_torch.errors import ConfigError, DataError

log = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_REPORT_DIR",
    "RESULT_COLUMNS",
    "results_from_metrics",
    "run_variants",
    "feature_times_from_metrics",
    "load_results",
    "summarize_results",
    "markdown_table",
    "timing_table",
    "plot_original_vs_warped",
    "plot_accuracy_vs_ratio",
    "series_styles",
    "plot_accuracy_vs_strength",
    "write_report",
    "compare",
]

#: Where :func:`compare` writes report folders by default: outside the committed ``reports/``
#: (``outputs/`` is git-ignored); pass ``output_dir="reports"`` to regenerate those.
DEFAULT_REPORT_DIR = "outputs/reports"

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


# --------------------------------------------------------------------------------------------
# runs -> DataFrames
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# tables (pure)
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# figures (pure: DataFrame -> Figure)
# --------------------------------------------------------------------------------------------


def _figure(width: float, height: float) -> tuple[Figure, Any]:
    fig = Figure(figsize=(width, height), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def _label(metric: str) -> str:
    return metric.replace("_", " ") + " (%)"


def plot_original_vs_warped(
    summary: pd.DataFrame, dataset: str, split: str, metric: str = "accuracy"
) -> Figure:
    """Fig. 9 analogue: one group of bars per feature type (x classifier), one bar per test
    set (original, then each warped set), error bars = std over seeds."""
    part = summary[(summary["dataset"] == dataset) & (summary["split"] == split)]
    part = part[part["testset"].eq(_ORIGINAL) | ~part["testset"].str.match(r"^warped\d")]
    if part.empty:
        raise DataError(f"no results for data set {dataset!r}, split {split!r}")
    groups = list(dict.fromkeys(zip(part["feature"], part["classifier"], strict=True)))
    testsets = list(dict.fromkeys(part["testset"]))
    several_classifiers = part["classifier"].nunique() > 1
    fig, ax = _figure(max(5.0, 1.3 * len(groups) + 2), 4.0)
    width = 0.8 / len(testsets)
    x = np.arange(len(groups))
    for k, testset in enumerate(testsets):
        values, errors = [], []
        for feature, classifier in groups:
            hit = part[
                (part["feature"] == feature)
                & (part["classifier"] == classifier)
                & (part["testset"] == testset)
            ]
            values.append(100 * hit["mean"].iloc[0] if len(hit) else np.nan)
            errors.append(100 * hit["std"].iloc[0] if len(hit) else 0.0)
        bars = ax.bar(
            x + (k - (len(testsets) - 1) / 2) * width,
            values,
            width,
            yerr=errors,
            capsize=3,
            label=testset,
        )
        ax.bar_label(bars, fmt="%.0f", fontsize=7, padding=2)
    names = [f"{f}\n{c}" if several_classifiers else f for f, c in groups]
    ax.set_xticks(x, names)
    ax.set_ylim(0, 105)
    ax.set_ylabel(_label(metric))
    ax.set_title(f"{dataset}, {split}: original vs time-warped test set")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return fig


_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
_LINESTYLES = ("-", "--", ":", "-.")


def series_styles(pairs: Sequence[tuple[str, str]]) -> dict[tuple[str, str], dict[str, Any]]:
    """Line style of each (feature, classifier) series in the line figures.

    The colour names the feature type, the marker and the line style the classifier, so that
    every series differs in more than colour (readable in grey scale and for colour-blind
    readers) and one feature type keeps its colour across classifiers.
    """
    features = list(dict.fromkeys(f for f, _ in pairs))
    classifiers = list(dict.fromkeys(c for _, c in pairs))
    styles = {}
    for feature, classifier in pairs:
        i, j = features.index(feature), classifiers.index(classifier)
        styles[feature, classifier] = {
            "color": f"C{i % 10}",
            "marker": _MARKERS[j % len(_MARKERS)],
            "linestyle": _LINESTYLES[j % len(_LINESTYLES)],
        }
    return styles


def _legend_outside(ax: Any) -> None:
    """The legend right of the axes, where it hides no curve."""
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)


def plot_accuracy_vs_ratio(
    summary: pd.DataFrame, dataset: str, testset: str = _ORIGINAL, metric: str = "accuracy"
) -> Figure:
    """Fig. 10 analogue: ``metric`` vs training-set ratio, one line per feature x classifier,
    shaded +- std over seeds."""
    part = summary[
        (summary["dataset"] == dataset)
        & (summary["testset"] == testset)
        & np.isfinite(summary["ratio"].astype(float))
    ]
    if part.empty:
        raise DataError(f"no ratio results for data set {dataset!r}, test set {testset!r}")
    fig, ax = _figure(8.0, 4.2)
    groups = part.groupby(["feature", "classifier"], sort=False)
    styles = series_styles([key for key, _ in groups])
    for (feature, classifier), line in groups:
        line = line.sort_values("ratio")
        r = 100 * line["ratio"].to_numpy(float)
        m = 100 * line["mean"].to_numpy(float)
        s = 100 * line["std"].to_numpy(float)
        style = styles[feature, classifier]
        ax.plot(r, m, **style, label=f"{feature} / {classifier}")
        ax.fill_between(r, m - s, m + s, color=style["color"], alpha=0.12)
    ax.set_xlabel("training set (% of each class)")
    ax.set_ylabel(_label(metric))
    ax.set_title(f"{dataset}: {metric.replace('_', ' ')} vs training-set size ({testset})")
    ax.grid(alpha=0.3)
    _legend_outside(ax)
    return fig


def plot_accuracy_vs_strength(
    summary: pd.DataFrame, dataset: str, split: str, metric: str = "accuracy"
) -> Figure:
    """Warp robustness: ``metric`` vs random-warp strength (0 = the original test set), one
    line per feature x classifier.

    When the run has a ``resampled`` test set (the unwarped test set sampled by the warps' own
    interpolant, ``warp.reference``), it is the strength-0 point instead of the raw original, so
    that every point of a line went through the same interpolation (issue 12)."""
    here = (summary["dataset"] == dataset) & (summary["split"] == split)
    reference = "resampled" if (summary.loc[here, "testset"] == "resampled").any() else _ORIGINAL
    part = summary[
        here & (summary["testset"].str.match(r"^warped\d") | (summary["testset"] == reference))
    ].copy()
    part.loc[part["testset"] == reference, "strength"] = 0.0
    part = part[np.isfinite(part["strength"].astype(float))]
    if part["testset"].nunique() < 2:
        raise DataError(f"no warp-strength results for data set {dataset!r}, split {split!r}")
    fig, ax = _figure(8.0, 4.2)
    groups = part.groupby(["feature", "classifier"], sort=False)
    styles = series_styles([key for key, _ in groups])
    for (feature, classifier), line in groups:
        line = line.groupby("strength", as_index=False)[["mean", "std"]].first()
        line = line.sort_values("strength")
        s = line["strength"].to_numpy(float)
        m = 100 * line["mean"].to_numpy(float)
        e = 100 * line["std"].to_numpy(float)
        style = styles[feature, classifier]
        ax.plot(s, m, **style, label=f"{feature} / {classifier}")
        ax.fill_between(s, m - e, m + e, color=style["color"], alpha=0.12)
    ax.set_xlabel(
        "warp strength (0: original timing"
        + (", resampled like the warps)" if reference == "resampled" else ")")
    )
    ax.set_ylabel(_label(metric))
    ax.set_title(f"{dataset}, {split}: robustness to random time warps")
    ax.grid(alpha=0.3)
    _legend_outside(ax)
    return fig


# --------------------------------------------------------------------------------------------
# the report
# --------------------------------------------------------------------------------------------


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", str(text)).strip("._") or "report"


def write_report(
    results: pd.DataFrame,
    output_dir: str | Path,
    *,
    title: str = "Comparison",
    metric: str = "accuracy",
    feature_times: pd.DataFrame | None = None,
    runs: pd.DataFrame | None = None,
    sources: dict[str, Any] | None = None,
) -> Path:
    """Write ``output_dir/report.md`` and its PNG figures; returns the markdown path.

    Raises
    ------
    DataError
        No results of ``metric`` in ``results``.
    """
    summary = summarize_results(results, metric)
    if summary.empty:
        known = sorted(results["metric"].unique()) if len(results) else []
        raise DataError(
            f"no {metric!r} results in the selected runs (metrics found: {known[:8]}); check the "
            "experiment / sweep / filter, or that the runs finished at least one fit"
        )
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    feature_times = feature_times if feature_times is not None else pd.DataFrame()
    lines = [f"# {title}", ""]
    stamp = time.strftime("%Y-%m-%d %H:%M:%S")
    lines.append(f"Generated {stamp} by `aldmp-compare`.")
    for key, value in (sources or {}).items():
        if value not in (None, "", []):
            lines.append(f"- {key}: `{value}`")
    n_runs = results["run_id"].nunique()
    lines += [f"- runs: {n_runs}", ""]
    lines.append(
        f"Cells: {metric.replace('_', ' ')} in %, mean ± std over seeds (and repeated runs), n = "
        "number of values. Classifiers are trained on the original (unwarped) training set only; "
        "`warped*` test sets hold the same test trajectories re-timed. Feature `raw` = peer "
        "methods on the raw trajectories."
    )
    lines.append("")
    summary.to_csv(out / "summary.csv", index=False)
    sections = list(dict.fromkeys(zip(summary["dataset"], summary["variant"], strict=True)))
    for i, (dataset, variant) in enumerate(sections):
        log.info(
            "report section %d of %d: %s%s (tables and figures) ...",
            i + 1,
            len(sections),
            dataset,
            f" ({variant})" if variant else "",
        )
        part = summary[(summary["dataset"] == dataset) & (summary["variant"] == variant)]
        results_part = results[(results["dataset"] == dataset) & (results["variant"] == variant)]
        tag = dataset if not variant else f"{dataset}_{variant}"
        heading = dataset if not variant else f"{dataset} ({variant})"
        lines += [f"## {heading}", "", markdown_table(part), ""]
        # Fig. 9 analogue per split that has a named warped test set
        named_warps = part[part["testset"].str.match(r"^warped(?!\d)")]
        for split in dict.fromkeys(named_warps["split"]):
            fig = plot_original_vs_warped(part, dataset, split, metric)
            name = f"fig9_{_slug(tag)}_{_slug(split)}.png"
            fig.savefig(out / name)
            lines += [f"![original vs warped, {dataset}, {split}]({name})", ""]
            lines.append(_warp_drop_text(part, split))
        # Fig. 10 analogue when there are several ratios
        ratios = part.loc[np.isfinite(part["ratio"].astype(float)), "ratio"].unique()
        if len(ratios) > 1:
            for testset in dict.fromkeys(part["testset"]):
                if testset != _ORIGINAL and not testset.startswith("warped"):
                    continue
                if str(testset).startswith("warped") and str(testset)[6:7].isdigit():
                    continue
                fig = plot_accuracy_vs_ratio(part, dataset, testset, metric)
                name = f"fig10_{_slug(tag)}_{_slug(testset)}.png"
                fig.savefig(out / name)
                lines += [f"![{metric} vs training ratio, {dataset}, {testset}]({name})", ""]
            lines.append(_ratio_comparison_text(part))
        # warp strength sweep
        swept = part[part["testset"].str.match(r"^warped\d")]
        for split in dict.fromkeys(swept["split"]):
            fig = plot_accuracy_vs_strength(part, dataset, split, metric)
            name = f"warp_sweep_{_slug(tag)}_{_slug(split)}.png"
            fig.savefig(out / name)
            lines += [f"![{metric} vs warp strength, {dataset}, {split}]({name})", ""]
        lines += [
            "### Timings",
            "",
            timing_table(results_part, feature_times, dataset),
            "",
        ]
    if runs is not None and not runs.empty:
        lines += [
            "## Runs",
            "",
            "| run | experiment | sweep | status | started |",
            "|---|---|---|---|---|",
        ]
        for _, r in runs.iterrows():
            lines.append(
                f"| `{r['run_id']}` {r.get('run_name', '')} | {r['experiment']} | "
                f"{r.get('sweep_id', '')} | {r['status']} | {r['start_time']} |"
            )
        lines.append("")
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path


def _warp_drop_text(part: pd.DataFrame, split: str) -> str:
    rows = part[part["split"] == split]
    base = rows[rows["testset"] == _ORIGINAL].set_index(["feature", "classifier"])["mean"]
    texts = []
    for testset in dict.fromkeys(rows.loc[rows["testset"] != _ORIGINAL, "testset"]):
        if testset[6:7].isdigit():
            continue
        warped = rows[rows["testset"] == testset].set_index(["feature", "classifier"])["mean"]
        for key in warped.index:
            if key in base.index:
                texts.append(
                    f"{key[0]}/{key[1]}: {100 * base[key]:.1f} -> {100 * warped[key]:.1f} "
                    f"({100 * (warped[key] - base[key]):+.1f})"
                )
    return ("Original -> warped: " + "; ".join(texts) + ".\n") if texts else ""


def _ratio_comparison_text(part: pd.DataFrame) -> str:
    """Which feature type wins at each ratio, per classifier (original test set)."""
    rows = part[(part["testset"] == _ORIGINAL) & np.isfinite(part["ratio"].astype(float))]
    rows = rows[rows["feature"] != "raw"]
    texts = []
    for classifier, by_clf in rows.groupby("classifier", sort=False):
        winners = []
        for ratio, at in by_clf.groupby("ratio"):
            best = at.loc[at["mean"].idxmax()]
            winners.append(f"{100 * ratio:g} %: {best['feature']}")
        texts.append(f"{classifier}: best feature type per ratio: " + ", ".join(winners))
        pivot = by_clf.pivot_table(index="ratio", columns="feature", values="mean")
        if {"aldmp", "dmp"} <= set(pivot.columns):
            margin = 100 * (pivot["aldmp"] - pivot["dmp"])
            texts.append(
                f"{classifier}: AL-DMP ahead of DMP at {int((margin > 0).sum())} of {len(margin)} "
                f"ratios (margin {margin.min():+.1f} to {margin.max():+.1f} points)"
            )
    return ("\n".join(f"- {t}" for t in texts) + "\n") if texts else ""


def compare(
    tracking_uri: str | None = None,
    *,
    experiments: Sequence[str] | str | None = None,
    sweep_id: str | None = None,
    filter_string: str | None = None,
    name: str | None = None,
    output_dir: str | Path = DEFAULT_REPORT_DIR,
    metric: str = "accuracy",
) -> Path:
    """Read runs and write ``<output_dir>/<name>/report.md`` (the ``aldmp-compare`` command).

    Parameters
    ----------
    tracking_uri : str or None
        Tracking store (None: ``$MLFLOW_TRACKING_URI`` or MLflow's default).
    experiments, sweep_id, filter_string
        Which runs (see :func:`aldmp_torch.tracking.load_runs`).
    name : str or None
        Report folder (default: the experiment names, the sweep id, or ``"all"``).
    output_dir : path
    metric : {"accuracy", "balanced_accuracy", "macro_f1"}

    Returns
    -------
    Path of ``report.md``.

    Raises
    ------
    ConfigError
        Unknown experiment; DataError: no matching results.
    """
    if metric not in ("accuracy", "balanced_accuracy", "macro_f1"):
        raise ConfigError(
            f"metric={metric!r} is not reported; choose accuracy, balanced_accuracy or macro_f1"
        )
    results, feature_times, runs = load_results(
        tracking_uri, experiments=experiments, sweep_id=sweep_id, filter_string=filter_string
    )
    if results.empty:
        from aldmp_torch.tracking import (
            describe_left_out,
            finished_only,
            load_runs,
            resolve_tracking_uri,
        )

        _, metrics, _ = finished_only(
            *load_runs(
                tracking_uri,
                experiments=experiments,
                sweep_id=sweep_id,
                filter_string=filter_string,
            )
        )
        skills = skill_results_from_metrics(metrics)
        if not skills.empty:
            if name is None:
                name = _report_name(experiments, sweep_id)
            return write_skill_report(
                skills,
                Path(output_dir) / _slug(name),
                title=f"Skill learning: {name}",
                sources={
                    "tracking store": resolve_tracking_uri(tracking_uri),
                    "experiments": experiments,
                    "sweep": sweep_id,
                    "filter": filter_string,
                },
            )
        raise DataError(
            "no recognition or skill-learning results among the selected runs "
            f"(experiment={experiments!r}, sweep={sweep_id!r}, filter={filter_string!r}, "
            f"{len(runs)} finished runs found"
            + (f"; {describe_left_out(runs.attrs['left_out'])}" if runs.attrs["left_out"] else "")
            + ")"
        )
    if name is None:
        name = _report_name(experiments, sweep_id)
    title = f"Comparison: {name}"
    from aldmp_torch.tracking import describe_left_out, resolve_tracking_uri

    left_out = describe_left_out(runs.attrs.get("left_out", {}))
    if left_out:
        print(left_out, file=sys.stderr)
    return write_report(
        results,
        Path(output_dir) / _slug(name),
        title=title,
        metric=metric,
        feature_times=feature_times,
        runs=runs,
        sources={
            "tracking store": resolve_tracking_uri(tracking_uri),
            "experiments": experiments,
            "sweep": sweep_id,
            "filter": filter_string,
            "left out": left_out,
        },
    )


def _report_name(experiments, sweep_id) -> str:
    if experiments:
        return "_".join([experiments] if isinstance(experiments, str) else list(experiments))
    return f"sweep_{sweep_id}" if sweep_id else "all"


# --------------------------------------------------------------------------------------------
# skill-learning runs (Sec. 5)
# --------------------------------------------------------------------------------------------

_SKILL_PRIMITIVES = ("aldmp", "dmp", "demo", "data")


def skill_results_from_metrics(metrics: pd.DataFrame) -> pd.DataFrame:
    """Skill-learning metrics ``<metric>/<primitive>/<dataset>/<subset>`` in long format.

    Returns
    -------
    DataFrame with columns ``run_id, metric, primitive, dataset, subset, value``.
    """
    from aldmp_torch.skills.experiment import parse_result_key

    rows = []
    for run_id, key, value in metrics[["run_id", "key", "value"]].itertuples(index=False):
        parts = parse_result_key(str(key))
        if parts and parts["primitive"] in _SKILL_PRIMITIVES:
            rows.append({"run_id": run_id, **parts, "value": float(value)})
    return pd.DataFrame(
        rows, columns=["run_id", "metric", "primitive", "dataset", "subset", "value"]
    )


def skill_table(results: pd.DataFrame, dataset: str) -> str:
    """Markdown table, one row per (subset, metric), AL-DMP and DMP side by side (mean over runs)."""
    part = results[(results.dataset == dataset) & results.primitive.isin(["aldmp", "dmp", "demo"])]
    wanted = [m for m in ("mse_median", "mse_p90", "mse_mean", "win_rate", "repro_mse_median")]
    wanted += sorted(m for m in part.metric.unique() if m.startswith("via_distance"))
    part = part[part.metric.isin(wanted)]
    table = part.pivot_table(
        index=["subset", "metric"], columns="primitive", values="value", aggfunc="mean"
    )
    cols = [c for c in ("aldmp", "dmp", "demo") if c in table.columns]
    lines = ["| subset | metric | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for (subset, metric), row in table.iterrows():
        cells = ["" if pd.isna(row.get(c)) else f"{row[c]:.3g}" for c in cols]
        lines.append(f"| {subset} | {metric} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_skill_mse(results: pd.DataFrame, dataset: str) -> Figure:
    """Median and 90th-percentile leave-one-out MSE per subset, AL-DMP vs DMP (log scale)."""
    part = results[(results.dataset == dataset) & results.metric.isin(["mse_median", "mse_p90"])]
    part = part[part.primitive.isin(["aldmp", "dmp"])]
    table = part.pivot_table(
        index="subset", columns=["metric", "primitive"], values="value", aggfunc="mean"
    )
    subsets = list(table.index)
    fig, ax = _figure(max(5.0, 0.9 * len(subsets) + 2.0), 3.6)
    width = 0.2
    x = np.arange(len(subsets))
    styles = [
        ("mse_median", "aldmp", "AL-DMP median", "black"),
        ("mse_median", "dmp", "DMP median", "tab:green"),
        ("mse_p90", "aldmp", "AL-DMP 90th pct", "0.5"),
        ("mse_p90", "dmp", "DMP 90th pct", "yellowgreen"),
    ]
    for i, (metric, prim, label, color) in enumerate(styles):
        if (metric, prim) in table.columns:
            ax.bar(
                x + (i - 1.5) * width,
                table[(metric, prim)].to_numpy(),
                width,
                label=label,
                color=color,
            )
    ax.set_yscale("log")
    ax.set_xticks(x, subsets, rotation=30, ha="right")
    ax.set_ylabel("leave-one-out MSE (eq. 46)")
    ax.set_title(f"{dataset}: generalization error, AL-DMP vs DMP")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def write_skill_report(
    results: pd.DataFrame, out_dir: Path, *, title: str, sources: dict | None = None
) -> Path:
    """Write ``report.md`` (tables per data set) and one MSE figure per data set."""
    out_dir.mkdir(parents=True, exist_ok=True)
    lines = [f"# {title}", ""]
    for key, value in (sources or {}).items():
        if value:
            lines.append(f"- {key}: `{value}`")
    lines += [
        f"- runs: {results.run_id.nunique()}",
        "",
        "Leave-one-out generalization over the internal queries (Sec. 5.2): MSE along arc length "
        "(eq. 46) of the generalized AL-DMP and DMP against the held-out demonstration; "
        "`win_rate` is the share of queries where AL-DMP is closer; `repro_mse` is each "
        "method's error on its own demonstrations; `via_distance` (simulated set) the distance "
        "of the generalized hand path from the via point. Values are means over runs.",
        "",
    ]
    for dataset in sorted(results.dataset.unique()):
        log.info("skill report: %s ...", dataset)
        fig = plot_skill_mse(results, dataset)
        png = f"mse_{_slug(dataset)}.png"
        fig.savefig(out_dir / png, dpi=120)
        lines += [f"## {dataset}", "", skill_table(results, dataset), "", f"![MSE]({png})", ""]
    results.to_csv(out_dir / "summary.csv", index=False)
    path = out_dir / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
