"""Sweeps on other launchers (joblib, Ray) with correct tracking: one parent, linked children."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from mlflow_server import running_mlflow_server
from omegaconf import OmegaConf

from aldmp_torch import cli
from aldmp_torch import tracking as trk
from aldmp_torch.errors import ConfigError

RAY_LAUNCHER = "hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher"
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    "uri,launcher,refused",
    [
        ("sqlite:///mlflow.db", RAY_LAUNCHER, True),
        (None, RAY_LAUNCHER, True),
        ("sqlite:////shared/mlflow.db", RAY_LAUNCHER, False),
        ("http://127.0.0.1:5000", RAY_LAUNCHER, False),
        ("sqlite:///mlflow.db", "hydra._internal.core_plugins.basic_launcher.BasicLauncher", False),
        (
            "sqlite:///mlflow.db",
            "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher",
            False,
        ),
    ],
)
def test_check_sweep_store(monkeypatch, uri, launcher, refused):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    if refused:
        with pytest.raises(ConfigError, match="tracking=server"):
            trk.check_sweep_store({"uri": uri}, launcher)
    else:
        trk.check_sweep_store({"uri": uri}, launcher)
    trk.check_sweep_store({"enabled": False, "uri": uri}, launcher)  # no tracking: no store


def test_relative_sqlite_with_the_ray_launcher_is_one_message(capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    argv = ["-m", "dataset=tiny", "split.seeds=[0],[1]", f"hydra.launcher._target_={RAY_LAUNCHER}"]
    with pytest.raises(SystemExit) as exc:
        cli.run_main(argv)
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and err.startswith("error: ") and "\n" not in err
    assert "relative SQLite path" in err and "tracking=server" in err
    assert not (tmp_path / "mlflow.db").exists()


def _sweep_config(store: str, sweep_dir: Path):
    return OmegaConf.create(
        {
            "name": "sweep_explicit",
            "task": "recognition",
            "tracking": {"uri": store},
            "hydra": {
                "sweep": {"dir": str(sweep_dir)},
                "sweeper": {"_target_": "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"},
                "launcher": {"_target_": RAY_LAUNCHER},
                "overrides": {"task": ["seed=1,2,3"], "hydra": []},
            },
        }
    )


def test_parent_id_and_absolute_uri_reach_the_jobs_explicitly(tmp_path, monkeypatch, new_store):
    store = new_store(tmp_path)
    config = _sweep_config(store, tmp_path / "sweep")
    callback = trk.MlflowMultirunCallback()
    callback.on_multirun_start(config)
    parent_id = os.environ[trk.PARENT_RUN_ENV]
    explicit = list(config.hydra.overrides.hydra)
    assert f"++tracking.{trk.PARENT_KEY}={parent_id}" in explicit
    assert f"++tracking.{trk.URI_KEY}='{store}'" in explicit  # absolute already: tmp_path is
    # a job on another machine: no environment, no sweep folder; only its own config
    monkeypatch.delenv(trk.PARENT_RUN_ENV)
    monkeypatch.delenv(trk.SWEEP_ID_ENV)
    from tests.test_experiment import tiny_cfg

    tracking = {"uri": "sqlite:///elsewhere.db", trk.PARENT_KEY: parent_id, trk.SWEEP_KEY: "s-1"}
    tracking[trk.URI_KEY] = store  # the parent's store wins over the job's relative one
    monkeypatch.chdir(tmp_path / "sweep")
    cfg = tiny_cfg(tracking=tracking, split={"protocol": "ratio", "ratios": [0.5], "seeds": [0]})
    cfg["model_logging"] = False
    cli.run_task(cfg, context={"multirun": True, "job_num": 0})
    callback._abandoned()  # the launcher "failed" before on_multirun_end: 1 of 3 jobs ran
    client = trk.make_client(store)
    parent = client.get_run(parent_id)
    assert parent.info.status == "FAILED"
    assert (
        parent.data.tags["aldmp.n_jobs"] == "1" and parent.data.tags["aldmp.n_jobs_planned"] == "3"
    )
    (child,) = client.search_runs(
        [parent.info.experiment_id], filter_string=f"tags.`mlflow.parentRunId` = '{parent_id}'"
    )
    assert child.data.tags[trk.TAG_SWEEP] == "s-1" and child.info.status == "FINISHED"
    assert not any(k.startswith("tracking") for k in child.data.params)
    assert not (tmp_path / "sweep" / "elsewhere.db").exists()


# --------------------------------------------------------------------------------------------
# real launchers and a real tracking server (slow)
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """``mlflow server`` on 127.0.0.1 with a SQLite backend, stopped after the module."""
    with running_mlflow_server(tmp_path_factory.mktemp("server")) as uri:
        yield uri


def _sweep(tmp_path, uri, name, *extra):
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "MLFLOW_TRACKING_URI": ""}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "aldmp_torch.cli",
            "-m",
            "dataset=tiny",
            "features=[aldmp]",
            "features.aldmp.n_basis=8",
            "split.seeds=[0],[1]",
            f"name={name}",
            "tracking=server",
            f"tracking.uri={uri}",
            f"hydra.sweep.dir={tmp_path}/sweep",
            "progress=false",
            "model_logging=false",
            *extra,
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def _runs(uri, name):
    client = trk.make_client(uri)
    runs = client.search_runs([client.get_experiment_by_name(name).experiment_id])
    parents = [r for r in runs if r.data.tags.get(trk.TAG_ROLE) == "parent"]
    children = [r for r in runs if r.data.tags.get(trk.TAG_ROLE) == "job"]
    return parents, children


def _check_linked(uri, name, n_jobs=2):
    (parent,), children = _runs(uri, name)
    assert parent.info.status == "FINISHED"
    assert (
        parent.data.tags["aldmp.n_jobs"] == parent.data.tags["aldmp.n_jobs_planned"] == str(n_jobs)
    )
    assert len(children) == n_jobs
    for child in children:
        assert child.data.tags["mlflow.parentRunId"] == parent.info.run_id
        assert child.data.tags[trk.TAG_SWEEP] == parent.data.tags[trk.TAG_SWEEP]
        assert child.info.status == "FINISHED"
        assert child.data.tags[trk.TAG_PID] != parent.data.tags[trk.TAG_PID]  # other processes
    return parent, children


@pytest.mark.slow
def test_joblib_sweep_on_a_tracking_server(tmp_path, server):
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    proc = _sweep(
        tmp_path, server, "sweep_joblib", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2"
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    _check_linked(server, "sweep_joblib")


@pytest.mark.slow
def test_ray_launcher_sweep_on_a_tracking_server(tmp_path, server):
    pytest.importorskip("hydra_plugins.hydra_ray_launcher")
    proc = _sweep(
        tmp_path,
        server,
        "sweep_ray",
        "hydra/launcher=ray",
        "+hydra.launcher.ray.init.num_cpus=2",
        "+hydra.launcher.ray.init.include_dashboard=false",
        "+hydra.launcher.ray.init._node_ip_address=127.0.0.1",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    parent, _ = _check_linked(server, "sweep_ray")
    job_hydra = OmegaConf.load(tmp_path / "sweep" / "0" / ".hydra" / "hydra.yaml")
    job_overrides = list(job_hydra.hydra.overrides.task)
    assert f"++tracking.parent_run_id={parent.info.run_id}" in job_overrides
    assert any(o.startswith("++tracking.sweep_uri='http://127.0.0.1:") for o in job_overrides)
    assert "parent_run_id" not in job_hydra.hydra.job.override_dirname


@pytest.mark.slow
def test_a_failing_launcher_ends_the_parent_failed(tmp_path, server):
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    proc = _sweep(
        tmp_path, server, "sweep_broken", "hydra/launcher=joblib", "hydra.launcher.n_jobs=0"
    )
    assert proc.returncode != 0
    (parent,), children = _runs(server, "sweep_broken")
    assert parent.info.status == "FAILED" and not children
    assert (
        parent.data.tags["aldmp.n_jobs"] == "0"
        and "launcher failed" in parent.data.tags["aldmp.error"]
    )
