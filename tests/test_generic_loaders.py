"""Tests of the generic loaders: long-format CSV/Parquet and C3D, with precise problem reports."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from aldmp_torch.datasets import (
    SkippedTrajectoriesWarning,
    TrajectorySet,
    available_datasets,
    load_c3d,
    load_csv,
    load_dataset,
    load_long,
)
from aldmp_torch.datasets._paths import repo_root
from aldmp_torch.errors import ConfigError, DataError, DatasetNotFoundError, TrajectoryProblem
from aldmp_torch.problems import Problem

ROOT = repo_root()


def write_csv(path: Path, rows: list[dict]) -> Path:
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def traj_rows(tid, t, xy, label="a", subject="s1"):
    return [
        {"trajectory_id": tid, "t": ti, "x": p[0], "y": p[1], "label": label, "subject": subject}
        for ti, p in zip(t, xy, strict=True)
    ]


@pytest.fixture
def bad_csv(tmp_path):
    """A CSV with two good trajectories and one of each kind of problem.

    Row numbers: header is row 1; the data rows follow in this order.
    """
    line = np.stack([np.linspace(0, 1, 5), np.linspace(0, 2, 5)], axis=1)
    rows = []
    rows += traj_rows("good1", [0, 1, 2, 3, 4], line)  # rows 2-6
    nan = line.copy()
    nan[1:3, 0] = np.nan
    rows += traj_rows("nan", [0, 1, 2, 3, 4], nan)  # rows 7-11, NaN in rows 8-9
    rows += traj_rows("back", [0, 1, 2, 1.5, 4], line)  # rows 12-16, decreasing at row 15
    rows += traj_rows("dup", [0, 1, 1, 2, 3], line)  # rows 17-21, duplicate at row 19
    rows += traj_rows("single", [0], line[:1])  # row 22
    rows += traj_rows("relabel", [0, 1, 2, 3, 4], line)  # rows 23-27
    rows[-1]["label"] = "b"  # label changes at row 27
    rows += traj_rows("good2", [0, 0.5, 1, 1.5, 2], 2 * line, label="b", subject="s2")  # 28-32
    return write_csv(tmp_path / "bad.csv", rows)


# ---------------------------------------------------------------- the example file


def test_example_file_matches_its_generator():
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        from make_example_data import make_example
    finally:
        sys.path.pop(0)
    expected = make_example()
    ts = load_long()  # path=None: the example file of the repository
    assert ts.ids.tolist() == expected.ids.tolist()
    assert ts.labels.tolist() == expected.labels.tolist()
    assert ts.groups.tolist() == expected.groups.tolist()
    assert ts.coord_names == ["x", "y", "z"]
    np.testing.assert_allclose(ts.queries, expected.queries, atol=1e-9)
    for a, b in zip(ts.positions, expected.positions, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)
    for a, b in zip(ts.timestamps, expected.timestamps, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)
    assert ts.validate() == [] and ts.metadata["skipped"] == []
    assert set(ts.classes) == {"reach", "lift", "circle"}


def test_load_dataset_registry():
    assert {"csv", "msr_action3d", "lasa", "roag", "kuka", "panda", "c3d"} <= set(
        available_datasets()
    )
    ts = load_dataset("csv", path=ROOT / "data" / "example_trajectories.csv")
    assert len(ts) == 18
    with pytest.raises(ConfigError, match="unknown data set"):
        load_dataset("nope")


def test_parquet_long_format_is_read_by_the_generic_loader(tmp_path):
    ts = load_long()
    path = ts.to_parquet(tmp_path / "example.parquet")
    back = load_long(path)
    assert back.ids.tolist() == ts.ids.tolist()
    assert back.labels.tolist() == ts.labels.tolist()
    np.testing.assert_array_equal(back.queries, ts.queries)
    for a, b in zip(back.positions, ts.positions, strict=True):
        np.testing.assert_array_equal(a, b)
    # and from_parquet restores it exactly
    assert TrajectorySet.from_parquet(path).equals(ts)


def test_integer_labels_stay_integers_and_coords_are_selectable(tmp_path):
    rows = []
    for i in range(3):
        for k in range(4):
            rows.append(
                {"trajectory_id": i, "t": k * 0.1, "a": k, "b": -k, "c": 2 * k, "label": i % 2 + 1}
            )
    path = write_csv(tmp_path / "ints.csv", rows)
    ts = load_csv(path, coords=["c", "a"], group_column=None)
    assert ts.labels.dtype == np.int64 and ts.labels.tolist() == [1, 2, 1]
    assert ts.ids.tolist() == ["0", "1", "2"]
    assert ts.coord_names == ["c", "a"]
    np.testing.assert_array_equal(ts.positions[1][:, 0], [0, 2, 4, 6])
    assert ts.groups is None and ts.queries is None


# ---------------------------------------------------------------- bad input


def test_bad_trajectories_are_reported_precisely(bad_csv):
    with pytest.raises(DataError) as info:
        load_long(bad_csv)
    problems = {p.trajectory_id: p for p in info.value.problems}
    assert set(problems) == {"nan", "back", "dup", "single", "relabel"}
    assert all(p.source == str(bad_csv) for p in problems.values())
    assert (problems["nan"].row, problems["nan"].sample) == (8, 1)
    assert "samples 1-2" in problems["nan"].reason
    assert (problems["back"].row, problems["back"].sample) == (15, 3)
    assert problems["back"].code is Problem.NOT_INCREASING
    assert (problems["dup"].row, problems["dup"].sample) == (19, 2)
    assert problems["dup"].code is Problem.NOT_INCREASING
    assert problems["single"].row == 22 and "too few samples (1)" in problems["single"].reason
    assert problems["relabel"].row == 27 and "label changes" in problems["relabel"].reason
    assert "row 15" in str(info.value) and "trajectory 'back'" in str(info.value)
    assert "on_error='skip'" in str(info.value)


def test_skip_keeps_the_good_ones_and_lists_the_rest(bad_csv):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ts = load_long(bad_csv, on_error="skip")
    summary = [w for w in caught if issubclass(w.category, SkippedTrajectoriesWarning)]
    assert len(summary) == 1 and "skipped 5" in str(summary[0].message)
    assert ts.ids.tolist() == ["good1", "good2"]
    assert ts.labels.tolist() == ["a", "b"] and ts.groups.tolist() == ["s1", "s2"]
    skipped = ts.metadata["skipped"]  # the problem objects themselves, not dicts
    assert all(isinstance(s, TrajectoryProblem) for s in skipped)
    assert {s.trajectory_id for s in skipped} == {"nan", "back", "dup", "single", "relabel"}
    assert all(s.source == str(bad_csv) for s in skipped)


def test_missing_column_is_named(tmp_path):
    rows = [{"trajectory_id": "a", "x": 1.0, "y": 2.0}, {"trajectory_id": "a", "x": 2.0, "y": 3.0}]
    path = write_csv(tmp_path / "no_t.csv", rows)
    with pytest.raises(DataError, match=r"missing column\(s\) \['t'\]") as info:
        load_long(path)
    (problem,) = info.value.problems
    assert problem.source == str(path) and problem.row == 1
    with pytest.raises(DataError, match=r"\['z'\]"):
        load_long(path, time_column=None, coords=["x", "z"])
    ts = load_long(path, time_column=None)
    assert ts.timestamps is None and ts.dt is None  # no time column: no invented timestamps
    assert load_long(path, time_column=None, dt=0.01).dt == 0.01


def test_non_numeric_values_and_rows_without_id(tmp_path):
    path = tmp_path / "text.csv"
    path.write_text("trajectory_id,t,x\na,0,1.0\na,1,oops\na,2,3.0\n")
    with pytest.raises(DataError, match=r"row 3, trajectory 'a'.*value 'oops' in column 'x'"):
        load_long(path, coords=["x"])
    path.write_text("trajectory_id,t,x\na,0,1.0\na,1,2.0\n,2,3.0\nb,0,1\nb,1,2\n")
    with pytest.raises(DataError, match="without 'trajectory_id'") as info:
        load_long(path)
    assert info.value.problems[0].row == 4
    with pytest.warns(SkippedTrajectoriesWarning):
        ts = load_long(path, on_error="skip")
    assert ts.ids.tolist() == ["a", "b"] and ts.lengths.tolist() == [2, 2]


def test_folder_with_unreadable_and_incomplete_files(tmp_path, bad_csv):
    folder = tmp_path / "many"
    folder.mkdir()
    line = np.stack([np.linspace(0, 1, 4)] * 2, axis=1)
    write_csv(folder / "a.csv", traj_rows("r1", [0, 1, 2, 3], line))
    pd.DataFrame(traj_rows("r1", [0, 1, 2, 3], line)).drop(columns="label").to_csv(
        folder / "b.csv", index=False
    )
    (folder / "c.parquet").write_bytes(b"\x00\x01 definitely not parquet")
    with pytest.warns(SkippedTrajectoriesWarning) as record:
        ts = load_long(folder, on_error="skip")
    assert ts.ids.tolist() == ["a/r1"]
    message = str(record[0].message)
    assert "b.csv" in message and "['label']" in message
    assert "c.parquet" in message and "cannot read" in message
    with pytest.raises(DataError):
        load_long(folder)


def test_nothing_good_left_raises_even_when_skipping(tmp_path):
    path = write_csv(tmp_path / "one.csv", traj_rows("only", [0], np.zeros((1, 2))))
    with pytest.raises(DataError, match="nothing left"):
        load_long(path, on_error="skip")


def test_missing_files_and_bad_options(tmp_path):
    with pytest.raises(DatasetNotFoundError, match="does not exist"):
        load_long(tmp_path / "nowhere.csv")
    with pytest.raises(DatasetNotFoundError, match="no .csv"):
        load_long(tmp_path)
    with pytest.raises(ConfigError, match="on_error"):
        load_long(on_error="ignore")


# ---------------------------------------------------------------- C3D


def write_c3d(path: Path, points_mm: np.ndarray, labels: list[str], rate: float, lost=()):
    """Write a C3D file: points_mm (F, M, 3); lost = (marker, first, stop) frame ranges."""
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    n_frames, n_markers, _ = points_mm.shape
    pts = np.ones((4, n_markers, n_frames))
    pts[:3] = np.transpose(points_mm, (2, 1, 0))
    residuals = np.zeros((1, n_markers, n_frames))
    for m, a, b in lost:
        residuals[0, m, a:b] = -1.0
    c["data"]["points"] = pts
    c["data"]["meta_points"] = {
        "residuals": residuals,
        "camera_masks": np.zeros((7, n_markers, n_frames), dtype=bool),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    c.write(str(path))
    return path


@pytest.fixture
def c3d_folder(tmp_path):
    rng = np.random.default_rng(0)
    frames = 30
    hand = np.cumsum(rng.normal(size=(frames, 3)), axis=0) * 10 + 500  # mm
    elbow = hand - 300
    head = np.full((frames, 3), 1600.0)
    pts = np.stack([head, elbow, hand], axis=1)
    write_c3d(tmp_path / "mocap" / "throw" / "t1.c3d", pts, ["head", "elbow", "hand"], 100.0)
    write_c3d(
        tmp_path / "mocap" / "throw" / "t2.c3d",
        pts,
        ["head", "elbow", "hand"],
        100.0,
        lost=[(2, 0, 2), (2, 10, 13)],
    )
    write_c3d(tmp_path / "mocap" / "swing" / "s1.c3d", pts[:20], ["head", "elbow", "hand"], 200.0)
    (tmp_path / "mocap" / "swing" / "broken.c3d").write_bytes(b"not a c3d file at all")
    return tmp_path / "mocap", pts


def test_c3d_markers_units_rate_and_labels(c3d_folder):
    folder, pts = c3d_folder
    ts = load_c3d(folder / "throw" / "t1.c3d", markers=["hand", "elbow"], label="parent")
    assert ts.coord_names == ["hand_x", "hand_y", "hand_z", "elbow_x", "elbow_y", "elbow_z"]
    np.testing.assert_allclose(ts.positions[0][:, :3], pts[:, 2] / 1000, rtol=1e-6)
    np.testing.assert_allclose(ts.positions[0][:, 3:], pts[:, 1] / 1000, rtol=1e-6)
    np.testing.assert_allclose(ts.timestamps[0], np.arange(30) / 100.0)
    assert ts.labels.tolist() == ["throw"] and ts.ids.tolist() == ["t1"]
    with pytest.raises(DataError, match=r"markers \['wrist'\] not in the file"):
        load_c3d(folder / "throw" / "t1.c3d", markers=["wrist"])


def test_c3d_missing_markers_are_reported_or_repaired(c3d_folder):
    folder, pts = c3d_folder
    with pytest.raises(DataError) as info:
        load_c3d(folder, markers=["hand"], label="parent")
    problems = info.value.problems
    by_id = {}
    for p in problems:
        by_id.setdefault(p.trajectory_id, []).append(p)
    assert [(p.sample, p.reason) for p in by_id["throw/t2"]] == [
        (0, "marker 'hand' missing (residual < 0 or NaN) in frames 0-1"),
        (10, "marker 'hand' missing (residual < 0 or NaN) in frames 10-12"),
    ]
    assert "cannot read C3D file" in by_id["swing/broken"][0].reason
    with pytest.warns(SkippedTrajectoriesWarning):
        ts = load_c3d(folder, markers=["hand"], label="parent", on_error="skip")
    assert ts.ids.tolist() == ["swing/s1", "throw/t1"]
    np.testing.assert_allclose(ts.timestamps[0], np.arange(20) / 200.0)
    assert ts.metadata["frame_rate"] == {"swing/s1": 200.0, "throw/t1": 100.0}
    # interpolate: the two leading frames are cut, the inner gap filled linearly in time
    fixed = load_c3d(folder / "throw" / "t2.c3d", markers=["hand"], missing="interpolate")
    p, t = fixed[0]
    assert p.shape == (28, 3) and np.isfinite(p).all()
    np.testing.assert_allclose(t[0], 0.02)
    true = pts[:, 2] / 1000
    np.testing.assert_allclose(p[:8], true[2:10], rtol=1e-6)
    expected_gap = true[9] + (true[13] - true[9]) * (np.arange(1, 4) / 4)[:, None]
    np.testing.assert_allclose(p[8:11], expected_gap, rtol=1e-6)
    with pytest.raises(DataError, match="inside the trajectory"):
        load_c3d(folder / "throw" / "t2.c3d", markers=["hand"], missing="trim")
    # only the other markers: nothing is missing
    assert len(load_c3d(folder / "throw" / "t2.c3d", markers=["head"])) == 1


# ---------------------------------------------------------------- silent-garbage battery (issue 11)


def _example_with_bad_cell(tmp_path, value="oops"):
    """The example file with one coordinate cell replaced: returns path, row, id."""
    df = pd.read_csv(repo_root() / "data" / "example_trajectories.csv")
    k = 40
    df["x"] = df["x"].astype(object)
    df.loc[k, "x"] = value
    path = tmp_path / "one_bad_cell.csv"
    df.to_csv(path, index=False)
    return path, k + 2, str(df.loc[k, "trajectory_id"])


def test_csv_with_one_non_numeric_coordinate_cell_keeps_the_column_and_names_the_cell(tmp_path):
    path, row, tid = _example_with_bad_cell(tmp_path)
    with pytest.raises(DataError) as info:
        load_long(path)
    (problem,) = info.value.problems
    assert problem.code is Problem.BAD_CELL
    assert (problem.source, problem.row, problem.trajectory_id) == (str(path), row, tid)
    assert "'oops'" in problem.reason and "column 'x'" in problem.reason
    assert f"row {row}, trajectory '{tid}'" in str(info.value)


def test_csv_with_one_non_numeric_coordinate_cell_skips_that_trajectory_only(tmp_path):
    path, _, tid = _example_with_bad_cell(tmp_path)
    full = load_long()
    with pytest.warns(SkippedTrajectoriesWarning, match=tid):
        ts = load_long(path, on_error="skip")
    assert ts.coord_names == ["x", "y", "z"] == full.coord_names
    assert ts.ids.tolist() == [i for i in full.ids.tolist() if i != tid]
    for i in ts.ids:
        np.testing.assert_array_equal(
            ts.positions[ts.index_of(i)], full.positions[full.index_of(i)]
        )


def test_text_column_is_not_a_coordinate(tmp_path):
    rows = [
        {"trajectory_id": "a", "t": k, "x": float(k), "hand": "left", "note": ""} for k in range(4)
    ]
    ts = load_long(write_csv(tmp_path / "text_col.csv", rows))
    assert ts.coord_names == ["x"]


def test_trajectory_id_repeated_with_continuing_time_is_reported(tmp_path):
    line = np.stack([np.linspace(0, 1, 4)] * 2, axis=1)
    rows = (
        traj_rows("a", [0, 1, 2, 3], line)
        + traj_rows("b", [0, 1, 2, 3], line)
        + traj_rows("a", [4, 5, 6, 7], line + 1)  # rows 10-13: a second recording named "a"
    )
    path = write_csv(tmp_path / "repeated.csv", rows)
    with pytest.raises(DataError) as info:
        load_long(path)
    (problem,) = info.value.problems
    assert problem.code is Problem.REPEATED_ID and problem.trajectory_id == "a"
    assert problem.row == 10 and "rows 2-5, rows 10-13" in problem.reason
    with pytest.warns(SkippedTrajectoriesWarning):
        assert load_long(path, on_error="skip").ids.tolist() == ["b"]


def test_rows_interleaved_sample_by_sample_are_one_trajectory(tmp_path):
    line = np.stack([np.linspace(0, 1, 4)] * 2, axis=1)
    a, b = traj_rows("a", [0, 1, 2, 3], line), traj_rows("b", [0, 1, 2, 3], line)
    rows = [r for pair in zip(a, b, strict=True) for r in pair]  # sorted by time
    ts = load_long(write_csv(tmp_path / "by_time.csv", rows))
    assert ts.ids.tolist() == ["a", "b"] and ts.lengths.tolist() == [4, 4]


def test_skip_warning_points_at_the_line_that_called_the_loader(bad_csv):
    with pytest.warns(SkippedTrajectoriesWarning) as record:
        load_long(bad_csv, on_error="skip")
    assert record[0].filename == __file__


def test_skipped_problems_survive_the_parquet_round_trip_as_objects(bad_csv, tmp_path):
    with pytest.warns(SkippedTrajectoriesWarning):
        ts = load_long(bad_csv, on_error="skip")
    back = TrajectorySet.from_parquet(ts.to_parquet(tmp_path / "skipped.parquet"))
    assert back.equals(ts)
    codes = {p.trajectory_id: p.code for p in back.metadata["skipped"]}
    assert codes["back"] is Problem.NOT_INCREASING and codes["relabel"] is Problem.VALUE_CHANGES


@pytest.mark.parametrize("bad_cell", [False, True])
def test_csv_numbers_are_read_exactly(tmp_path, bad_cell):
    # pandas' default parser (and to_numeric) is one unit in the last place off for about a
    # third of full-precision numbers: the loader must give back exactly what was written
    rng = np.random.default_rng(3)
    values = rng.normal(size=(400, 3)) * 10.0 ** rng.integers(-8, 8, size=(400, 1))
    ids = np.repeat(["a", "b", "c", "d"], 100)
    frame = pd.DataFrame(
        {
            "trajectory_id": ids,
            "t": np.tile(np.arange(100) * 0.01, 4),
            "label": np.repeat([0, 1, 0, 1], 100),
        }
    )
    for k, name in enumerate("xyz"):
        frame[name] = [repr(float(v)) for v in values[:, k]]
    if bad_cell:
        frame.loc[150, "y"] = "oops"  # trajectory "b": the other cells of y stay exact
    path = tmp_path / "exact.csv"
    frame.to_csv(path, index=False)
    ts = load_long(path, on_error="skip") if bad_cell else load_long(path)
    for tid in ts.ids.tolist():
        rows = ids == tid
        np.testing.assert_array_equal(ts.positions[ts.index_of(tid)], values[rows])
    assert ("b" in ts.ids.tolist()) is not bad_cell
