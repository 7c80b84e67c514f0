"""The report of skill-learning runs (Sec. 5): metrics ``<metric>/<primitive>/<dataset>/<subset>``
in long format, a table per data set (AL-DMP and DMP side by side) and an MSE figure.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from aldmp_torch.reporting.figures import _figure
from aldmp_torch.reporting.report import _slug

log = logging.getLogger(__name__)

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
