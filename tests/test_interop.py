"""scikit-learn, pandas and torch interoperability of TrajectorySet and the transformers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch
from sklearn.model_selection import GridSearchCV, StratifiedKFold, cross_val_score
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC
from torch.utils.data import DataLoader

from aldmp_torch.datasets import (
    TrajectoryDataset,
    TrajectorySet,
    collate_trajectories,
    load_long,
)
from aldmp_torch.errors import DataError
from aldmp_torch.features import ALDMPFeatures, DMPFeatures


def two_class_set(n_per_class=8, seed=0, timestamps=True):
    rng = np.random.default_rng(seed)
    pos, times, labels = [], [], []
    for c in range(2):
        for _ in range(n_per_class):
            n = int(rng.integers(30, 60))
            u = np.linspace(0, 1, n)
            bend = 0.8 if c else -0.8
            p = np.stack([u, bend * np.sin(np.pi * u), 0.1 * u], 1)
            pos.append(p + 0.01 * rng.normal(size=p.shape))
            times.append(np.sort(rng.uniform(0, 2, n)) + np.arange(n) * 1e-3)
            labels.append(["left", "right"][c])
    return TrajectorySet(pos, times if timestamps else None, labels=labels)


# ------------------------------------------------------------------ scikit-learn


def test_trajectory_set_indexes_as_scikit_learn_expects():
    from sklearn.utils import _safe_indexing
    from sklearn.utils.validation import _num_samples

    ts = two_class_set()
    assert _num_samples(ts) == len(ts) == ts.shape[0]
    part = _safe_indexing(ts, np.array([3, 0, 5]))
    assert isinstance(part, TrajectorySet) and part.ids.tolist() == ["3", "0", "5"]
    np.testing.assert_array_equal(part.timestamps[0], ts.timestamps[3])


def test_cross_val_score_on_a_trajectory_set():
    ts = two_class_set()
    pipe = make_pipeline(ALDMPFeatures(n_basis=6, dtype="float64"), StandardScaler(), SVC())
    scores = cross_val_score(pipe, ts, ts.labels, cv=StratifiedKFold(4))
    assert scores.shape == (4,) and scores.mean() > 0.9


def test_grid_search_on_a_trajectory_set():
    ts = two_class_set()
    pipe = make_pipeline(DMPFeatures(dtype="float64"), StandardScaler(), SVC())
    grid = GridSearchCV(pipe, {"dmpfeatures__n_basis": [4, 8], "svc__C": [1.0, 10.0]}, cv=3)
    grid.fit(ts, ts.labels)
    assert set(grid.best_params_) == {"dmpfeatures__n_basis", "svc__C"}
    assert grid.predict(ts).shape == (len(ts),)


# ------------------------------------------------------------------ timestamps absent


def test_duration_of_a_set_without_timestamps_uses_the_transformer_dt():
    rng = np.random.default_rng(0)
    X = [np.cumsum(rng.normal(size=(30, 2)), 0) for _ in range(3)]
    f = ALDMPFeatures(dt=0.01, extra=("duration",), dtype="float64")
    from_list = f.fit_transform(X)[:, -1]
    from_set = f.fit_transform(TrajectorySet(X))[:, -1]
    np.testing.assert_allclose(from_list, 0.29)
    np.testing.assert_allclose(from_set, 0.29)
    # a set that knows its own step uses it
    np.testing.assert_allclose(f.fit_transform(TrajectorySet(X, dt=0.02))[:, -1], 0.58)


def test_set_without_timestamps_round_trips_through_parquet(tmp_path):
    ts = TrajectorySet([np.zeros((4, 2)), np.ones((3, 2))], dt=0.5, name="plain")
    back = TrajectorySet.from_parquet(ts.to_parquet(tmp_path / "plain.parquet"))
    assert back.equals(ts) and back.timestamps is None and back.dt == 0.5
    assert "t" not in ts.to_long_columns()
    with pytest.raises(DataError, match="timestamps or dt, not both"):
        TrajectorySet([np.zeros((2, 1))], [np.arange(2.0)], dt=0.1)


def test_from_parquet_points_foreign_files_to_load_long(tmp_path):
    path = tmp_path / "foreign.parquet"
    pd.DataFrame({"trajectory_id": ["a"] * 3, "t": [0.0, 1, 2], "x": [0.0, 1, 2]}).to_parquet(path)
    with pytest.raises(DataError, match="load_long"):
        TrajectorySet.from_parquet(path)
    assert load_long(path).ids.tolist() == ["a"]


# ------------------------------------------------------------------ pandas


def long_frame(ts):
    return pd.DataFrame(ts.to_long_columns())


def test_load_long_reads_a_dataframe():
    ts = two_class_set()
    back = load_long(long_frame(ts))
    assert back.ids.tolist() == ts.ids.tolist() and back.labels.tolist() == ts.labels.tolist()
    for a, b in zip(back.positions, ts.positions, strict=True):
        np.testing.assert_array_equal(a, b)
    assert back.name == "DataFrame"


def test_load_long_names_the_dataframe_row_of_a_bad_cell():
    frame = pd.DataFrame(
        {"trajectory_id": ["a"] * 3 + ["b"] * 3, "t": [0, 1, 2] * 2, "x": [0, 1, "?", 0, 1, 2]}
    )
    with pytest.raises(DataError, match=r"row 2, trajectory 'a'.*value '\?' in column 'x'"):
        load_long(frame)
    with pytest.warns(UserWarning):
        assert load_long(frame, on_error="skip").ids.tolist() == ["b"]


def test_transformers_take_a_long_format_dataframe():
    ts = two_class_set()
    f = ALDMPFeatures(n_basis=6, dtype="float64")
    np.testing.assert_allclose(f.fit_transform(long_frame(ts)), f.fit_transform(ts), rtol=1e-12)


def test_export_trajectories_from_long_keeps_labels():
    from aldmp_torch.export import trajectories_from_long

    ts = two_class_set()
    got, problems = trajectories_from_long(long_frame(ts), ["x0", "x1", "x2"])
    assert problems == [] and got.labels.tolist() == ts.labels.tolist()


# ------------------------------------------------------------------ torch


@pytest.mark.parametrize("timestamps", [True, False])
def test_dataloader_over_a_trajectory_set(timestamps):
    ts = two_class_set(timestamps=timestamps)
    loader = DataLoader(
        TrajectoryDataset(ts), batch_size=5, shuffle=False, collate_fn=collate_trajectories
    )
    batches = list(loader)
    assert [len(b["ids"]) for b in batches] == [5, 5, 5, 1]
    first = batches[0]
    k = int(ts.lengths[:5].max())
    assert first["positions"].shape == (5, k, 3) and first["positions"].dtype == torch.float32
    assert first["lengths"].tolist() == ts.lengths[:5].tolist()
    assert first["labels"] == ts.labels[:5].tolist() and first["ids"] == ts.ids[:5].tolist()
    n0 = int(ts.lengths[0])
    np.testing.assert_allclose(first["positions"][0, :n0].numpy(), ts.positions[0], rtol=1e-6)
    assert bool((first["positions"][0, n0:] == first["positions"][0, n0 - 1]).all())
    if timestamps:
        assert first["timestamps"].shape == (5, k)
        np.testing.assert_allclose(first["timestamps"][0, :n0].numpy(), ts.timestamps[0])
    else:
        assert first["timestamps"] is None


def test_collate_gives_integer_labels_as_a_tensor():
    ts = TrajectorySet([np.zeros((3, 1)), np.ones((5, 1))], labels=[0, 1], dt=0.1)
    batch = collate_trajectories([TrajectoryDataset(ts, dtype=torch.float64)[i] for i in (1, 0)])
    assert batch["labels"].tolist() == [1, 0] and batch["index"].tolist() == [1, 0]
    assert batch["positions"].dtype == torch.float64
    np.testing.assert_allclose(batch["timestamps"][1, :3].numpy(), [0.0, 0.1, 0.2])


def test_train_test_split_of_a_trajectory_set_keeps_its_parts_together():
    from sklearn.model_selection import train_test_split

    ts = two_class_set()
    train, test, y_train, y_test = train_test_split(
        ts, ts.labels, test_size=0.25, stratify=ts.labels, random_state=0
    )
    assert isinstance(train, TrajectorySet) and len(train) + len(test) == len(ts)
    assert train.labels.tolist() == list(y_train) and test.labels.tolist() == list(y_test)
    assert set(train.ids) | set(test.ids) == set(ts.ids)
    np.testing.assert_array_equal(train[0][1], ts.timestamps[ts.index_of(train.ids[0])])
