"""Classification metrics as a flat dict, confusion matrices and their figure.

The flat dict (``accuracy``, ``balanced_accuracy``, ``macro_f1``, ``recall/<class>``) is what the
experiment logs per run; its keys are valid MLflow metric names (characters other than letters,
digits, ``_ - . / :`` and spaces in class names are replaced by ``_``).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from sklearn.metrics import confusion_matrix as _sk_confusion_matrix
from sklearn.metrics import f1_score, recall_score

from aldmp_torch.errors import ConfigError

__all__ = [
    "classification_metrics",
    "confusion_matrix",
    "plot_confusion_matrix",
    "metric_key",
]

_UNSAFE = re.compile(r"[^0-9A-Za-z_\-./: ]")


def metric_key(label: Any, prefix: str = "recall/") -> str:
    """``prefix + str(label)`` with characters MLflow rejects in metric names replaced by ``_``."""
    return prefix + _UNSAFE.sub("_", str(label))


def _labels_and_arrays(y_true, y_pred, labels):
    y_true = np.asarray(y_true)
    y_pred = np.asarray(y_pred)
    if y_true.ndim != 1 or y_pred.ndim != 1 or y_true.shape != y_pred.shape:
        raise ConfigError(
            f"y_true and y_pred must be 1-D with one entry a trajectory, got shapes "
            f"{y_true.shape} and {y_pred.shape}"
        )
    if y_true.shape[0] == 0:
        raise ConfigError("no predictions to score: y_true is empty (is the test set empty?)")
    if labels is None:
        labels = np.unique(np.concatenate([y_true, y_pred]))
    else:
        labels = np.asarray(labels)
        unknown = sorted(set(np.concatenate([y_true, y_pred]).tolist()) - set(labels.tolist()))
        if unknown:
            raise ConfigError(f"labels {unknown!r} occur in y_true/y_pred but not in `labels`")
    return y_true, y_pred, labels


def classification_metrics(
    y_true: Sequence[Any] | np.ndarray,
    y_pred: Sequence[Any] | np.ndarray,
    labels: Sequence[Any] | np.ndarray | None = None,
) -> dict[str, float]:
    """Accuracy, balanced accuracy, macro-F1 and recall per class, as a flat dict of floats.

    Parameters
    ----------
    y_true, y_pred : array-like, shape (n,)
    labels : array-like, optional
        All classes (default: those in ``y_true`` or ``y_pred``, sorted). Fixing them keeps the
        keys the same across runs.

    Returns
    -------
    dict of str -> float
        ``accuracy``; ``balanced_accuracy`` (mean recall over the classes present in
        ``y_true``); ``macro_f1`` (over ``labels``, F1 of a class never true nor predicted
        counts as 0); ``recall/<class>`` for every label (NaN for a class absent from
        ``y_true``); ``n_samples``.
    """
    y_true, y_pred, labels = _labels_and_arrays(y_true, y_pred, labels)
    present = np.isin(labels, y_true)
    recalls = recall_score(y_true, y_pred, labels=labels, average=None, zero_division=0.0)
    out: dict[str, float] = {
        "accuracy": float(np.mean(y_true == y_pred)),
        "balanced_accuracy": float(np.mean(recalls[present])),
        "macro_f1": float(
            f1_score(y_true, y_pred, labels=labels, average="macro", zero_division=0.0)
        ),
        "n_samples": float(y_true.shape[0]),
    }
    for label, recall, seen in zip(labels.tolist(), recalls, present, strict=True):
        key = metric_key(label)
        base, i = key, 2
        while key in out:
            key, i = f"{base}_{i}", i + 1
        out[key] = float(recall) if seen else float("nan")
    return out


def confusion_matrix(
    y_true: Sequence[Any] | np.ndarray,
    y_pred: Sequence[Any] | np.ndarray,
    labels: Sequence[Any] | np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Counts of (true, predicted) pairs.

    Returns
    -------
    matrix : ndarray of int64, shape (n_labels, n_labels)
        ``matrix[i, j]``: trajectories of class ``labels[i]`` predicted as ``labels[j]``.
    labels : ndarray, shape (n_labels,)
    """
    y_true, y_pred, labels = _labels_and_arrays(y_true, y_pred, labels)
    matrix = _sk_confusion_matrix(y_true, y_pred, labels=labels).astype(np.int64)
    return matrix, labels


def plot_confusion_matrix(
    matrix: np.ndarray,
    labels: Sequence[Any] | np.ndarray,
    title: str = "",
    *,
    normalize: bool = True,
) -> Figure:
    """Heat map of a confusion matrix (rows: true class, columns: predicted), with counts.

    Colours show the row-normalised rate (recall on the diagonal) when ``normalize``; every cell
    with a count is annotated. Size and font scale with the number of classes, so 20 classes
    with names such as "pick up & throw" stay readable.

    Parameters
    ----------
    matrix : ndarray, shape (n_labels, n_labels)
    labels : sequence of length n_labels
    title : str
    normalize : bool, default=True

    Returns
    -------
    matplotlib.figure.Figure
        With an Agg canvas attached (``fig.savefig("cm.png")`` works without pyplot).
    """
    matrix = np.asarray(matrix)
    labels = [str(label) for label in labels]
    n = len(labels)
    if matrix.shape != (n, n):
        raise ConfigError(f"matrix must be {n} x {n} for {n} labels, got {matrix.shape}")
    rows = matrix.sum(axis=1, keepdims=True).astype(np.float64)
    rates = np.divide(matrix, rows, out=np.zeros(matrix.shape), where=rows > 0)
    colour = rates if normalize else matrix
    side = float(np.clip(2.0 + 0.45 * n, 4.0, 14.0))
    fig = Figure(figsize=(side + 1.5, side), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    image = ax.imshow(colour, cmap="Blues", vmin=0.0, vmax=1.0 if normalize else None)
    fig.colorbar(image, ax=ax, fraction=0.046, pad=0.02, label="rate" if normalize else "count")
    font = float(np.clip(11.0 - 0.2 * n, 6.0, 10.0))
    ax.set_xticks(
        np.arange(n), labels=labels, rotation=60, ha="right", rotation_mode="anchor", fontsize=font
    )
    ax.set_yticks(np.arange(n), labels=labels, fontsize=font)
    ax.set_xlabel("predicted class")
    ax.set_ylabel("true class")
    if title:
        ax.set_title(title)
    high = 0.5 * (colour.max() if colour.size and colour.max() > 0 else 1.0)
    for i in range(n):
        for j in range(n):
            if matrix[i, j]:
                colour_ij = "white" if colour[i, j] > high else "black"
                ax.text(
                    j,
                    i,
                    str(int(matrix[i, j])),
                    ha="center",
                    va="center",
                    fontsize=font,
                    color=colour_ij,
                )
    return fig
