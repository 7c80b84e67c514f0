"""Reports from tracked runs: DataFrames, markdown tables and figures (Fig. 9 / Fig. 10 analogues).

The command behind ``aldmp-compare`` is :func:`aldmp_torch.reporting.compare.compare` (the
submodule keeps its name; the function is not re-exported here so as not to shadow it).
"""

from aldmp_torch.reporting.compare import (
    load_results,
    markdown_table,
    plot_accuracy_vs_ratio,
    plot_accuracy_vs_strength,
    plot_original_vs_warped,
    results_from_metrics,
    summarize_results,
    write_report,
)

__all__ = [
    "load_results",
    "markdown_table",
    "plot_accuracy_vs_ratio",
    "plot_accuracy_vs_strength",
    "plot_original_vs_warped",
    "results_from_metrics",
    "summarize_results",
    "write_report",
]
