"""Streaming Parquet source (datasets/streaming.py) and aldmp-features (streaming.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from aldmp_torch.datasets.generic import load_long
from aldmp_torch.datasets.simulated import make_recognition_set
from aldmp_torch.datasets.streaming import (
    ParquetTrajectorySource,
    plan_units,
    prefetch,
    read_memory_pool,
)
from aldmp_torch.errors import ConfigError, DataError
from aldmp_torch.problems import Problem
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


def test_iterating_a_source_reads_consecutive_units_of_a_file_as_one(tiny_set, long_file):
    """Units split the work between workers; iterating the whole source fills each batch
    across unit borders (only the file's last batch is short), the same trajectories as the
    units read one by one, in the same order."""
    batch = 4
    source = ParquetTrajectorySource(
        long_file, batch_trajectories=batch, read_rows=50, rows_per_unit=1
    )
    assert len(source.units) > 2
    sizes = [len(b) for b in source]
    assert sizes == [batch] * (len(tiny_set) // batch) + (
        [len(tiny_set) % batch] * (len(tiny_set) % batch > 0)
    )
    per_unit = [tid for unit in source.units for b in source.iter_unit(unit) for tid in b.ids]
    assert [tid for b in source for tid in b.ids] == per_unit == list(tiny_set.ids)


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
    assert (
        "the id is used by 2 separate blocks of rows (rows 18-19, rows 23-24)"
        in (reasons["split"][0])
    )
    codes = {p.trajectory_id: p.code for p in batch.problems}
    assert codes["split"] is Problem.REPEATED_ID and codes["lab"] is Problem.VALUE_CHANGES
    assert set(reasons) == {tid for tid, ok in valid.items() if not ok}

    out = tmp_path / "features.parquet"
    summary = write_features(path, out, features=["aldmp"], progress=False)
    table = pq.read_table(out).to_pandas()
    assert summary["n_invalid"] == int((~table.valid).sum()) == 5  # "split" is one trajectory
    assert table.loc[table.valid, "problem"].eq("").all()
    bad = table.loc[~table.valid]
    assert bad.filter(like="aldmp.").isna().all().all() and bad.problem.ne("").all()
    assert np.isfinite(table.loc[table.valid].filter(like="aldmp.").to_numpy()).all()


@pytest.mark.parametrize("features", [["aldmp", "dmp"], ["aldmp"]])
def test_written_features_equal_the_in_memory_transform(long_file, tmp_path, features):
    """One feature type that fits in float32 gets float32 batches (the cast done by the
    reader), two of different dtypes the data's: the features are the in-memory ones."""
    out = tmp_path / "f.parquet"
    summary = write_features(
        long_file,
        out,
        features=features,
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
    from aldmp_torch._specs import build

    specs = feature_specs(features)
    for name, transformer in build_transformers(specs, ts.dim).items():
        estimator = build(specs[name]).fit(ts)  # the scikit-learn transformer of the same spec
        assert type(estimator).__name__ == transformer.transformer_name
        expected = estimator.transform(ts)
        columns = [f"{name}.{c}" for c in estimator.get_feature_names_out()]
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
        (["IN", "o.parquet", "--coords", "zz"], "missing column(s) ['zz']"),
        (["IN", "o.parquet", "--workers", "0"], "workers must be >= 1"),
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


@pytest.fixture(scope="module")
def border_file(tiny_set, tmp_path_factory):
    """The tiny set (trajectories of 51 rows) in row groups of 17 rows: every trajectory spans
    three and ends at a border, and spans of row groups cross the borders of pyarrow's
    set-ordered ``row_groups`` (see ``test_row_groups_are_read_in_file_order``)."""
    path = tmp_path_factory.mktemp("border") / "set.parquet"
    tiny_set.to_parquet(path)
    pq.write_table(pq.read_table(path), path, row_group_size=17)
    return path


@pytest.mark.slow
@pytest.mark.parametrize(
    "features,layout", [(["aldmp", "dmp"], "long_file"), (["aldmp"], "border_file")]
)  # the data's dtype, float32
def test_ray_engine_gives_the_local_output(request, tmp_path, features, layout):
    pytest.importorskip("ray.data")
    path = request.getfixturevalue(layout)
    local, ray_out = tmp_path / "local.parquet", tmp_path / "ray.parquet"
    options = dict(features=features, progress=False, batch_trajectories=4, rows_per_unit=300)
    write_features(path, local, **options)
    summary = write_features(path, ray_out, engine="ray", num_cpus=2, **options)
    assert summary["n_trajectories"] == 18
    assert pq.read_table(ray_out).equals(pq.read_table(local))
    import ray

    assert not ray.is_initialized()  # the local instance it started is stopped


@pytest.mark.slow
def test_ray_engine_reports_a_bad_parameter_in_one_line(long_file, tmp_path, capsys):
    """The transformers are built in a worker (the driver imports no torch): a bad parameter
    stops the run before any unit is read, as the project's error, not Ray's wrapper with the
    remote traceback, and the command line prints one line."""
    pytest.importorskip("ray.data")
    configs = tmp_path / "configs" / "features"
    configs.mkdir(parents=True)
    spec = {"aldmp": {**feature_specs(["aldmp"])["aldmp"], "n_basis": 0}}
    (configs / "aldmp.yaml").write_text(__import__("yaml").safe_dump(spec))
    out = tmp_path / "out.parquet"
    with pytest.raises(ConfigError, match="n_basis") as info:
        write_features(
            long_file, out, engine="ray", num_cpus=2, progress=False, config_dir=configs.parent
        )
    assert type(info.value) is ConfigError and "Traceback" not in str(info.value)
    assert not out.exists()
    import ray

    assert not ray.is_initialized()
    # an error in a unit's task (the worker's reader refuses an option the driver passed on)
    from aldmp_torch.streaming import _ray_tables

    source = ParquetTrajectorySource(long_file, rows_per_unit=300)
    args = {"path": str(long_file), "coords": source.coord_names, "positions_dtype": "int8"}
    with pytest.raises(ConfigError, match="positions_dtype") as info:
        list(_ray_tables(source, args, feature_specs(["aldmp"]), address=None, num_cpus=2))
    assert type(info.value) is ConfigError and "Traceback" not in str(info.value)
    assert not ray.is_initialized()


def _spoilt_value_column(tiny_set, folder):
    """The tiny set in row groups of 300 rows with one data page of a coordinate column
    overwritten: the footer and the id column read (planning works), that row group does not."""
    path = folder / "spoilt.parquet"
    tiny_set.to_parquet(path)
    pq.write_table(pq.read_table(path), path, row_group_size=300)
    meta = pq.ParquetFile(path).metadata
    names = [meta.schema.column(j).name for j in range(meta.num_columns)]
    chunk = meta.row_group(1).column(names.index(tiny_set.coord_names[0]))
    raw = bytearray(path.read_bytes())
    start = chunk.data_page_offset
    raw[start + 8 : start + chunk.total_compressed_size - 4] = b"\xff" * (
        chunk.total_compressed_size - 12
    )
    path.write_bytes(bytes(raw))
    return path


@pytest.mark.parametrize("engine", ["local", pytest.param("ray", marks=pytest.mark.slow)])
def test_an_unreadable_row_group_is_one_error_line(tiny_set, tmp_path, engine):
    """A file whose footer and ids read but whose values do not: exit 2 with one line
    ``error: cannot read Parquet file ...`` (pyarrow's text spans lines), no traceback, Ray's
    included (its console log is silenced for the command line; its log files keep it).

    The command runs in a process of its own, as a user runs it: in pytest's process, logging
    handlers that Ray set up during an earlier test write to that test's closed capture stream,
    and logging's report of that ("--- Logging error --- Traceback ...") lands in this one."""
    import subprocess
    import sys

    if engine == "ray":
        pytest.importorskip("ray.data")
    path = _spoilt_value_column(tiny_set, tmp_path)
    argv = [str(path), str(tmp_path / "out.parquet"), "--no-progress", "--engine", engine]
    argv += ["--num-cpus", "2"] if engine == "ray" else []
    done = subprocess.run(
        [sys.executable, "-m", "aldmp_torch.streaming", *argv], capture_output=True, text=True
    )
    err = done.stderr.strip()
    assert done.returncode == 2 and "Traceback" not in err
    last = err.splitlines()[-1]
    assert last.startswith(f"error: cannot read Parquet file {path}: ")
    if engine == "local":
        assert "\n" not in err


def test_planning_loads_no_compiled_code(long_file):
    """A process that only plans (the driver of a Ray run) imports neither torch, numba nor
    scikit-learn (about 250 MB beside the workers')."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from aldmp_torch.datasets.streaming import ParquetTrajectorySource\n"
        "from aldmp_torch.streaming import feature_specs, write_features\n"
        f"source = ParquetTrajectorySource({str(long_file)!r}, rows_per_unit=300)\n"
        "assert len(source.units) > 1 and source.n_rows > 0\n"
        "feature_specs(['aldmp', 'dmp'])\n"
        "print(sorted({'torch', 'numba', 'sklearn'} & set(sys.modules)))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def test_project_errors_are_unwrapped_from_ray_errors():
    """What Ray raises for a failed task (a class derived from its error and the cause's, or a
    user-code error whose cause is the project's) gives back the project's own error."""
    from aldmp_torch.streaming import _project_error

    class RayError(Exception):
        pass

    class Wrapped(RayError, ConfigError):
        def __init__(self, cause):
            super().__init__(f"ray::task()\nTraceback ...\n{cause}")
            self.cause = cause

    cause = ConfigError("n_basis and n_speed_basis must be >= 1")
    assert _project_error(Wrapped(cause), RayError) is cause
    try:
        try:
            raise DataError("cannot read Parquet file x")
        except DataError as exc:
            raise RayError("UserCodeException") from exc
    except RayError as chained:
        assert isinstance(_project_error(chained, RayError), DataError)
    assert _project_error(RayError("worker died"), RayError) is None


# ---------------------------------------------------------------- one set of rules (load_long)


def _rules_file(tmp_path, *, with_time=True, contiguous=False):
    """Rows that exercise every rule: interleaved ids (one trajectory each), an id in two
    blocks, a label that changes, NaN, time going back, a short one, rows without an id
    (``contiguous``: only the rules of a file whose ids are each one block of rows)."""
    rng = np.random.default_rng(3)
    rows = []

    def add(tid, n, label="a", t0=0.0):
        xs = np.cumsum(rng.normal(size=(n, 2)), axis=0) + np.arange(n)[:, None]
        return [
            {"trajectory_id": tid, "t": t0 + 0.1 * k, "x": xs[k, 0], "y": xs[k, 1], "label": label}
            for k in range(n)
        ]

    rows += add("ok1", 12)
    a, b = add("ia", 9, "b"), add("ib", 9, "a")
    if contiguous:
        rows += a + b
    else:
        rows += [r for pair in zip(a, b, strict=True) for r in pair]  # sorted by time
        rows += add("rep", 6)
    rows += add("ok2", 15, "b")
    if not contiguous:
        rows += add("rep", 5, t0=5.0)  # a second block of the same id
    nan = add("nan", 8)
    nan[3]["y"] = float("nan")
    rows += nan
    back = add("back", 8)
    back[5]["t"] = 0.05
    rows += back
    rows += add("short", 1)
    lab = add("lab", 7)
    lab[4]["label"] = "c"
    rows += lab
    if not contiguous:
        rows += [{**r, "trajectory_id": None} for r in add("none", 2)]
    rows += add("ok3", 10, "b")
    table = pa.Table.from_pylist(rows)
    if not with_time:
        table = table.drop_columns(["t"])
    path = tmp_path / ("rules.parquet" if with_time else "rules_no_t.parquet")
    pq.write_table(table, path, row_group_size=16)
    return path


def _problem_keys(problems):
    return sorted(
        (str(p.trajectory_id), p.code or 0, p.reason, p.sample or 0, p.row) for p in problems
    )


@pytest.mark.parametrize("batch", [3, 4096])
@pytest.mark.parametrize("contiguous", [False, True])
def test_both_readers_give_the_same_trajectories_and_problems(tmp_path, batch, contiguous):
    from aldmp_torch.datasets import SkippedTrajectoriesWarning
    from aldmp_torch.datasets.long_format import read_long_candidates

    path = _rules_file(tmp_path, contiguous=contiguous)
    with pytest.warns(SkippedTrajectoriesWarning):
        ts = load_long(path, on_error="skip")
    candidates, _, _ = read_long_candidates(path)
    source = ParquetTrajectorySource(path, batch_trajectories=batch, read_rows=20)
    assert [u.grouped for u in source.units] == [not contiguous]
    batches = list(source)
    ids = [i for b in batches for i in b.ids]
    assert ids == [c.trajectory_id for c in candidates]  # same trajectories, same order
    streamed = [p for b in batches for p in b.problems] + source.file_problems
    assert _problem_keys(streamed) == _problem_keys(ts.metadata["skipped"])
    codes = {p.trajectory_id: p.code for p in streamed}
    assert contiguous or codes["rep"] is Problem.REPEATED_ID
    assert codes["lab"] is Problem.VALUE_CHANGES
    assert codes["back"] is Problem.NOT_INCREASING and "ia" not in codes and "ib" not in codes
    good = [(b, i) for b in batches for i in np.flatnonzero(b.valid)]
    assert [str(b.ids[i]) for b, i in good] == list(ts.ids)
    for (b, i), j in zip(good, range(len(ts)), strict=True):
        n = int(b.lengths[i])
        np.testing.assert_array_equal(b.padded_positions[i, :n], ts.positions[j])
        np.testing.assert_array_equal(b.padded_timestamps[i, :n], ts.timestamps[j])
        assert b.labels[i] == ts.labels[j]


@pytest.mark.parametrize("dt", [None, 0.02])
def test_no_time_column_gives_the_same_features_through_both_readers(tmp_path, dt):
    from aldmp_torch.datasets import SkippedTrajectoriesWarning

    path = _rules_file(tmp_path, with_time=False)
    with pytest.warns(SkippedTrajectoriesWarning):
        ts = load_long(path, time_column=None, dt=dt, on_error="skip")
    out = tmp_path / "f.parquet"
    write_features(
        path, out, features=["aldmp"], progress=False, time_column=None, dt=dt, batch_trajectories=4
    )
    table = pq.read_table(out).to_pandas()
    good = table[table.valid]
    assert list(good.trajectory_id) == list(ts.ids)
    (transformer,) = build_transformers(feature_specs(["aldmp"]), ts.dim).values()
    columns = [f"aldmp.{c}" for c in transformer.get_feature_names_out()]
    np.testing.assert_array_equal(good[columns].to_numpy(), transformer.transform(ts))
    batch = next(iter(ParquetTrajectorySource(path, time_column=None, dt=dt)))
    if dt is None:
        assert batch.padded_timestamps is None and batch.to_padded()[1] is None
    else:
        n = int(batch.lengths[0])
        np.testing.assert_allclose(batch.padded_timestamps[0, :n], np.arange(n) * dt)


def test_an_id_in_two_files_is_repeated_in_both(tiny_set, tmp_path):
    cols = tiny_set.subset([0, 1]).to_long_columns()
    table = pa.table({k: pa.array(v.tolist()) for k, v in cols.items()})
    pq.write_table(table, tmp_path / "a.parquet")
    pq.write_table(table.slice(0, int(tiny_set.lengths[0])), tmp_path / "b.parquet")
    batches = list(ParquetTrajectorySource(tmp_path))
    problems = [p for b in batches for p in b.problems]
    first = str(tiny_set.ids[0])
    assert [p.trajectory_id for p in problems] == [first, first]
    assert all(p.code is Problem.REPEATED_ID and "a.parquet rows 1-" in p.reason for p in problems)
    assert sum(int(b.valid.sum()) for b in batches) == 1


@pytest.mark.parametrize(
    "dictionary", [["a", "b", "c"], ["c", "a", "b"], ["a", "b", "a"], ["b", "a", "b"]]
)
def test_codes_are_equal_exactly_where_the_values_are(dictionary):
    """Dictionary codes of a column: a dictionary that lists a value twice (not sorted, or
    sorted but repeated) still gives one code a value."""
    from aldmp_torch.datasets.streaming import _codes

    indices = [0, 1, 2, 0, None, 2, 1]
    column = pa.DictionaryArray.from_arrays(pa.array(indices, pa.int32()), pa.array(dictionary))
    codes, values = _codes(column)
    text = column.to_pylist()
    for i in range(len(text)):
        for j in range(len(text)):
            same = text[i] == text[j] if text[i] is not None and text[j] is not None else None
            if same is not None:
                assert (codes[i] == codes[j]) == same
    assert [codes[i] < 0 for i in range(len(text))] == [t is None for t in text]
    assert [values[c].as_py() for c in codes if c >= 0] == [t for t in text if t is not None]


@pytest.mark.parametrize(
    "files,unique",
    [
        ([["a", "b"], ["c", "d"]], True),  # sorted, ranges apart: no hashing
        ([["c", "d"], ["a", "b"]], True),  # files in any order
        ([["a", "c"], ["b", "d"]], True),  # ranges overlap: counted
        ([["a", "c"], ["c", "d"]], False),  # one id at the end of one file, start of the next
        ([["b", "a"], ["c"]], True),  # not sorted: counted
        ([["a", "b", "a"], ["c"]], False),  # two blocks of one id in one file
        ([["a", None], ["c"]], False),  # rows without id
        ([[], ["a"]], True),
    ],
)
def test_every_block_of_rows_has_its_own_id(files, unique):
    from aldmp_torch.datasets.streaming import _all_runs_unique, _FileLayout

    layouts = [
        _FileLayout(
            Path(f"f{i}.parquet"), pa.array(ids, pa.string()), np.arange(len(ids)), np.ones(3)
        )
        for i, ids in enumerate(files)
    ]
    assert _all_runs_unique(layouts) is unique


@pytest.mark.parametrize("rows_per_unit", [1, 300])
def test_workers_given_one_unit_each_read_every_trajectory_once(tiny_set, long_file, rows_per_unit):
    """What a Ray worker does: a source built with one unit finds that unit's trajectories
    from the id column of its own row groups (no planning of the whole file)."""
    units = plan_units(long_file, rows_per_unit)
    assert len(units) > 1
    ids = []
    for unit in units:
        source = ParquetTrajectorySource(long_file, units=[unit], batch_trajectories=4)
        for batch in source.iter_unit(unit):
            assert batch.valid.all()
            ids += list(batch.ids)
            for i, tid in enumerate(batch.ids):
                j = tiny_set.index_of(tid)
                n = int(batch.lengths[i])
                np.testing.assert_array_equal(batch.padded_positions[i, :n], tiny_set.positions[j])
    assert ids == list(tiny_set.ids)


@pytest.mark.parametrize("group_rows", [51, 17, 5])
def test_a_worker_reads_the_ids_of_its_own_row_groups_only(
    tiny_set, tmp_path, monkeypatch, group_rows
):
    """Trajectories of 51 rows in row groups of 51 (each ends at a border, as in files written
    a whole number of trajectories a row group), 17 (each spans three) or 5 rows: a worker
    given one unit reads the id column of its row groups, the one before and the one after
    (more only while its last trajectory goes on), not the rest of the file; and it yields the
    same trajectories as the planned source."""
    import aldmp_torch.datasets.streaming as streaming

    assert set(tiny_set.lengths) == {51}
    path = tmp_path / "set.parquet"
    tiny_set.to_parquet(path)
    pq.write_table(pq.read_table(path), path, row_group_size=group_rows)
    n_groups = pq.ParquetFile(path).metadata.num_row_groups
    reads: list[list[int]] = []
    scan = streaming._scan

    def counting_scan(path, row_groups, columns, *args, **kwargs):
        if list(columns) == ["trajectory_id"]:
            reads.append(list(row_groups))
        return scan(path, row_groups, columns, *args, **kwargs)

    units = plan_units(path, rows_per_unit=1)  # one row group a unit
    assert len(units) == n_groups
    monkeypatch.setattr(streaming, "_scan", counting_scan)
    ids = []
    for unit in units:
        reads.clear()
        source = ParquetTrajectorySource(path, units=[unit], batch_trajectories=4)
        for batch in source.iter_unit(unit):
            ids += list(batch.ids)
            for i, tid in enumerate(batch.ids):
                j = tiny_set.index_of(tid)
                np.testing.assert_array_equal(batch.padded_positions[i], tiny_set.positions[j])
        read = sorted({g for groups in reads for g in groups})
        # a trajectory spans at most ceil(51 / group_rows) + 1 row groups: what a unit may need
        reach = -(-51 // group_rows) + 1
        assert read[0] >= unit.first_group - 1 and read[-1] <= unit.stop_group + 2 * reach, read
    assert ids == list(tiny_set.ids)


@pytest.mark.parametrize("group_rows,span", [(51, 3), (17, 3), (5, 10), (5, 7)])
def test_row_groups_are_read_in_file_order(tiny_set, tmp_path, group_rows, span):
    """pyarrow's ``make_fragment`` reads its ``row_groups`` in the order of a Python set (6, 7,
    8 as 8, 6, 7): spans of row groups that cross such a border must still come in file order,
    for planning, a worker's unit and the reads of the samples (spans of ``span`` groups)."""
    from aldmp_torch.datasets.streaming import _scan

    path = tmp_path / "set.parquet"
    tiny_set.to_parquet(path)
    pq.write_table(pq.read_table(path), path, row_group_size=group_rows)
    file = pq.ParquetFile(path)
    want = file.read(columns=["t"]).column(0).to_numpy()
    for a in range(0, file.metadata.num_row_groups, span):
        groups = range(a, min(a + span, file.metadata.num_row_groups))
        got = [b.column(0).to_numpy() for b in _scan(path, groups, ["t"], 7, file.schema_arrow)]
        lo = a * group_rows
        np.testing.assert_array_equal(np.concatenate(got), want[lo : lo + len(np.concatenate(got))])
    source = ParquetTrajectorySource(path, batch_trajectories=4, rows_per_unit=span * group_rows)
    batches, ids = _collect(source)
    assert ids == list(tiny_set.ids)
    for b in batches:
        for i, tid in enumerate(b.ids):
            j = tiny_set.index_of(tid)
            np.testing.assert_array_equal(b.padded_positions[i], tiny_set.positions[j])


def test_torch_threads_are_set_for_the_run_and_restored(long_file, tmp_path):
    import torch

    before = torch.get_num_threads()
    out = tmp_path / "f.parquet"
    write_features(long_file, out, progress=False, torch_threads=1)
    assert torch.get_num_threads() == before
    with pytest.raises(ConfigError, match="torch_threads must be >= 1"):
        write_features(long_file, out, progress=False, torch_threads=0)
    assert torch.get_num_threads() == before


def _assert_batch_is(batch, tiny_set):
    for i, tid in enumerate(batch.ids):
        j = tiny_set.index_of(tid)
        n = int(batch.lengths[i])
        np.testing.assert_array_equal(batch.padded_positions[i, :n], tiny_set.positions[j])
        np.testing.assert_array_equal(batch.padded_timestamps[i, :n], tiny_set.timestamps[j])


def test_kept_batches_are_never_overwritten_and_released_memory_is_reused(tiny_set, long_file):
    source = ParquetTrajectorySource(long_file, batch_trajectories=2, read_rows=50)
    kept = list(source)  # every batch held: none may share memory with a later one
    held = [torch.from_numpy(b.padded_positions) for b in source]  # held as tensors
    addresses = set()
    for batch in source:  # each batch dropped after use: its buffers are handed out again
        _assert_batch_is(batch, tiny_set)
        addresses.add(batch.padded_positions.__array_interface__["data"][0])
    assert len(addresses) < len(kept)
    for batch, positions in zip(kept, held, strict=True):
        _assert_batch_is(batch, tiny_set)
        np.testing.assert_array_equal(positions.numpy(), batch.padded_positions)


def test_a_consumer_that_drops_each_batch_gets_the_same_two_buffers_back(long_file):
    """Only the batch being built and the one the consumer holds need memory: every other
    batch reuses theirs (fresh memory costs a page fault a page; the pool once found no buffer
    free because its own loop variable counted as a reference)."""
    source = ParquetTrajectorySource(long_file, batch_trajectories=2, read_rows=50)
    addresses = [b.padded_positions.__array_interface__["data"][0] for b in source]
    assert len(addresses) >= 6
    assert len(set(addresses)) <= 2


def test_prefetch_raises_the_readers_error_and_stops_when_closed():
    def failing():
        yield 1
        raise DataError("bad block")

    with pytest.raises(DataError, match="bad block"):
        list(prefetch(failing()))
    produced = []

    def endless():
        for i in range(10**9):
            produced.append(i)
            yield i

    stream = prefetch(endless())
    assert next(stream) == 0
    stream.close()  # the thread ends: nothing more is produced
    n = len(produced)
    assert n <= 3 and len(produced) == n


@pytest.mark.parametrize("x_dtype,t_dtype", [("float32", "float32"), ("float32", "float64")])
def test_float32_data_gives_float32_batches_and_the_in_memory_features(
    tiny_set, tmp_path, x_dtype, t_dtype
):
    """The batches' dtype follows the data as load_long's does (float32 stays float32, for
    positions and timestamps each); the features equal the in-memory path's on the same file
    and are written in the fit's dtype (float32), which holds them exactly."""
    cols = tiny_set.to_long_columns()
    table = pa.table(
        {
            k: pa.array(np.asarray(v, dtype=t_dtype if k == "t" else x_dtype))
            if k == "t" or k in tiny_set.coord_names
            else pa.array(v.tolist())
            for k, v in cols.items()
        }
    )
    path = tmp_path / "f32.parquet"
    pq.write_table(table, path, row_group_size=100)
    ts = load_long(path)
    batches = list(ParquetTrajectorySource(path, batch_trajectories=5, read_rows=64))
    for b in batches:
        assert b.padded_positions.dtype == ts.positions[0].dtype == np.dtype(x_dtype)
        assert b.padded_timestamps.dtype == ts.timestamps[0].dtype == np.dtype(t_dtype)
        for i, tid in enumerate(b.ids):
            j, n = ts.index_of(tid), int(b.lengths[i])
            np.testing.assert_array_equal(b.padded_positions[i, :n], ts.positions[j])
            np.testing.assert_array_equal(b.padded_timestamps[i, :n], ts.timestamps[j])
    out = tmp_path / "features.parquet"
    write_features(path, out, features=["aldmp", "dmp"], progress=False, batch_trajectories=4)
    written = pq.read_table(out)
    for name, transformer in build_transformers(feature_specs(["aldmp", "dmp"]), ts.dim).items():
        columns = [f"{name}.{c}" for c in transformer.get_feature_names_out()]
        assert {written.schema.field(c).type for c in columns} == {pa.float32()}
        got = np.stack([written.column(c).to_numpy() for c in columns], axis=1)
        np.testing.assert_array_equal(got, transformer.transform(ts))


def test_float64_data_gives_float64_batches(long_file):
    batch = next(iter(ParquetTrajectorySource(long_file)))
    assert batch.padded_positions.dtype == batch.padded_timestamps.dtype == np.float64


def _kernel_cases(tmp_path):
    """Files for the one-pass kernel: the rules files (NaN, time going back, ragged, short,
    grouped and contiguous), and 5 coordinates of mixed dtypes with nulls (passes of 3 and 2
    columns), cut in small row groups (chunk borders inside trajectories)."""
    yield _rules_file(tmp_path, contiguous=False)
    (tmp_path / "c").mkdir()
    yield _rules_file(tmp_path / "c", contiguous=True)
    rng = np.random.default_rng(5)
    n = [7, 1, 12, 9, 30, 4, 10, 10]
    ids = np.repeat([f"r{i}" for i in range(len(n))], n)
    rows = sum(n)
    t = np.concatenate([np.arange(m) * 0.1 for m in n])
    t[22] = t[21]  # a step of r3 that does not rise
    t[65] = t[63]  # a step of r6 that falls, across the border of the record batches at row 65
    b = rng.normal(size=rows)
    b[60] = np.inf  # r5 (r6 and r7 share batches of 2 and 3 with no other problem)
    b[[7, 10]] = 1e300  # finite, beyond float32: r1 (too short) and r2 (beside r3's problem)
    cols = {
        "trajectory_id": pa.array(ids),
        "t": pa.array(t.astype(np.float32)),
        "a": pa.array(rng.normal(size=rows).astype(np.float32)),
        "b": pa.array(b),
        "c": pa.array(rng.integers(0, 9, rows)),
        "e": pa.array([None if r == 40 else float(r) for r in range(rows)], type=pa.float32()),
        "f": pa.array(rng.normal(size=rows)),  # with e, a pass of two columns
    }
    path = tmp_path / "mixed.parquet"
    pq.write_table(pa.table(cols), path, row_group_size=11)
    yield path
    # three float64 coordinates and float64 times (the kernel's paths for d = 3 and d = 1)
    t = np.concatenate([np.arange(m) * 0.1 for m in n]) + 100.0
    t[34] = np.nan  # r4
    t[65] = t[64]  # r6, its step across the border of the record batches at row 65
    xyz = rng.normal(size=(rows, 3))
    xyz[60, 2] = -np.inf  # r5
    xyz[[3, 12], 1] = 1e300  # r0 (else good) and r2: finite, beyond float32
    # integer labels, constant within trajectories but r3's (inside a record batch) and r7's
    # (at the border of the record batches at row 78)
    label = np.repeat(np.arange(len(n)) % 3, n)
    label[25] = 7
    label[78:] = 5
    cols = {"trajectory_id": pa.array(ids), "t": pa.array(t), "label": pa.array(label)}
    cols.update({name: pa.array(xyz[:, j]) for j, name in enumerate("xyz")})
    path = tmp_path / "xyz.parquet"
    pq.write_table(pa.table(cols), path, row_group_size=11)
    yield path


def test_the_one_pass_kernel_fills_batches_as_the_numpy_reference(tmp_path):
    paths = list(_kernel_cases(tmp_path))
    for path in paths:
        for batch_size, read_rows in ((2, 13), (4096, 13), (3, 5)):
            fast = ParquetTrajectorySource(path, batch_trajectories=batch_size, read_rows=read_rows)
            slow = ParquetTrajectorySource(path, batch_trajectories=batch_size, read_rows=read_rows)
            slow._reference = True
            for f, s in zip(fast, slow, strict=True):
                assert f.padded_positions.dtype == s.padded_positions.dtype
                np.testing.assert_array_equal(f.padded_positions, s.padded_positions)
                np.testing.assert_array_equal(f.padded_timestamps, s.padded_timestamps)
                np.testing.assert_array_equal(f.valid, s.valid)
                assert _problem_keys(f.problems) == _problem_keys(s.problems)
    mixed, xyz = paths[2:]
    bad = [p for b in ParquetTrajectorySource(mixed) for p in b.problems]
    # short, time, null, infinite, time across a border
    assert {p.trajectory_id for p in bad} == {"r1", "r3", "r4", "r5", "r6"}
    bad = [p for b in ParquetTrajectorySource(xyz, read_rows=13) for p in b.problems]
    # short, label, NaN time, infinite, time and label across a border (r0 and r2: finite,
    # beyond float32)
    assert {p.trajectory_id for p in bad} == {"r1", "r3", "r4", "r5", "r6", "r7"}
    assert {p.row for p in bad if p.code is Problem.VALUE_CHANGES} == {26, 79}


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_positions_cast_on_the_way_keep_the_datas_problems(tmp_path, dtype):
    """positions_dtype: the batches' positions are the data's cast (rounded to nearest, inf
    beyond float32's range), the timestamps and every check and problem those of the data."""
    for path in _kernel_cases(tmp_path):
        for batch_size, reference in ((2, False), (3, True), (4096, False)):
            plain = ParquetTrajectorySource(path, batch_trajectories=batch_size, read_rows=13)
            cast = ParquetTrajectorySource(
                path, batch_trajectories=batch_size, read_rows=13, positions_dtype=dtype
            )
            cast._reference = reference
            for p, c in zip(plain, cast, strict=True):
                assert c.padded_positions.dtype == np.dtype(dtype)
                with np.errstate(over="ignore"):
                    expected = p.padded_positions.astype(dtype)
                np.testing.assert_array_equal(c.padded_positions, expected)
                np.testing.assert_array_equal(c.padded_timestamps, p.padded_timestamps)
                np.testing.assert_array_equal(c.valid, p.valid)
                assert _problem_keys(c.problems) == _problem_keys(p.problems)
                assert [q.reason for q in c.problems] == [q.reason for q in p.problems]
    with pytest.raises(ConfigError, match="positions_dtype"):
        ParquetTrajectorySource(path, positions_dtype="int8")


def test_parallel_fits_keep_the_order_and_the_output(long_file, tmp_path):
    options = dict(features=["aldmp", "dmp"], progress=False, batch_trajectories=2, read_rows=50)
    one, three = tmp_path / "one.parquet", tmp_path / "three.parquet"
    write_features(long_file, one, workers=1, **options)
    summary = write_features(long_file, three, workers=3, **options)
    assert summary["n_trajectories"] == 18
    assert pq.read_table(three).equals(pq.read_table(one))


def test_batches_are_written_in_row_groups_of_a_few_with_the_same_rows(
    long_file, tmp_path, monkeypatch
):
    import aldmp_torch.streaming as streaming

    options = dict(features=["aldmp"], progress=False, batch_trajectories=2, read_rows=50)
    one = tmp_path / "one.parquet"
    write_features(long_file, one, **options)  # 18 rows: one row group
    monkeypatch.setattr(streaming, "_ROW_GROUP_ROWS", 5)
    grouped = tmp_path / "grouped.parquet"
    write_features(long_file, grouped, **options)
    meta = pq.ParquetFile(grouped).metadata
    sizes = [meta.row_group(g).num_rows for g in range(meta.num_row_groups)]
    assert sizes == [6, 6, 6]  # 3 batches of 2 reach 5 rows
    assert pq.ParquetFile(one).metadata.num_row_groups == 1
    assert pq.read_table(grouped).equals(pq.read_table(one))


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_fit_stops_the_pipeline_with_its_error(long_file, tmp_path, monkeypatch, workers):
    import threading

    import aldmp_torch.streaming as streaming

    real, calls = streaming._fit, []

    def failing(batch, transformers, check=True):
        calls.append(len(batch))
        if len(calls) == 3:
            raise DataError("a fit failed")
        return real(batch, transformers, check)

    monkeypatch.setattr(streaming, "_fit", failing)
    before = threading.active_count()
    with pytest.raises(DataError, match="a fit failed"):
        write_features(
            long_file, tmp_path / "f.parquet", progress=False, batch_trajectories=2, workers=workers
        )
    assert threading.active_count() == before  # reader, fit and writer threads all ended
    assert len(calls) <= 3 + workers + 2  # it stopped: no batch fitted long after the error


def test_changes_within_trajectories_chunk_by_chunk_as_on_the_merged_column():
    """The integer label/subject check of a batch without merging its chunks: the rows where
    a value changes within a trajectory and each trajectory's first value, as the merged
    codes give them (the trajectory starts, where values may differ, are no changes)."""
    from aldmp_torch.datasets.streaming import _changes_and_firsts

    rng = np.random.default_rng(11)
    for _ in range(50):
        lengths = rng.integers(1, 6, rng.integers(1, 9))
        starts = np.concatenate(([0], np.cumsum(lengths)[:-1])).astype(np.int64)
        codes = np.repeat(rng.integers(0, 3, lengths.size), lengths)
        codes[rng.random(codes.size) < 0.1] = 9  # a few changes
        cuts = np.sort(rng.choice(np.arange(1, codes.size), rng.integers(0, 4)))
        cuts = np.unique(cuts) if codes.size > 1 else np.zeros(0, int)
        chunks = np.split(codes, cuts)
        changed = codes[1:] != codes[:-1]
        changed[starts[1:] - 1] = False
        found, firsts = _changes_and_firsts(chunks, starts)
        np.testing.assert_array_equal(found, np.flatnonzero(changed) + 1)
        np.testing.assert_array_equal(firsts, codes[starts])


@pytest.mark.parametrize("dtype", [np.int32, np.int64])
def test_run_starts_as_numpy(dtype):
    """The runs of equal values by the one-pass kernel and by numpy (the reference, planning's),
    as the definition gives them."""
    from aldmp_torch.datasets._gather import run_starts, run_starts_reference

    rng = np.random.default_rng(4)
    for n in (1, 2, 3, 17, 1000):
        for p in (0.0, 0.05, 0.5, 1.0):
            codes = np.cumsum(rng.random(n) < p).astype(dtype) % 7 - 1  # -1: null codes too
            expected = [r for r in range(n) if r == 0 or codes[r] != codes[r - 1]]
            for got in (run_starts(codes), run_starts_reference(codes)):
                assert got.dtype == np.int64
                np.testing.assert_array_equal(got, expected)
    assert run_starts(np.zeros(0, dtype)).size == 0
    assert run_starts_reference(np.zeros(0, dtype)).size == 0


def test_the_reader_decodes_into_its_pool(long_file, monkeypatch):
    """The value columns decode into read_memory_pool (jemalloc where pyarrow has it), which
    holds the rows not yet yielded while a batch is out; ARROW_DEFAULT_MEMORY_POOL (the
    user's choice) gives pyarrow's default pool."""
    pool = read_memory_pool()
    if "jemalloc" in pa.supported_memory_backends():
        assert pool.backend_name == "jemalloc"
    source = ParquetTrajectorySource(long_file, batch_trajectories=2, read_rows=10**6)
    stream = iter(source)
    held = pool.bytes_allocated()
    first = next(stream)
    assert len(first) == 2 and pool.bytes_allocated() > held  # the rest of the rows read
    stream.close()
    monkeypatch.setenv("ARROW_DEFAULT_MEMORY_POOL", "system")
    assert read_memory_pool.__wrapped__().backend_name == pa.default_memory_pool().backend_name
