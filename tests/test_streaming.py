"""Streaming Parquet source (datasets/streaming.py) and aldmp-features (streaming.py)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from aldmp_torch.datasets.generic import load_long
from aldmp_torch.datasets.simulated import make_recognition_set
from aldmp_torch.datasets.streaming import ParquetTrajectorySource, plan_units
from aldmp_torch.errors import ConfigError, DataError
from aldmp_torch.streaming import build_transformers, feature_specs, main, write_features


@pytest.fixture(scope="module")
def tiny_set():
    return make_recognition_set(n_per_class=6, n_classes=3, seed=0, rate=50.0)


@pytest.fixture(scope="module")
def long_file(tiny_set, tmp_path_factory):
    """The tiny set in the long format, in row groups of 137 rows (trajectories cross them)."""
    path = tmp_path_factory.mktemp("long") / "set.parquet"
    tiny_set.to_parquet(path)
    pq.write_table(pq.read_table(path), path, row_group_size=137)
    return path


def _collect(source):
    batches = list(source)
    return batches, [i for b in batches for i in b.ids]


@pytest.mark.parametrize("rows_per_unit,batch", [(1, 5), (400, 7), (10**6, 4096)])
def test_source_yields_every_trajectory_once_and_whole(tiny_set, long_file, rows_per_unit, batch):
    source = ParquetTrajectorySource(
        long_file, batch_trajectories=batch, read_rows=50, rows_per_unit=rows_per_unit
    )
    assert source.coord_names == tiny_set.coord_names
    assert sum(u.n_rows for u in source.units) == sum(tiny_set.lengths)
    batches, ids = _collect(source)
    assert ids == list(tiny_set.ids)
    for b in batches:
        assert len(b) <= batch and b.valid.all() and not b.problems
        pos, t, lengths = b.to_padded()
        for i, tid in enumerate(b.ids):
            j = tiny_set.index_of(tid)
            n = int(lengths[i])
            np.testing.assert_array_equal(pos[i, :n].numpy(), tiny_set.positions[j])
            np.testing.assert_array_equal(t[i, :n].numpy(), tiny_set.timestamps[j])
            assert (pos[i, n:] == pos[i, n - 1]).all()  # padding repeats the last sample
            assert b.labels[i] == tiny_set.labels[j]


def test_folder_with_hive_partitions(tiny_set, tmp_path):
    for label in np.unique(tiny_set.labels):
        part = tiny_set.subset(np.flatnonzero(tiny_set.labels == label))
        cols = part.to_long_columns()
        cols.pop("label")
        folder = tmp_path / f"label={label}"
        folder.mkdir()
        pq.write_table(
            pa.table({k: pa.array(v.tolist()) for k, v in cols.items()}), folder / "p.parquet"
        )
    batches, ids = _collect(ParquetTrajectorySource(tmp_path))
    assert sorted(ids) == sorted(tiny_set.ids)
    labels = {tid: lab for b in batches for tid, lab in zip(b.ids, b.labels, strict=True)}
    assert all(labels[tid] == str(tiny_set.labels[tiny_set.index_of(tid)]) for tid in ids)
    assert len(plan_units(tmp_path)) == len(np.unique(tiny_set.labels))


def test_problems_are_found_and_the_rest_is_kept(tmp_path):
    rows = []

    def traj(tid, t, xs, label="a"):
        rows.extend(
            {"trajectory_id": tid, "t": ti, "x": xi, "label": label}
            for ti, xi in zip(t, xs, strict=True)
        )

    traj("ok1", [0, 1, 2, 3], [0, 1, 2, 3])
    traj("nan", [0, 1, 2, 3], [0, np.nan, 2, 3])
    traj("back", [0, 2, 1, 3], [0, 1, 2, 3])
    traj("short", [0], [0])
    rows.extend({"trajectory_id": "lab", "t": i, "x": i, "label": "ab"[i > 1]} for i in range(4))
    traj("split", [0, 1], [0, 1])
    traj("ok2", [0, 1, 2], [0, 2, 5])
    traj("split", [2, 3], [2, 3])
    path = tmp_path / "bad.parquet"
    pq.write_table(pa.Table.from_pylist(rows), path)
    (batch,) = list(ParquetTrajectorySource(path))
    valid = dict(zip(batch.ids, batch.valid, strict=True))
    assert valid["ok1"] and valid["ok2"]
    reasons = {}
    for p in batch.problems:
        reasons.setdefault(p.trajectory_id, []).append(p.reason)
    assert "NaN or Inf in positions" in reasons["nan"][0]
    assert "timestamps not strictly increasing" in reasons["back"][0]
    assert "too few samples (1)" in reasons["short"][0]
    assert "label changes within the trajectory" in reasons["lab"][0]
    assert "not contiguous" in reasons["split"][0]
    assert set(reasons) == {tid for tid, ok in valid.items() if not ok}

    out = tmp_path / "features.parquet"
    summary = write_features(path, out, features=["aldmp"], progress=False)
    table = pq.read_table(out).to_pandas()
    assert summary["n_invalid"] == int((~table.valid).sum()) == 6  # both parts of "split"
    assert table.loc[table.valid, "problem"].eq("").all()
    bad = table.loc[~table.valid]
    assert bad.filter(like="aldmp.").isna().all().all() and bad.problem.ne("").all()
    assert np.isfinite(table.loc[table.valid].filter(like="aldmp.").to_numpy()).all()


def test_written_features_equal_the_in_memory_transform(long_file, tmp_path):
    out = tmp_path / "f.parquet"
    summary = write_features(
        long_file,
        out,
        features=["aldmp", "dmp"],
        progress=False,
        batch_trajectories=4,
        read_rows=64,
        rows_per_unit=300,
    )
    table = pq.read_table(out).to_pandas()
    ts = load_long(long_file)
    assert summary["n_trajectories"] == len(ts) == len(table)
    assert list(table.trajectory_id) == list(ts.ids)
    assert list(table.label) == list(ts.labels)
    assert (table.n_samples.to_numpy() == ts.lengths).all() and table.valid.all()
    specs = feature_specs(["aldmp", "dmp"])
    for name, transformer in build_transformers(specs, ts.dim).items():
        expected = transformer.transform(ts)
        columns = [f"{name}.{c}" for c in transformer.get_feature_names_out()]
        np.testing.assert_array_equal(table[columns].to_numpy(), expected)


def test_cli_writes_and_reports(long_file, tmp_path, capsys):
    out = tmp_path / "o.parquet"
    main([str(long_file), str(out), "--features", "bspline", "--no-progress", "--batch-size", "8"])
    assert "18 trajectories (0 invalid)" in capsys.readouterr().out
    assert pq.read_table(out).num_rows == 18


@pytest.mark.parametrize(
    "argv,expected",
    [
        (["/nowhere.parquet", "o.parquet"], "does not exist"),
        (["IN", "o.parquet", "--features", "nope"], "unknown feature type 'nope'"),
        (["IN", "o.parquet", "--engine", "spark"], "invalid choice: 'spark'"),
        (["IN", "o.parquet", "--batch-size", "0"], "batch_trajectories must be >= 1"),
        (["IN", "o.parquet", "--coords", "zz"], "missing coordinate columns ['zz']"),
        (["IN"], "the following arguments are required: output"),
    ],
)
def test_cli_errors_are_one_line_exit_2(long_file, tmp_path, capsys, argv, expected):
    argv = [str(long_file) if a == "IN" else a for a in argv]
    argv = [str(tmp_path / a) if a == "o.parquet" else a for a in argv]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and err.startswith("error: ") and "\n" not in err
    assert expected in err


def test_bad_parameters():
    with pytest.raises(ConfigError):
        feature_specs(["nope"])
    with pytest.raises(DataError, match="does not exist"):
        ParquetTrajectorySource("/no/such/folder")


@pytest.mark.slow
def test_ray_engine_gives_the_local_output(long_file, tmp_path):
    pytest.importorskip("ray.data")
    local, ray_out = tmp_path / "local.parquet", tmp_path / "ray.parquet"
    options = dict(
        features=["aldmp", "dmp"], progress=False, batch_trajectories=4, rows_per_unit=300
    )
    write_features(long_file, local, **options)
    summary = write_features(long_file, ray_out, engine="ray", num_cpus=2, **options)
    assert summary["n_trajectories"] == 18
    assert pq.read_table(ray_out).equals(pq.read_table(local))
    import ray

    assert not ray.is_initialized()  # the local instance it started is stopped
