"""The markdown report of recognition runs: ``report.md`` with its tables, figures (PNG), a
short text on the warp drop and the best feature type per ratio, and the list of runs.

Public names are re-exported by :mod:`aldmp_torch.reporting.compare`.
"""

from __future__ import annotations

import logging
import re
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from aldmp_torch.errors import DataError
from aldmp_torch.reporting.figures import (
    plot_accuracy_vs_ratio,
    plot_accuracy_vs_strength,
    plot_original_vs_warped,
)
from aldmp_torch.reporting.runs import _ORIGINAL
from aldmp_torch.reporting.tables import markdown_table, summarize_results, timing_table

log = logging.getLogger(__name__)

__all__ = [
    "write_report",
]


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
