"""Battery of issue 11, the command-line side: every input a user can get wrong ends with one
``error:`` line naming the file, row, trajectory or setting, and exit code 2, never a traceback.

The commands run in this process (``main([...])``), so the battery stays fast.
"""

from __future__ import annotations

import socket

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
