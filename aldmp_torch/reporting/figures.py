"""Figures of a comparison report (pure: DataFrame -> matplotlib Figure, no pyplot state):
original vs warped test set (Fig. 9 analogue), accuracy vs training ratio (Fig. 10 analogue) and
accuracy vs warp strength, with one consistent style per feature x classifier.

Public names are re-exported by :mod:`aldmp_torch.reporting.compare`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from aldmp_torch.errors import DataError
from aldmp_torch.reporting.runs import _ORIGINAL

__all__ = [
    "plot_original_vs_warped",
    "plot_accuracy_vs_ratio",
    "series_styles",
    "plot_accuracy_vs_strength",
]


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
