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

The layers live in modules of their own, whose public names this module re-exports:
:mod:`~aldmp_torch.reporting.runs` (1), :mod:`~aldmp_torch.reporting.tables` and
:mod:`~aldmp_torch.reporting.figures` (2), :mod:`~aldmp_torch.reporting.report` (3) and
:mod:`~aldmp_torch.reporting.skill_report` (skill-learning runs). This module holds
:func:`compare`, the command.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from aldmp_torch.errors import ConfigError, DataError
from aldmp_torch.reporting.figures import (
    plot_accuracy_vs_ratio,
    plot_accuracy_vs_strength,
    plot_original_vs_warped,
    series_styles,
)
from aldmp_torch.reporting.report import _slug, write_report
from aldmp_torch.reporting.runs import (
    RESULT_COLUMNS,
    feature_times_from_metrics,
    load_results,
    results_from_metrics,
    run_variants,
)
from aldmp_torch.reporting.skill_report import (
    plot_skill_mse,
    skill_results_from_metrics,
    skill_table,
    write_skill_report,
)
from aldmp_torch.reporting.tables import markdown_table, summarize_results, timing_table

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
    "skill_results_from_metrics",
    "skill_table",
    "plot_skill_mse",
    "write_skill_report",
]

#: Where :func:`compare` writes report folders by default: outside the committed ``reports/``
#: (``outputs/`` is git-ignored); pass ``output_dir="reports"`` to regenerate those.
DEFAULT_REPORT_DIR = "outputs/reports"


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
