"""aldmp-predict: files with a bad trajectory, export folders and saved models, column mapping."""

from __future__ import annotations

import export_samples
import numpy as np
import pandas as pd
import pytest
from export_samples import CLASSES

from aldmp_torch.datasets import TrajectorySet
from aldmp_torch.export import TrajectoryClassifier
from aldmp_torch.export.mlflow_model import save_model
from aldmp_torch.export.predict import load_predictor, main, predict_file
from aldmp_torch.export.standalone import export_standalone
from aldmp_torch.features import ALDMPFeatures
from aldmp_torch.recognition import make_classifier


def tiny_set(n_per_class: int = 10, seed: int = 0, d: int = 2, names=("x", "y")) -> TrajectorySet:
    """The shared set with timestamps in hundredths (a 100 Hz-like recording)."""
    return export_samples.tiny_set(n_per_class, seed, d=d, names=names, time_scale=0.01)


@pytest.fixture(scope="module")
def model():
    return TrajectoryClassifier(ALDMPFeatures(n_basis=6), make_classifier("linear_svm")).fit(
        tiny_set()
    )


@pytest.fixture(scope="module")
def sources(model, tmp_path_factory):
    base = tmp_path_factory.mktemp("models")
    return {
        "export": export_standalone(model, base / "export"),
        "saved": save_model(model, base / "saved"),
    }


def write_file(path, ts: TrajectorySet, bad_id: str | None = None, with_time: bool = True):
    frame = pd.DataFrame(ts.to_long_columns())
    frame = frame.drop(columns=[c for c in ("subject",) if c in frame.columns])
    if bad_id is not None:  # time runs backwards inside one trajectory
        rows = frame.index[frame["trajectory_id"] == bad_id]
        frame.loc[rows[5], "t"] = frame.loc[rows[2], "t"]
    if not with_time:
        frame = frame.drop(columns=["t"])
    if str(path).endswith(".parquet"):
        frame.to_parquet(path, index=False)
    else:
        frame.to_csv(path, index=False)
    return path


@pytest.mark.parametrize("kind", ["export", "saved"])
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_file_with_one_bad_trajectory(model, sources, tmp_path, capsys, kind, suffix):
    ts = tiny_set(n_per_class=4, seed=1)
    bad = ts.ids[5]
    data = write_file(tmp_path / f"data{suffix}", ts, bad_id=bad)
    out = tmp_path / "pred.csv"
    assert main([str(data), "--model", str(sources[kind]), "--output", str(out)]) == 0
    err = capsys.readouterr().err
    assert bad in err and "11 of 12 trajectories classified" in err
    pred = pd.read_csv(out).set_index("trajectory_id")
    assert set(pred.index) == set(ts.ids)
    assert not pred.loc[bad, "valid"] and "timestamps" in pred.loc[bad, "problem"]
    good = [i for i in ts.ids if i != bad]
    expected = model.predict(ts.subset(np.array([ts.index_of(i) for i in good])))
    assert list(pred.loc[good, "label"]) == list(expected)
    assert list(pred.loc[good, "true_label"]) == [ts.labels[ts.index_of(i)] for i in good]
    assert {f"decision.{c}" for c in CLASSES} <= set(pred.columns)


def test_stdout_without_time_column_and_column_mapping(model, sources, tmp_path, capsys):
    ts = tiny_set(n_per_class=3, seed=2, names=("hand_a", "hand_b"))
    data = write_file(tmp_path / "d.csv", ts, with_time=False)
    args = [str(data), "--model", str(sources["export"])]
    assert main(args) == 2
    assert "no column(s) ['x', 'y']" in capsys.readouterr().err
    assert main([*args, "--coords", "hand_a", "hand_b"]) == 0
    printed = capsys.readouterr().out.strip().splitlines()
    assert printed[0].startswith("trajectory_id,true_label,label,valid")
    labels = [line.split(",")[2] for line in printed[1:]]
    # AL-DMP weights do not depend on the timing: uniform samples give the same labels
    assert labels == list(model.predict(list(ts.positions)))


