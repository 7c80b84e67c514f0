"""What an experiment function may log while it runs, independent of any tracking backend.

Experiment functions (``aldmp_torch.recognition.experiment``, ``aldmp_torch.skills.experiment``)
take a :class:`RunLogger` and log results (and fitted models, :meth:`RunLogger.log_model`) as
soon as they exist, so that a run that dies part way
loses none of the finished results. ``aldmp_torch.tracking`` implements the protocol on MLflow;
:class:`NullLogger` keeps everything in memory (tests, notebooks).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

__all__ = ["RunLogger", "NullLogger"]


@runtime_checkable
class RunLogger(Protocol):
    """Sink for the results of one experiment run."""

    def log_params(self, params: Mapping[str, Any]) -> None:
        """Record (flat, dotted-key) parameters."""

    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        """Record scalar metrics; ``step`` orders repeated values (e.g. seeds, ratios)."""

    def log_figure(self, figure: Any, name: str) -> None:
        """Record a matplotlib figure under ``name`` (a file name ending in ``.png``)."""

    def log_table(self, table: Any, name: str) -> None:
        """Record a pandas DataFrame under ``name`` (a file name ending in ``.csv`` or ``.json``)."""

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        """Record a file that already exists on disk."""

    def set_tags(self, tags: Mapping[str, str]) -> None:
        """Record string tags."""

    def log_model(self, model: Any, name: str, tags: Mapping[str, str] | None = None) -> Any:
        """Record a fitted model (a ``TrajectoryClassifier``) under ``name``."""

    def log_dataset(
        self,
        name: str,
        digest: str,
        *,
        source: Mapping[str, Any] | None = None,
        profile: Mapping[str, Any] | None = None,
        context: str = "training",
    ) -> None:
        """Record a data set the run used: its name, content fingerprint (``digest``), where it
        came from and its size; ``context`` says how (``"training"``, ``"evaluation"``)."""


class NullLogger:
    """A :class:`RunLogger` that keeps everything in memory (for tests and interactive use)."""

    def __init__(self) -> None:
        self.params: dict[str, Any] = {}
        self.metrics: dict[str, float] = {}
        self.history: list[tuple[str, float, int | None]] = []
        self.figures: dict[str, Any] = {}
        self.tables: dict[str, Any] = {}
        self.artifacts: list[tuple[str, str | None]] = []
        self.tags: dict[str, str] = {}
        self.models: dict[str, Any] = {}
        self.datasets: list[dict[str, Any]] = []

    def log_params(self, params: Mapping[str, Any]) -> None:
        self.params.update(params)

    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        for key, value in metrics.items():
            self.metrics[key] = float(value)
            self.history.append((key, float(value), step))

    def log_figure(self, figure: Any, name: str) -> None:
        self.figures[name] = figure

    def log_table(self, table: Any, name: str) -> None:
        self.tables[name] = table

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        self.artifacts.append((str(path), artifact_path))

    def set_tags(self, tags: Mapping[str, str]) -> None:
        self.tags.update({k: str(v) for k, v in tags.items()})

    def log_model(self, model: Any, name: str, tags: Mapping[str, str] | None = None) -> None:
        self.models[name] = model

    def log_dataset(
        self,
        name: str,
        digest: str,
        *,
        source: Mapping[str, Any] | None = None,
        profile: Mapping[str, Any] | None = None,
        context: str = "training",
    ) -> None:
        self.datasets.append(
            {
                "name": name,
                "digest": digest,
                "source": dict(source or {}),
                "profile": dict(profile or {}),
                "context": context,
            }
        )
