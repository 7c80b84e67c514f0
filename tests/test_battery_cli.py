"""Battery of issue 11, the command-line side: every input a user can get wrong ends with one
``error:`` line naming the file, row, trajectory or setting, and exit code 2, never a traceback.

The commands run in this process (``main([...])``), so the battery stays fast.
"""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from aldmp_torch import cli
from aldmp_torch import tracking as trk
from aldmp_torch.errors import ConfigError


def _one_error_line(err: str) -> str:
    """The single ``error:`` line of ``err`` (asserts there is nothing else, no traceback)."""
    assert "Traceback" not in err, err
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: "), err
    return lines[0]


def _run(capsys, argv: list[str]) -> tuple[int, str]:
    """``aldmp-run argv`` in this process; (exit code, stderr)."""
    with pytest.raises(SystemExit) as exc:
        cli.run_main(argv)
    return exc.value.code, capsys.readouterr().err


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


# --------------------------------------------------------------------------------------------
# aldmp-run: tracking
# --------------------------------------------------------------------------------------------


def test_run_tracking_server_not_there_fails_at_once_naming_the_uri(capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    uri = f"http://127.0.0.1:{_free_port()}"
    code, err = _run(capsys, ["dataset=tiny", "tracking=server", f"tracking.uri={uri}"])
    assert code == 2
    line = _one_error_line(err)
    assert f"no MLflow tracking server answers at {uri}" in line
    assert not (tmp_path / "outputs").exists()  # refused before Hydra created anything


def test_run_multirun_tracking_server_not_there_fails_at_once(capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    uri = f"http://127.0.0.1:{_free_port()}"
    argv = ["-m", "dataset=tiny", "split.seeds=[0],[1]", "tracking=server", f"tracking.uri={uri}"]
    code, err = _run(capsys, argv)
    assert code == 2
    assert uri in _one_error_line(err)


def test_predict_tracking_server_not_there_is_one_error_line(capsys, tmp_path):
    from aldmp_torch.export.predict import main

    uri = f"http://127.0.0.1:{_free_port()}"
    (tmp_path / "data.csv").write_text("trajectory_id,t,x,y\na,0,0,0\n")
    code = main([str(tmp_path / "data.csv"), "--model", "runs:/0123/model", "--tracking-uri", uri])
    assert code == 2
    assert f"no MLflow tracking server answers at {uri}" in _one_error_line(capsys.readouterr().err)


def test_check_server_not_there_names_the_uri():
    uri = f"http://127.0.0.1:{_free_port()}/mlflow"
    with pytest.raises(ConfigError, match=f"no MLflow tracking server answers at {uri}"):
        trk.check_server(uri, timeout=2.0)


def test_compare_tracking_server_not_there_is_one_error_line(capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    uri = f"http://127.0.0.1:{_free_port()}"
    with pytest.raises(SystemExit) as exc:
        cli.compare_main([f"tracking.uri={uri}"])
    assert exc.value.code == 2
    assert uri in _one_error_line(capsys.readouterr().err)


# --------------------------------------------------------------------------------------------
# aldmp-run: bad overrides are refused before any run is created
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "override,expected",
    [
        ("features.aldmp.n_basis=abc", "features.aldmp.n_basis='abc' is not a number"),
        ("features.aldmp.n_basis=-3", "features.aldmp: n_basis"),
        ("seed=abc", "seed='abc' is not an integer"),
        ("model_logging=maybe", "model_logging='maybe' is not true or false"),
        ("progress=3", "progress=3 is not true or false"),
        ("classifier.linear_svm.params.C=-1", "classifier.linear_svm: invalid parameter value"),
        ("classifier.linear_svm.grid.C=[1,-1]", "classifier.linear_svm.grid point {'C': -1}"),
        ("classifier.linear_svm.grid.C=abc", "classifier.linear_svm: invalid parameter value"),
        ("+classifier.linear_svm.params.nope=2", "has no parameter 'nope'"),
    ],
)
def test_run_bad_override_is_one_error_line_and_no_run(
    capsys, monkeypatch, tmp_path, override, expected
):
    monkeypatch.chdir(tmp_path)
    code, err = _run(capsys, ["dataset=tiny", "features=[aldmp]", override])
    assert code == 2
    assert expected in _one_error_line(err)
    assert not (tmp_path / "mlflow.db").exists()  # no store, so no FAILED run in it
    assert not (tmp_path / "outputs").exists()


@pytest.mark.parametrize(
    "sweep,expected",
    [
        ("features.aldmp.n_basis=5,abc", "features.aldmp.n_basis='abc' is not a number"),
        ("classifier.linear_svm.params.C=1,-1", "classifier.linear_svm: invalid parameter"),
        ("seed=0,abc", "seed='abc' is not an integer"),
    ],
)
def test_run_multirun_bad_swept_value_is_refused_before_the_sweep(
    capsys, monkeypatch, tmp_path, sweep, expected
):
    monkeypatch.chdir(tmp_path)
    code, err = _run(capsys, ["-m", "dataset=tiny", "features=[aldmp]", sweep])
    assert code == 2
    assert expected in _one_error_line(err)
    assert not (tmp_path / "mlflow.db").exists()  # no parent run, no FAILED job
    assert not (tmp_path / "outputs").exists()


@pytest.mark.parametrize(
    "override",
    ["features.aldmp.device=cuda", "classifier=[mlp_torch]", "classifier=[logreg_torch]"],
)
def test_run_device_cuda_without_cuda_is_one_error_line(capsys, monkeypatch, tmp_path, override):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    monkeypatch.chdir(tmp_path)
    argv = ["dataset=tiny", "features=[aldmp]", override]
    if override.startswith("classifier="):
        name = override.split("[")[1].rstrip("]")
        argv.append(f"classifier.{name}.params.device=cuda")
    code, err = _run(capsys, argv)
    assert code == 2
    line = _one_error_line(err)
    assert "device='cuda' was asked for but CUDA is not available" in line
    assert ("features.aldmp" if "features" in override else "classifier.") in line


def test_run_too_few_trajectories_leaves_no_failed_run(capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    argv = ["dataset=tiny", "features=[bspline]", "dataset.loader.n_per_class=1", "progress=false"]
    code, err = _run(capsys, argv)
    assert code == 2
    assert "fewer than 2 trajectories" in _one_error_line(err)
    assert not (tmp_path / "mlflow.db").exists()  # refused before the run was created


def test_check_run_settings_names_the_key():
    cli.check_run_settings({"seed": 3, "model_logging": False, "objective": None})
    with pytest.raises(ConfigError, match=r"seed=True is not an integer"):
        cli.check_run_settings({"seed": True})
    with pytest.raises(ConfigError, match=r"tracking.enabled='yes' is not true or false"):
        cli.check_run_settings({"tracking": {"enabled": "yes"}})


# --------------------------------------------------------------------------------------------
# aldmp-predict: files and models that cannot be used
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def predict_model(tmp_path_factory):
    """A small model as an export folder and as a saved model folder, and a clean data file."""
    import export_samples

    from aldmp_torch.export.mlflow_model import save_model
    from aldmp_torch.export.standalone import export_standalone
    from aldmp_torch.features import ALDMPFeatures
    from aldmp_torch.recognition import TrajectoryClassifier, make_classifier

    train = export_samples.tiny_set(6, 0, time_scale=0.01)
    model = TrajectoryClassifier(ALDMPFeatures(n_basis=6), make_classifier("linear_svm"))
    model.fit(train)
    base = tmp_path_factory.mktemp("predict")
    frame = export_samples.long_frame(export_samples.tiny_set(4, 1, time_scale=0.01))
    frame.to_csv(base / "good.csv", index=False)
    frame.to_parquet(base / "good.parquet", index=False)
    return {
        "export": export_standalone(model, base / "export"),
        "saved": save_model(model, base / "saved"),
        "csv": base / "good.csv",
        "parquet": base / "good.parquet",
        "frame": frame,
    }


def _predict(capsys, argv: list[str]) -> tuple[int, str, str]:
    from aldmp_torch.export.predict import main

    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _predict_error(capsys, data, model, *extra) -> str:
    code, out, err = _predict(capsys, [data, "--model", model, *extra])
    assert code == 2
    assert out == ""
    return _one_error_line(err)


def test_predict_path_that_does_not_exist(predict_model, tmp_path, capsys):
    line = _predict_error(capsys, tmp_path / "nope.csv", predict_model["export"])
    assert f"{tmp_path / 'nope.csv'}: no such file or folder" in line


def test_predict_empty_file(predict_model, tmp_path, capsys):
    (tmp_path / "empty.csv").write_bytes(b"")
    line = _predict_error(capsys, tmp_path / "empty.csv", predict_model["export"])
    assert "empty.csv: the file is empty (0 bytes)" in line


def test_predict_header_only_file(predict_model, tmp_path, capsys):
    (tmp_path / "header.csv").write_text("trajectory_id,t,x,y\n")
    line = _predict_error(capsys, tmp_path / "header.csv", predict_model["export"])
    assert "header" in line and "no trajectories" in line


def test_predict_binary_file(predict_model, tmp_path, capsys):
    (tmp_path / "binary.csv").write_bytes(bytes(range(128, 256)) * 20)
    line = _predict_error(capsys, tmp_path / "binary.csv", predict_model["export"])
    assert "binary.csv: not UTF-8 text (byte 0x80 at offset 0)" in line


def test_predict_non_utf8_cell_in_a_csv(predict_model, tmp_path, capsys):
    text = predict_model["csv"].read_bytes().replace(b"reach_1_2", b"r\xe9ach_1_2")
    (tmp_path / "latin1.csv").write_bytes(text)
    line = _predict_error(capsys, tmp_path / "latin1.csv", predict_model["export"])
    assert "latin1.csv" in line and ("UTF-8" in line or "utf-8" in line)


@pytest.mark.parametrize("damage", ["truncated", "garbage"])
def test_predict_truncated_or_garbage_parquet(predict_model, tmp_path, capsys, damage):
    good = predict_model["parquet"].read_bytes()
    data = good[: len(good) // 2] if damage == "truncated" else bytes(range(256)) * 8
    path = tmp_path / f"{damage}.parquet"
    path.write_bytes(data)
    line = _predict_error(capsys, path, predict_model["export"])
    assert f"{path}: not a readable Parquet file" in line


def test_predict_output_pointing_at_a_folder(predict_model, tmp_path, capsys):
    line = _predict_error(
        capsys, predict_model["csv"], predict_model["export"], "--output", tmp_path
    )
    assert f"--output {tmp_path}: is a folder" in line


def test_predict_output_in_a_folder_that_does_not_exist(predict_model, tmp_path, capsys):
    target = tmp_path / "nowhere" / "pred.csv"
    line = _predict_error(capsys, predict_model["csv"], predict_model["export"], "--output", target)
    assert f"the folder {tmp_path / 'nowhere'} does not exist" in line


def _resign(folder) -> None:
    """Rewrite the manifest's checksums for the files as they are now (a tampered export that
    passes the checks: only onnxruntime can tell)."""
    import json

    from aldmp_torch.export import runtime

    path = folder / runtime.MANIFEST
    manifest = json.loads(path.read_text())
    for name in manifest["files"]:
        manifest["files"][name] = runtime.sha256_file(folder / name)
    manifest.pop("content_sha256", None)
    manifest["content_sha256"] = runtime.manifest_digest(manifest)
    path.write_text(json.dumps(manifest, indent=1))


@pytest.mark.parametrize("tamper", ["damaged", "swapped"])
def test_predict_model_damaged_or_swapped_past_the_checksums(
    predict_model, tmp_path, capsys, tamper
):
    import shutil

    folder = Path(shutil.copytree(predict_model["export"], tmp_path / tamper))
    features, classifier = folder / "features.onnx", folder / "classifier.onnx"
    if tamper == "damaged":
        features.write_bytes(features.read_bytes()[:200])
    else:
        a, b = features.read_bytes(), classifier.read_bytes()
        features.write_bytes(b)
        classifier.write_bytes(a)
    _resign(folder)
    line = _predict_error(capsys, predict_model["csv"], folder)
    assert f"model {folder}: onnxruntime cannot run it" in line


def test_predict_model_damaged_is_caught_by_the_checksum(predict_model, tmp_path, capsys):
    import shutil

    folder = Path(shutil.copytree(predict_model["export"], tmp_path / "damaged"))
    features = folder / "features.onnx"
    features.write_bytes(features.read_bytes()[:200])
    line = _predict_error(capsys, predict_model["csv"], folder)
    assert "features.onnx: checksum mismatch" in line


# --------------------------------------------------------------------------------------------
# aldmp-predict: bad trajectories are reported by id, the rest classified, one row each
# --------------------------------------------------------------------------------------------


def _spoil(frame, tid: str, cells: dict[int, tuple[str, object]]):
    """A copy of the long frame with cells of trajectory ``tid`` changed: {sample: (col, value)}."""
    frame = frame.astype({"x": object, "t": object})
    rows = frame.index[frame["trajectory_id"] == tid]
    for sample, (column, value) in cells.items():
        frame.loc[rows[sample], column] = value
    return frame


def _clean_predictions(predict_model, kind: str, path=None):
    from aldmp_torch.export.predict import load_predictor, predict_file

    path = predict_model["csv"] if path is None else path
    frame, _ = predict_file(load_predictor(str(predict_model[kind])), path)
    return frame.set_index("trajectory_id")


@pytest.mark.parametrize("kind", ["export", "saved"])
def test_predict_one_bad_cell_the_rest_classified(predict_model, tmp_path, capsys, kind):
    frame = _spoil(predict_model["frame"], "wave_1_2", {7: ("x", "abc")})
    frame.to_csv(tmp_path / "cell.csv", index=False)
    out = tmp_path / "pred.csv"
    code, _, err = _predict(
        capsys, [tmp_path / "cell.csv", "--model", predict_model[kind], "--output", out]
    )
    assert code == 0
    assert "Traceback" not in err
    assert "11 of 12 trajectories classified" in err
    assert "trajectory 'wave_1_2'" in err and "'abc'" in err
    pred = pd.read_csv(out).set_index("trajectory_id")
    assert pred.index.is_unique and len(pred) == 12
    assert not pred.loc["wave_1_2", "valid"] and "'abc'" in pred.loc["wave_1_2", "problem"]
    # the good rows are bitwise those of the clean file
    clean = _clean_predictions(predict_model, kind)
    spoilt = _clean_predictions(predict_model, kind, tmp_path / "cell.csv")
    good = [i for i in clean.index if i != "wave_1_2"]
    columns = [c for c in clean.columns if c.startswith(("decision.", "proba."))]
    assert list(pred.loc[good, "label"]) == list(clean.loc[good, "label"])
    np.testing.assert_array_equal(
        spoilt.loc[good, columns].to_numpy(), clean.loc[good, columns].to_numpy()
    )


@pytest.mark.parametrize("kind", ["export", "saved"])
def test_predict_trajectory_with_several_problems_is_one_row(predict_model, tmp_path, capsys, kind):
    frame = predict_model["frame"]
    for tid in ("reach_1_1", "circle_1_0"):
        t = frame.loc[frame["trajectory_id"] == tid, "t"].to_numpy()
        frame = _spoil(
            frame, tid, {3: ("x", "nan"), 6: ("t", t[2]), 9: ("x", "nan"), 12: ("t", t[8])}
        )
    frame.to_csv(tmp_path / "multi.csv", index=False)
    out = tmp_path / "pred.csv"
    code, _, err = _predict(
        capsys, [tmp_path / "multi.csv", "--model", predict_model[kind], "--output", out]
    )
    assert code == 0
    assert "10 of 12 trajectories classified" in err
    pred = pd.read_csv(out)
    assert pred["trajectory_id"].is_unique and len(pred) == 12
    bad = pred.set_index("trajectory_id").loc[["reach_1_1", "circle_1_0"]]
    assert not bad["valid"].any()
    for problem in bad["problem"]:  # every problem of the trajectory, in its one row
        assert problem.count("; ") >= 1
        assert "NaN" in problem and "not strictly increasing" in problem


def test_predict_every_trajectory_bad_is_exit_1_one_row_each(predict_model, tmp_path, capsys):
    frame = predict_model["frame"].copy()
    frame["x"] = np.nan
    frame.to_csv(tmp_path / "allbad.csv", index=False)
    out = tmp_path / "pred.csv"
    code, _, err = _predict(
        capsys, [tmp_path / "allbad.csv", "--model", predict_model["export"], "--output", out]
    )
    assert code == 1
    assert "0 of 12 trajectories classified" in err
    pred = pd.read_csv(out)
    assert pred["trajectory_id"].is_unique and len(pred) == 12


@pytest.mark.parametrize("key", ["bandwidth_factor", "rank_tol", "min_speed", "max_speed"])
def test_run_skills_setting_that_is_not_a_number(capsys, monkeypatch, tmp_path, key):
    monkeypatch.chdir(tmp_path)
    code, err = _run(capsys, ["experiment=skill_sim", f"skill.{key}=abc"])
    assert code == 2
    assert f"skill.{key}='abc' is not a number" in _one_error_line(err)
    assert not (tmp_path / "mlflow.db").exists()


def test_predict_garbage_c3d_file(predict_model, tmp_path, capsys):
    (tmp_path / "garbage.c3d").write_bytes(bytes(range(256)) * 8)
    line = _predict_error(capsys, tmp_path / "garbage.c3d", predict_model["export"])
    assert "garbage.c3d" in line and "cannot read C3D file" in line


@pytest.mark.parametrize("given,wrong", [("csv", "parquet"), ("parquet", "csv")])
def test_predict_wrong_format_option(predict_model, capsys, given, wrong):
    line = _predict_error(capsys, predict_model[given], predict_model["export"], "--format", wrong)
    assert str(predict_model[given]) in line
    assert ("not a readable Parquet file" if wrong == "parquet" else "not UTF-8 text") in line


def test_predict_folder_with_one_unreadable_file_classifies_the_rest(
    predict_model, tmp_path, capsys
):
    folder = tmp_path / "recordings"
    folder.mkdir()
    (folder / "a.csv").write_bytes(predict_model["csv"].read_bytes())
    (folder / "b.csv").write_bytes(bytes(range(128, 256)) * 20)
    out = tmp_path / "pred.csv"
    code, _, err = _predict(capsys, [folder, "--model", predict_model["export"], "--output", out])
    assert code == 0
    assert "Traceback" not in err
    assert f"not classified: file {folder / 'b.csv'}" in err
    assert "12 of 12 trajectories classified" in err
    assert len(pd.read_csv(out)) == 12


def test_check_server_that_is_not_mlflow_names_the_uri(tmp_path):
    import functools
    import http.server
    import threading

    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(tmp_path))
    server = http.server.HTTPServer(("127.0.0.1", 0), handler)  # no /health there: 404
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        uri = f"http://127.0.0.1:{server.server_port}"
        with pytest.raises(ConfigError, match=f"the server at {uri} is not an MLflow tracking"):
            trk.check_server(uri, timeout=5.0)
    finally:
        server.shutdown()
        server.server_close()
