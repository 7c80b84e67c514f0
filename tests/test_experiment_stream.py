"""The recognition experiment on a streamed Parquet data set (recognition/experiment_stream.py)."""

from __future__ import annotations

import numpy as np
import pytest

from aldmp_torch.datasets.simulated import make_recognition_set
from aldmp_torch.errors import ConfigError, DataError
from aldmp_torch.recognition import experiment as ex
from aldmp_torch.recognition.experiment_stream import stream_features
from aldmp_torch.runlog import NullLogger


@pytest.fixture(scope="module")
def parquet_set(tmp_path_factory):
    ts = make_recognition_set(n_per_class=6, n_classes=3, seed=0, rate=50.0)
    path = tmp_path_factory.mktemp("stream") / "set.parquet"
    ts.to_parquet(path)
    return path


def _cfg(path, streamed: bool, **changes) -> dict:
    loader = {"_target_": "aldmp_torch.datasets.generic.load_long", "path": str(path)}
    if streamed:
        loader = {
            "_target_": "aldmp_torch.datasets.streaming.ParquetTrajectorySource",
            "path": str(path),
            "batch_trajectories": 4,
        }
    cfg = {
        "task": "recognition",
        "name": "stream_test",
        "progress": False,
        "print_table": False,
        "model_logging": False,
        "dataset": {"name": "set", "loader": loader},
        "features": {
            "aldmp": {"_target_": "aldmp_torch.features.ALDMPFeatures", "n_basis": 8},
            "dmp": {"_target_": "aldmp_torch.features.DMPFeatures", "n_basis": 8},
        },
        "classifier": {"linear_svm": {"kind": "linear_svm", "params": {"C": 1.0}}},
        "split": {"protocol": "ratio", "ratios": [0.5], "seeds": [0, 1]},
        "warp": {
            "tests": {
                "warped": {"_target_": "aldmp_torch.datasets.warps.warp_set", "warp": "paper"},
                "warped_random": {
                    "_target_": "aldmp_torch.datasets.warps.warp_set",
                    "warp": "random",
                    "seed": 3,
                    "strength": 0.5,
                },
            }
        },
    }
    cfg.update(changes)
    return cfg


def test_streamed_run_gives_the_in_memory_results(parquet_set):
    ex.clear_cache()
    memory, streamed = NullLogger(), NullLogger()
    final_memory = ex.run(_cfg(parquet_set, False), memory)
    ex.clear_cache()
    final_streamed = ex.run(_cfg(parquet_set, True), streamed)
    assert final_streamed.keys() == final_memory.keys()
    for key, value in final_memory.items():
        if not key.startswith(("time", "latency")):
            assert final_streamed[key] == pytest.approx(value, abs=1e-12), key
    for name in ("dataset.n_trajectories", "dataset.n_classes", "dataset.length_median"):
        assert streamed.params[name] == memory.params[name]
    assert len(streamed.params["dataset.fingerprint"]) == 64
    for table in ("results.csv", "summary.csv"):
        a, b = memory.tables[table], streamed.tables[table]
        accuracy = [c for c in a.columns if c.startswith(("accuracy", "macro_f1", "n_"))]
        assert (a[accuracy].to_numpy() == b[accuracy].to_numpy()).all()


def test_streamed_features_equal_the_in_memory_ones_on_every_test_set(parquet_set):
    from aldmp_torch.datasets.generic import load_long

    cfg = _cfg(parquet_set, True)
    ts, test_sets, X, _, _ = stream_features(cfg, cfg["features"], show=False)
    memory = load_long(parquet_set)
    assert list(ts.ids) == list(memory.ids) and list(test_sets) == [
        "original",
        "warped",
        "warped_random",
    ]
    for (name, testset), values in X.items():
        transformer = ex.build(cfg["features"][name])
        reference = memory if testset == "original" else None
        if reference is None:
            reference = ex.build(cfg["warp"]["tests"][testset], memory)
        expected = transformer.fit_transform(reference)
        np.testing.assert_allclose(
            values, expected, rtol=0, atol=1e-12, err_msg=f"{name}/{testset}"
        )


def test_what_needs_the_samples_is_refused(parquet_set):
    with pytest.raises(ConfigError, match="peers .* fit raw trajectories"):
        ex.run(
            _cfg(parquet_set, True, peers={"dtw": {"_target_": "sklearn.dummy.DummyClassifier"}})
        )
    with pytest.raises(ConfigError, match="latency=true times a call"):
        ex.run(_cfg(parquet_set, True, latency=True))
    with pytest.raises(ConfigError, match="learns from the data"):
        ex.run(
            _cfg(
                parquet_set,
                True,
                features={"arc": {"_target_": "aldmp_torch.features.views.ArcLengthResampler"}},
            )
        )
    cfg = _cfg(parquet_set, True)
    cfg["dataset"]["loader"]["path"] = None
    with pytest.raises(ConfigError, match="dataset.loader.path"):
        ex.check_data(cfg)


def test_bad_trajectories_follow_on_error(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    ts = make_recognition_set(n_per_class=6, n_classes=3, seed=0, rate=50.0)
    cols = ts.to_long_columns()
    x = np.asarray(cols["x0"] if "x0" in cols else cols[ts.coord_names[0]], dtype=float).copy()
    x[5] = np.nan  # trajectory 0
    cols[ts.coord_names[0]] = x
    path = tmp_path / "bad.parquet"
    pq.write_table(pa.table({k: pa.array(np.asarray(v).tolist()) for k, v in cols.items()}), path)
    cfg = _cfg(path, True)
    with pytest.raises(DataError, match="NaN or Inf in positions"):
        stream_features(cfg, cfg["features"], show=False)
    cfg["dataset"]["loader"]["on_error"] = "skip"
    with pytest.warns(UserWarning, match="skipped 1 bad item"):
        streamed, _, _, _, _ = stream_features(cfg, cfg["features"], show=False)
    assert len(streamed) == len(ts) - 1 and str(ts.ids[0]) not in set(streamed.ids)
