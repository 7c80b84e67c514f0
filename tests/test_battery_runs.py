"""Battery of issue 11, runs: nothing lost (killed runs, concurrent runs, first store creation).

These start real processes: a run killed with SIGKILL, two runs started at once on a store that
does not exist yet.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from aldmp_torch import cli
from aldmp_torch import tracking as trk
from aldmp_torch.recognition.experiment import result_key
from aldmp_torch.reporting import compare as rc

ROOT = Path(__file__).resolve().parents[1]

_KILLED_RUN = textwrap.dedent(
    """
    import sys, time
    from aldmp_torch import tracking as trk
    from aldmp_torch.recognition.experiment import result_key
    logger = trk.start_run({"uri": sys.argv[1]}, "battery", run_name="killed")
    logger.log_params({"dataset": {"name": "tiny"}})
    logger.log_metrics({result_key("accuracy", "aldmp", "linear_svm", "r0.2", 0): 0.0})
    logger.client.create_logged_model(
        logger.client.get_run(logger.run_id).info.experiment_id,
        name="model",
        source_run_id=logger.run_id,
    )
    print(logger.run_id, flush=True)
    time.sleep(600)
    """
)


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("MLFLOW_TRACKING_URI", None)
    return env


def _finished_run(store: str) -> str:
    with trk.mlflow_run({"uri": store}, "battery", run_name="finished") as logger:
        logger.log_params({"dataset": {"name": "tiny"}})
        logger.log_metrics(
            {result_key("accuracy", "aldmp", "linear_svm", "r0.2", seed): 0.9 for seed in (0, 1)}
        )
    return logger.run_id


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory, new_store) -> tuple[str, str, str]:
    """A store with one finished run and one run whose process was killed with SIGKILL."""
    store = new_store(tmp_path_factory.mktemp("killed"))
    finished = _finished_run(store)
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILLED_RUN, store],
        stdout=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    try:
        run_id = proc.stdout.readline().strip()
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    assert run_id
    return store, finished, run_id


@pytest.mark.slow
def test_run_killed_with_sigkill_stays_out_of_the_report(killed_run, tmp_path, capsys):
    store, finished, killed = killed_run
    client = trk.make_client(store)
    assert client.get_run(killed).info.status == "RUNNING"  # MLflow cannot know it died

    results, _, runs = rc.load_results(store, experiments="battery")
    assert set(results["run_id"]) == {finished}
    assert runs.attrs["left_out"] == {"RUNNING": 1}
    path = rc.compare(store, experiments="battery", output_dir=tmp_path / "reports")
    text = path.read_text()
    assert "1 unfinished run left out: 1 RUNNING" in text
    assert "aldmp-runs --mark-abandoned" in text
    assert "(n=2)" in text  # the finished run's two seeds, not the killed run's 0.0
    assert "1 unfinished run left out" in capsys.readouterr().err


@pytest.mark.slow
def test_run_killed_with_sigkill_is_found_and_marked_abandoned(killed_run, capsys):
    """Runs after the report test (same store): the killed run is then marked."""
    store, finished, killed = killed_run
    assert cli.runs_main(["--tracking-uri", store]) == 0
    out, err = capsys.readouterr()
    assert killed in out and finished not in out
    assert "no longer exists" in out
    assert "1 abandoned run; end them with --mark-abandoned" in err

    assert cli.runs_main(["--tracking-uri", store, "--mark-abandoned"]) == 0
    assert "1 run marked KILLED" in capsys.readouterr().err
    client = trk.make_client(store)
    run = client.get_run(killed)
    assert run.info.status == "KILLED"
    assert run.data.tags["aldmp.abandoned"] == "true"
    models = client.search_logged_models([run.info.experiment_id])
    assert [str(m.status) for m in models if m.source_run_id == killed] == ["FAILED"]
    assert client.get_run(finished).info.status == "FINISHED"
    # marking again finds nothing
    assert cli.runs_main(["--tracking-uri", store]) == 0
    assert "0 abandoned runs" in capsys.readouterr().err


def test_unfinished_runs_are_left_out_with_their_reason():
    import pandas as pd

    runs = pd.DataFrame(
        {"run_id": ["a", "b", "c", "d"], "status": ["FINISHED", "RUNNING", "FAILED", "RUNNING"]}
    )
    metrics = pd.DataFrame({"run_id": ["a", "b", "c"], "key": ["k"] * 3, "value": [1.0] * 3})
    kept, kept_metrics, left_out = trk.finished_only(runs, metrics)
    assert list(kept["run_id"]) == ["a"] and list(kept_metrics["run_id"]) == ["a"]
    assert left_out == {"RUNNING": 2, "FAILED": 1}
    text = trk.describe_left_out(left_out)
    assert text.startswith("3 unfinished runs left out: 1 FAILED (failed); 2 RUNNING (not ended")
    assert trk.describe_left_out({}) == ""


@pytest.mark.slow
def test_two_runs_started_at_once_without_a_store_both_finish(tmp_path):
    """Two `aldmp-run` at once in a folder without mlflow.db: both runs are FINISHED (the
    schema is created under a lock) and each has its own output folder."""
    command = [
        sys.executable,
        "-c",
        "from aldmp_torch.cli import run_main; run_main()",
        "dataset=tiny",
        "features=[bspline]",
        "features.bspline.n_basis=6",
        "split.seeds=[0]",
        "warp=none",
        "model_logging=false",
        "progress=false",
        "print_table=false",
        "name=concurrent",
    ]
    procs = [
        subprocess.Popen(
            command,
            cwd=tmp_path,
            env=_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    outputs = [p.communicate(timeout=300) for p in procs]
    for proc, (_, err) in zip(procs, outputs, strict=True):
        assert proc.returncode == 0, err
    client = trk.make_client(f"sqlite:///{tmp_path}/mlflow.db")
    experiment = client.get_experiment_by_name("concurrent")
    runs = client.search_runs([experiment.experiment_id])
    assert [r.info.status for r in runs] == ["FINISHED", "FINISHED"]
    folders = {r.data.tags["aldmp.output_dir"] for r in runs}
    assert len(folders) == 2
    assert all(Path(f).is_dir() for f in folders)


_TERMINATED_RUN = textwrap.dedent(
    """
    import sys, time
    from aldmp_torch import tracking as trk
    with trk.mlflow_run({"uri": sys.argv[1]}, "battery", run_name="terminated") as logger:
        print(logger.run_id, flush=True)
        time.sleep(600)
    """
)


@pytest.mark.slow
def test_run_stopped_with_sigterm_is_ended_killed(killed_run):
    store = killed_run[0]
    proc = subprocess.Popen(
        [sys.executable, "-c", _TERMINATED_RUN, store],
        stdout=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    try:
        run_id = proc.stdout.readline().strip()
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=120)
        proc.stdout.close()
    run = trk.make_client(store).get_run(run_id)
    assert run.info.status == "KILLED"
    assert run.data.tags["aldmp.error"] == "terminated by SIGTERM"


def test_running_run_of_a_live_process_is_not_abandoned_unless_older_than(
    tmp_path, capsys, new_store
):
    store = new_store(tmp_path)
    logger = trk.start_run({"uri": store}, "battery", run_name="alive")  # this process: alive
    assert trk.find_abandoned_runs(store) == []
    (found,) = trk.find_abandoned_runs(store, older_than_hours=0.0)
    assert found["run_id"] == logger.run_id and "running for" in found["reason"]
    assert cli.runs_main(["--tracking-uri", store, "--older-than", "0", "--mark-abandoned"]) == 0
    assert "1 run marked KILLED" in capsys.readouterr().err
    assert logger.client.get_run(logger.run_id).info.status == "KILLED"
