"""Tests of the TrajectorySet container: structure checks, subsetting, splits, padding, storage."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from aldmp_torch.datasets import TrajectorySet, concat, find_sample_problems
from aldmp_torch.errors import DataError
from aldmp_torch.problems import Problem


def make_set(dtype=np.float64, labels="int", seed=0, n=7, d=3) -> TrajectorySet:
    rng = np.random.default_rng(seed)
    lengths = rng.integers(2, 12, size=n)
    positions = [rng.normal(size=(k, d)).astype(dtype) for k in lengths]
    timestamps = [np.cumsum(rng.uniform(0.01, 0.1, size=k)) for k in lengths]
    lab = {
        "int": np.arange(n) % 3 + 1,
        "str": np.asarray(["reach", "wave", "throw"])[np.arange(n) % 3],
        None: None,
    }[labels]
    return TrajectorySet(
        positions,
        timestamps,
        labels=lab,
        groups=[f"s{i % 2}" for i in range(n)],
        queries=rng.normal(size=(n, 2)),
        ids=[f"traj-{i}" for i in range(n)],
        coord_names=[f"c{j}" for j in range(d)],
        metadata={"fps": 15.0, "units": "m", "nested": {"a": [1, 2, None]}},
        name="toy",
    )


# ---------------------------------------------------------------- construction


def test_defaults():
    ts = TrajectorySet([np.zeros((4, 2)), np.ones((2, 2))])
    assert len(ts) == 2 and ts.dim == 2
    # no timestamps are invented: uniform sampling with the consumer's step
    assert ts.timestamps is None and not ts.has_timestamps and ts.dt is None
    np.testing.assert_array_equal(ts.sample_times(dt=0.5)[0], [0.0, 0.5, 1.0, 1.5])
    assert ts.ids.tolist() == ["0", "1"]
    assert ts.coord_names == ["x0", "x1"]
    assert ts.labels is None and ts.groups is None and ts.queries is None
    assert ts.metadata == {} and ts.name == ""


def test_int_positions_become_float64_and_float32_stays():
    assert TrajectorySet([np.arange(6).reshape(3, 2)]).dtype == np.float64
    assert TrajectorySet([np.zeros((3, 2), np.float32)]).dtype == np.float32


def test_one_dimensional_and_3d_input():
    ts = TrajectorySet([np.arange(5.0)])
    assert ts.positions[0].shape == (5, 1)
    ts3 = TrajectorySet(torch.zeros(4, 6, 2), timestamps=torch.arange(6.0).repeat(4, 1))
    assert len(ts3) == 4 and ts3.positions[0].shape == (6, 2)


def test_label_kinds():
    assert TrajectorySet([np.zeros((2, 1))] * 2, labels=[1, 2]).labels.dtype == np.int64
    assert TrajectorySet([np.zeros((2, 1))] * 2, labels=["a", "b"]).labels.dtype.kind == "U"
    assert TrajectorySet([np.zeros((2, 1))] * 2, labels=[0.5, 1]).labels.dtype == np.float64
    with pytest.raises(DataError, match="mix types"):
        TrajectorySet([np.zeros((2, 1))] * 2, labels=[1, "b"])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"positions": [np.zeros((3, 2)), np.zeros((3, 3))]}, "different dimensions"),
        ({"positions": [np.zeros((3, 2))], "timestamps": [np.arange(2.0)]}, "3 positions but 2"),
        ({"positions": [np.zeros((0, 2))]}, "no samples"),
        ({"positions": [np.zeros((3, 2))] * 2, "ids": ["a", "a"]}, "unique"),
        ({"positions": [np.zeros((3, 2))] * 2, "labels": [1]}, r"shape \(2,\)"),
        ({"positions": [np.zeros((3, 2))] * 2, "queries": np.zeros((3, 2))}, "queries"),
        ({"positions": [np.zeros((3, 2))], "coord_names": ["a"]}, "different dimensions"),
        ({"positions": [np.zeros((3, 2))], "coord_names": ["a", "a"]}, "unique"),
    ],
)
def test_structure_is_checked(kwargs, match):
    with pytest.raises(DataError, match=match):
        TrajectorySet(**kwargs)


# ---------------------------------------------------------------- indexing and splits


def test_getitem_and_subset():
    ts = make_set()
    p, t = ts[2]
    assert p is ts.positions[2] and t is ts.timestamps[2]
    p_last, _ = ts[-1]
    assert p_last is ts.positions[-1]
    sub = ts[np.array([4, 1])]
    assert sub.ids.tolist() == ["traj-4", "traj-1"]
    assert sub.labels.tolist() == [ts.labels[4], ts.labels[1]]
    np.testing.assert_array_equal(sub.queries, ts.queries[[4, 1]])
    np.testing.assert_array_equal(sub.positions[0], ts.positions[4])
    mask = ts.labels == 1
    assert ts.subset(mask).ids.tolist() == ts.ids[mask].tolist()
    assert ts[1:3].ids.tolist() == ["traj-1", "traj-2"]
    assert sub.metadata == ts.metadata and sub.name == ts.name
    empty = ts.subset(np.zeros(len(ts), dtype=bool))
    assert len(empty) == 0 and empty.labels.dtype == np.int64 and empty.dim == 3
    with pytest.raises(IndexError):
        ts[len(ts)]
    with pytest.raises(DataError, match="mask"):
        ts.subset(np.ones(3, dtype=bool))


def test_stratified_split_keeps_every_class_in_train():
    rng = np.random.default_rng(1)
    labels = np.repeat([1, 2, 3, 4], [1, 2, 5, 10])
    ts = TrajectorySet([rng.normal(size=(4, 2)) for _ in labels], labels=labels)
    for frac in (0.05, 0.2, 0.5, 0.9):
        train, test = ts.stratified_split(frac, seed=3)
        assert set(train.labels.tolist()) == {1, 2, 3, 4}
        assert len(train) + len(test) == len(ts)
        assert not set(train.ids) & set(test.ids)
        # every class with at least two members is also tested
        assert {2, 3, 4} <= set(test.labels.tolist())
    a, _ = ts.stratified_split(0.5, seed=7)
    b, _ = ts.stratified_split(0.5, seed=7)
    assert a.ids.tolist() == b.ids.tolist()
    train, _ = ts.stratified_split(0.5, seed=0)
    counts = dict(zip(*np.unique(train.labels, return_counts=True), strict=True))
    assert counts == {1: 1, 2: 1, 3: 2, 4: 5}  # round(0.5 * 5) = 2 (banker's rounding)
    with pytest.raises(DataError, match="train_fraction"):
        ts.stratified_split(1.0)


# ---------------------------------------------------------------- conversion


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_to_padded(dtype):
    ts = make_set()
    pos, tim, lens = ts.to_padded(dtype=dtype)
    k = int(ts.lengths.max())
    assert pos.shape == (len(ts), k, ts.dim) and tim.shape == (len(ts), k)
    assert pos.dtype == dtype and tim.dtype == dtype and lens.dtype == torch.long
    for b, (p, t) in enumerate(ts):
        n = p.shape[0]
        assert lens[b] == n
        torch.testing.assert_close(pos[b, :n], torch.as_tensor(p, dtype=dtype))
        torch.testing.assert_close(tim[b, :n], torch.as_tensor(t, dtype=dtype))
        # padding repeats the last sample
        assert torch.equal(pos[b, n:], pos[b, n - 1 : n].expand(k - n, -1))
        assert torch.all(tim[b, n:] == tim[b, n - 1])


def test_padded_round_trip_and_replace():
    ts = make_set()
    pos, tim, lens = ts.to_padded()
    back = TrajectorySet.from_padded(pos, tim, lens, ids=ts.ids)
    for a, b in zip(back.positions, ts.positions, strict=True):
        np.testing.assert_array_equal(a, b)
    doubled = ts.replace(positions=2 * pos, timestamps=tim, lengths=lens)
    assert doubled.ids.tolist() == ts.ids.tolist()
    assert doubled.labels.tolist() == ts.labels.tolist()
    np.testing.assert_allclose(doubled.positions[3], 2 * ts.positions[3])
    shifted = ts.replace(positions=[p + 1 for p in ts.positions])
    np.testing.assert_array_equal(shifted.timestamps[0], ts.timestamps[0])
    with pytest.raises(DataError, match="pass timestamps"):
        ts.replace(positions=[p[:1] for p in ts.positions])
    with pytest.raises(DataError, match="unknown fields"):
        ts.replace(colour="red")


def test_concat():
    a, b = make_set(seed=0), make_set(seed=1)
    with pytest.raises(DataError, match="prefix_ids"):
        concat([a, b])
    b.name = "other"
    both = concat([a, b], prefix_ids=True)
    assert len(both) == len(a) + len(b)
    assert both.ids[0] == "toy/traj-0" and both.ids[-1] == f"other/traj-{len(b) - 1}"
    assert both.labels.tolist() == a.labels.tolist() + b.labels.tolist()
    assert both.metadata == a.metadata
    with pytest.raises(DataError, match="coordinates"):
        concat([a, a.replace(coord_names=["u", "v", "w"], ids=[f"z{i}" for i in range(len(a))])])
    with pytest.raises(DataError, match="kinds"):
        concat([a, make_set(labels="str", seed=2)], prefix_ids=True)


# ---------------------------------------------------------------- checks and identity


def test_validate_names_trajectory_and_sample():
    good = np.zeros((6, 2))
    nan = np.arange(12.0).reshape(6, 2)
    nan[2:4, 1] = np.nan
    ts = TrajectorySet(
        [good, nan, good, np.zeros((1, 2))],
        [np.arange(6.0), np.arange(6.0), np.array([0, 1, 1, 2, 1.5, 3.0]), np.zeros(1)],
        ids=["ok", "nan", "time", "single"],
    )
    problems = ts.validate()
    by_id = {}
    for p in problems:
        by_id.setdefault(p.trajectory_id, []).append(p)
    assert "ok" not in by_id
    (p_nan,) = by_id["nan"]
    assert p_nan.index == 1 and p_nan.sample == 2 and "samples 2-3" in p_nan.reason
    assert [(p.sample, p.code) for p in by_id["time"]] == [
        (2, Problem.NOT_INCREASING),
        (4, Problem.NOT_INCREASING),
    ]
    assert "t[4] = 1.5 <= t[3] = 2" in by_id["time"][1].reason
    (p_single,) = by_id["single"]
    assert p_single.sample is None and p_single.code is Problem.TOO_FEW_SAMPLES
    assert "too few samples (1)" in p_single.reason
    assert "trajectory 'nan'" in p_nan.describe()


def test_find_sample_problems_on_clean_input():
    assert find_sample_problems(np.zeros((5, 3)), np.linspace(0, 1, 5)) == []


def test_fingerprint_follows_content():
    ts = make_set()
    assert ts.fingerprint() == make_set().fingerprint()
    changed = ts.replace(positions=[p.copy() for p in ts.positions])
    changed.positions[2][1, 0] += 1e-12
    assert changed.fingerprint() != ts.fingerprint()
    assert ts.replace(labels=ts.labels[::-1]).fingerprint() != ts.fingerprint()
    assert ts.replace(name="renamed").fingerprint() == ts.fingerprint()
    as32 = ts.replace(positions=[p.astype(np.float32) for p in ts.positions])
    assert as32.fingerprint() != ts.fingerprint()


# ---------------------------------------------------------------- storage


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("labels", ["int", "str", None])
def test_parquet_round_trip_is_exact(tmp_path, dtype, labels):
    ts = make_set(dtype=dtype, labels=labels)
    ts.positions[1][0, 0] = np.nan  # stored data may be bad; storage must not change it
    path = ts.to_parquet(tmp_path / "set.parquet")
    back = TrajectorySet.from_parquet(path)
    assert back.equals(ts)
    assert back.fingerprint() == ts.fingerprint()
    assert back.dtype == dtype
    if labels == "int":
        assert back.labels.dtype == np.int64
    elif labels == "str":
        assert back.labels.dtype.kind == "U"
    else:
        assert back.labels is None
    table = pq.read_table(path)
    assert table.num_rows == int(ts.lengths.sum())
    expected = ["trajectory_id", "t", "c0", "c1", "c2"]
    expected += ["label"] if labels else []
    expected += ["subject", "q0", "q1"]
    assert table.column_names == expected


def test_parquet_round_trip_of_empty_and_minimal_sets(tmp_path):
    minimal = TrajectorySet([np.zeros((1, 1))])
    assert TrajectorySet.from_parquet(minimal.to_parquet(tmp_path / "m.parquet")).equals(minimal)
    empty = make_set().subset([])
    back = TrajectorySet.from_parquet(empty.to_parquet(tmp_path / "e.parquet"))
    assert back.equals(empty) and back.labels.dtype == np.int64


def test_parquet_rejects_unserializable_metadata_and_reserved_names(tmp_path):
    ts = make_set().replace(metadata={"bad": object()})
    with pytest.raises(DataError, match="JSON"):
        ts.to_parquet(tmp_path / "x.parquet")
    clash = TrajectorySet([np.zeros((2, 2))], coord_names=["t", "y"])
    with pytest.raises(DataError, match="reserved"):
        clash.to_parquet(tmp_path / "y.parquet")


def test_unreadable_parquet(tmp_path):
    bad = tmp_path / "bad.parquet"
    bad.write_text("not parquet")
    with pytest.raises(DataError, match="cannot read"):
        TrajectorySet.from_parquet(bad)


@settings(max_examples=25, deadline=None)
@given(
    lengths=st.lists(st.integers(1, 6), min_size=1, max_size=5),
    d=st.integers(1, 3),
    str_labels=st.booleans(),
    data=st.data(),
)
def test_parquet_round_trip_property(tmp_path_factory, lengths, d, str_labels, data):
    floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
    positions = [
        np.asarray(data.draw(st.lists(floats, min_size=k * d, max_size=k * d))).reshape(k, d)
        for k in lengths
    ]
    text = st.text(min_size=0, max_size=4)
    label_strategy = text if str_labels else st.integers(-(2**40), 2**40)
    labels = [data.draw(label_strategy) for _ in lengths]
    ids = data.draw(
        st.lists(
            st.text(min_size=1, max_size=5),
            min_size=len(lengths),
            max_size=len(lengths),
            unique=True,
        )
    )
    ts = TrajectorySet(positions, labels=labels, ids=ids)
    path = tmp_path_factory.mktemp("rt") / "p.parquet"
    assert TrajectorySet.from_parquet(ts.to_parquet(path)).equals(ts)


def test_list_of_complex_arrays_is_refused_not_cast():
    with pytest.raises(DataError, match=r"positions of trajectory 1 are complex \(complex128\)"):
        TrajectorySet([np.zeros((3, 2)), np.ones((3, 2), dtype=complex)])
    with pytest.raises(DataError, match="timestamps are complex"):
        TrajectorySet([np.zeros((3, 2))], [np.arange(3) + 0j])


def test_list_of_text_arrays_is_refused_with_the_trajectory():
    with pytest.raises(DataError, match="positions of trajectory 0 must be numeric"):
        TrajectorySet([np.array([["a", "b"], ["c", "d"]])])


def test_set_with_dt_and_no_timestamps_keeps_both_through_subset_and_concat():
    ts = TrajectorySet([np.zeros((4, 2)), np.ones((3, 2))], dt=0.1, ids=["a", "b"])
    part = ts.subset([1])
    assert part.timestamps is None and part.dt == 0.1
    joined = concat([ts.subset([0]), part])
    assert joined.dt == 0.1 and joined.ids.tolist() == ["a", "b"]
    pos, t, lengths = ts.to_padded()
    np.testing.assert_allclose(t[0].numpy(), [0.0, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(t[1].numpy(), [0.0, 0.1, 0.2, 0.2])  # padding repeats the last
    assert TrajectorySet([np.zeros((2, 1))]).to_padded()[1] is None
    with pytest.raises(DataError, match="timestamps and sets without"):
        concat([ts, TrajectorySet([np.zeros((2, 2))], [np.arange(2.0)], ids=["c"])])
