"""Tests of aldmp_torch.recognition.metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.figure import Figure
from sklearn.metrics import balanced_accuracy_score, f1_score

from aldmp_torch.errors import ConfigError
from aldmp_torch.recognition.metrics import (
    classification_metrics,
    confusion_matrix,
    metric_key,
    plot_confusion_matrix,
)

MSR_ACTIONS = [
    "high arm wave", "horizontal arm wave", "hammer", "hand catch", "forward punch",
    "high throw", "draw x", "draw tick", "draw circle", "hand clap", "two hand wave",
    "side-boxing", "bend", "forward kick", "side kick", "jogging", "tennis swing",
    "tennis serve", "golf swing", "pick up & throw",
]  # fmt: skip


def test_hand_computed_example():
    y_true = ["a", "a", "b", "b", "c"]
    y_pred = ["a", "b", "b", "b", "a"]
    m = classification_metrics(y_true, y_pred)
    assert m["accuracy"] == pytest.approx(3 / 5)
    assert m["recall/a"] == pytest.approx(0.5)
    assert m["recall/b"] == pytest.approx(1.0)
    assert m["recall/c"] == pytest.approx(0.0)
    assert m["balanced_accuracy"] == pytest.approx(0.5)
    # F1: a = 0.5 (precision 1/2, recall 1/2), b = 0.8 (2/3, 1), c = 0
    assert m["macro_f1"] == pytest.approx((0.5 + 0.8 + 0.0) / 3)
    assert m["n_samples"] == 5.0
    assert all(isinstance(v, float) for v in m.values())


def test_agrees_with_sklearn_on_random_predictions():
    rng = np.random.default_rng(0)
    y_true = rng.integers(0, 7, 400)
    y_pred = np.where(rng.random(400) < 0.6, y_true, rng.integers(0, 7, 400))
    m = classification_metrics(y_true, y_pred)
    assert m["balanced_accuracy"] == pytest.approx(balanced_accuracy_score(y_true, y_pred))
    assert m["macro_f1"] == pytest.approx(f1_score(y_true, y_pred, average="macro"))
    assert sorted(k for k in m if k.startswith("recall/")) == [f"recall/{c}" for c in range(7)]


def test_fixed_labels_with_absent_class():
    m = classification_metrics([0, 0, 1], [0, 1, 1], labels=[0, 1, 2])
    assert math.isnan(m["recall/2"])
    assert m["balanced_accuracy"] == pytest.approx(0.75)
    with pytest.raises(ConfigError, match=r"labels \[5\] occur"):
        classification_metrics([0, 5], [0, 0], labels=[0, 1])
    with pytest.raises(ConfigError, match="empty"):
        classification_metrics([], [])
    with pytest.raises(ConfigError, match="shapes"):
        classification_metrics([0, 1], [0])


def test_metric_keys_are_mlflow_safe():
    assert metric_key("pick up & throw") == "recall/pick up _ throw"
    assert metric_key("side-boxing") == "recall/side-boxing"
    m = classification_metrics(["a&b", "a?b"], ["a&b", "a&b"])
    assert set(m) >= {"recall/a_b", "recall/a_b_2"}


def test_confusion_matrix_counts():
    y_true = np.array(["x", "x", "y", "z", "z", "z"])
    y_pred = np.array(["x", "y", "y", "z", "x", "z"])
    matrix, labels = confusion_matrix(y_true, y_pred)
    assert labels.tolist() == ["x", "y", "z"]
    np.testing.assert_array_equal(matrix, [[1, 1, 0], [0, 1, 0], [1, 0, 2]])
    assert matrix.dtype == np.int64
    fixed, fixed_labels = confusion_matrix(y_true, y_pred, labels=["z", "y", "x", "w"])
    assert fixed.shape == (4, 4) and fixed.sum() == 6 and fixed[0, 0] == 2
    assert fixed_labels.tolist() == ["z", "y", "x", "w"]


def test_plot_confusion_matrix_for_20_classes(tmp_path):
    rng = np.random.default_rng(1)
    y_true = rng.choice(MSR_ACTIONS, 300)
    y_pred = np.where(rng.random(300) < 0.7, y_true, rng.choice(MSR_ACTIONS, 300))
    matrix, labels = confusion_matrix(y_true, y_pred, MSR_ACTIONS)
    fig = plot_confusion_matrix(matrix, labels, "MSR Action3D, AL-DMP + linear SVM")
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_yticklabels()] == MSR_ACTIONS
    assert len(ax.texts) == int(np.count_nonzero(matrix))
    assert fig.get_size_inches()[1] >= 10  # grows with the number of classes
    path = tmp_path / "cm.png"
    fig.savefig(path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ConfigError, match="20 x 20"):
        plot_confusion_matrix(matrix[:3], labels)
    counts = plot_confusion_matrix(matrix, labels, normalize=False)
    assert counts.axes[0].images[0].get_array().max() == matrix.max()
