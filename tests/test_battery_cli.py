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