def test_predict_file_api_and_unusable_sources(sources, tmp_path, capsys):
    ts = tiny_set(n_per_class=2, seed=3)
    data = write_file(tmp_path / "d.parquet", ts)
    predictor = load_predictor(str(sources["saved"]))
    frame, problems = predict_file(predictor, data)
    assert frame["valid"].all() and not problems
    assert main([str(data), "--model", str(tmp_path / "missing")]) == 2
    assert "error:" in capsys.readouterr().err
    three = tiny_set(n_per_class=2, d=3, names=("x", "y", "z"))
    data3 = write_file(tmp_path / "d3.csv", three)
    # the file has the model's columns plus one more: only the model's are used
    assert main([str(data3), "--model", str(sources["export"])]) == 0


def test_c3d_files(tmp_path, capsys):
    ezc3d = pytest.importorskip("ezc3d")
    ts = tiny_set(n_per_class=4, d=3, names=("RFIN_x", "RFIN_y", "RFIN_z"))
    model = TrajectoryClassifier(ALDMPFeatures(n_basis=5), make_classifier("linear_svm")).fit(ts)
    folder = tmp_path / "trials"
    folder.mkdir()
    for i in (0, 5, 10):
        p = ts.positions[i]
        c3d = ezc3d.c3d()
        c3d["parameters"]["POINT"]["RATE"]["value"] = [100.0]
        c3d["parameters"]["POINT"]["LABELS"]["value"] = ("RFIN",)
        c3d["parameters"]["POINT"]["UNITS"]["value"] = ("m",)
        points = np.ones((4, 1, p.shape[0]))
        points[:3, 0, :] = p.T
        if i == 5:
            points[:3, 0, 3] = np.nan  # lost marker
        c3d["data"]["points"] = points
        c3d.write(str(folder / f"trial{i}.c3d"))
    saved = save_model(model, tmp_path / "saved")
    out = tmp_path / "pred.json"
    assert main([str(folder), "--model", str(saved), "--output", str(out)]) == 0
    pred = pd.read_json(out).set_index("trajectory_id")
    assert set(pred.index) == {"trial0", "trial5", "trial10"}
    assert not pred.loc["trial5", "valid"] and "RFIN" in pred.loc["trial5", "problem"]
    assert pred.loc["trial0", "label"] == model.predict(ts.subset([0]))[0]


def test_whole_number_labels_print_as_integers(tmp_path, capsys):
    from aldmp_torch.export.predict import _integral_labels

    assert _integral_labels(np.array([0.0, 2.0])) == [0, 2]
    assert _integral_labels(np.array([0.5, 2.0])) == [0.5, 2.0]
    assert _integral_labels(np.array(["a", "b"])) == ["a", "b"]
    ts = tiny_set(n_per_class=4, seed=4)
    numeric = TrajectorySet(
        ts.positions,
        ts.timestamps,
        labels=[float(CLASSES.index(c)) for c in ts.labels],
        ids=ts.ids,
        coord_names=ts.coord_names,
    )
    model = TrajectoryClassifier(ALDMPFeatures(n_basis=6), make_classifier("linear_svm")).fit(
        TrajectorySet(
            numeric.positions,
            numeric.timestamps,
            labels=np.asarray(numeric.labels, dtype=np.int64),
            ids=numeric.ids,
            coord_names=numeric.coord_names,
        )
    )
    folder = save_model(model, tmp_path / "saved")
    data = write_file(tmp_path / "d.csv", numeric)
    assert main([str(data), "--model", str(folder)]) == 0
    rows = [line.split(",") for line in capsys.readouterr().out.strip().splitlines()[1:]]
    assert all("." not in row[1] and "." not in row[2] for row in rows)  # 0 next to 0, not 0.0


def test_a_missing_store_is_reported_and_not_created(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    data = write_file(tmp_path / "d.csv", tiny_set(n_per_class=2, seed=5))
    assert main([str(data), "--model", "0123456789abcdef0123456789abcdef"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: no MLflow store at") and "--tracking-uri" in err
    assert not (tmp_path / "mlflow.db").exists()


def test_progress_messages(sources, tmp_path, capsys, caplog):
    import logging

    caplog.set_level(logging.INFO, logger="aldmp_torch")
    data = write_file(tmp_path / "d.csv", tiny_set(n_per_class=2, seed=6))
    assert main([str(data), "--model", str(sources["saved"])]) == 0
    messages = [r.getMessage() for r in caplog.records]
    assert any(m.startswith("loading the model") for m in messages)
    assert any(m.startswith("reading ") for m in messages)
    assert "classifying 6 trajectories ..." in messages
