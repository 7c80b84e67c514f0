"""Tests of the command-line layer: every config file composes, bad configs give one message."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from aldmp_torch import cli
from aldmp_torch.errors import ConfigError
from aldmp_torch.recognition.experiment import build, check_config

CONFIG_DIR = Path(cli.CONFIG_DIR)
LIST_GROUPS = ("features", "classifier", "peers")
GROUPS = ("dataset", "features", "classifier", "peers", "split", "warp", "tracking")


def _options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONFIG_DIR / group).glob("*.yaml"))


def _compose(overrides=(), name="train", hydra_cfg=False):
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(name, overrides=list(overrides), return_hydra_config=hydra_cfg)
    return cfg


def _plain(cfg) -> dict:
    out = OmegaConf.to_container(cfg, resolve=True)
    out.pop("hydra", None)
    return out


def test_every_config_file_is_covered_by_a_test():
    covered = {"train.yaml", "compare.yaml", "hydra/default.yaml", "hydra/job_logging/aldmp.yaml"}
    covered |= {"hydra/job_logging/console.yaml"}
    covered |= {f"{g}/{o}.yaml" for g in GROUPS for o in _options(g)}
    covered |= {f"experiment/{o}.yaml" for o in _options("experiment")}
    covered |= {f"skill/{o}.yaml" for o in _options("skill")}
    files = {p.relative_to(CONFIG_DIR).as_posix() for p in CONFIG_DIR.rglob("*.yaml")}
    assert files == covered


def test_default_config_composes_and_is_valid():
    cfg = _plain(_compose())
    check_config(cfg)
    assert cfg["task"] == "recognition"
    assert set(cfg["features"]) == {"aldmp", "dmp", "bspline"}
    assert cfg["tracking"]["enabled"] is True


@pytest.mark.parametrize(
    "group,option", [(g, o) for g in GROUPS for o in _options(g)], ids=lambda v: str(v)
)
def test_every_group_option_composes(group, option):
    override = f"{group}=[{option}]" if group in LIST_GROUPS else f"{group}={option}"
    cfg = _plain(_compose([override]))
    if group in LIST_GROUPS:
        assert list(cfg[group]) == [option]  # each file holds exactly its own entry
    if group == "peers":
        cfg["features"] = {}
    check_config(cfg)
    if group in ("features", "peers"):  # every parameter in the file is one the class accepts
        build(cfg[group][option], where=f"{group}.{option}")


@pytest.mark.parametrize("experiment", _options("experiment"))
def test_every_experiment_composes(experiment):
    cfg = _plain(_compose([f"experiment={experiment}"]))
    module = cli._task_module(cfg["task"])  # recognition or skills
    module.check_config(cfg)
    assert cfg["name"] == experiment


@pytest.mark.parametrize("option", _options("skill"))
def test_every_skill_option_composes(option):
    from aldmp_torch.skills.experiment import skill_settings

    cfg = _plain(_compose([f"+skill={option}", "task=skills", "dataset=sim_skill"]))
    assert skill_settings(cfg)  # every key is a known skill option


def test_paper_sim_is_the_papers_protocol():
    cfg = _plain(_compose(["experiment=paper_sim"]))
    assert cfg["dataset"]["name"] == "sim_recognition"
    assert cfg["split"]["ratios"] == [0.2]
    assert list(cfg["classifier"]) == ["linear_svm"]
    assert all(cfg["features"][f]["n_basis"] == 20 for f in ("aldmp", "dmp", "bspline"))
    assert cfg["warp"]["tests"]["warped"]["warp"] == "paper"


def test_paper_real_is_the_papers_protocol():
    cfg = _plain(_compose(["experiment=paper_real"]))
    assert cfg["dataset"]["name"] == "msr_action3d"
    assert cfg["split"]["ratios"] == [0.1, 0.2, 0.3, 0.4, 0.5]
    assert set(cfg["classifier"]) == {"linear_svm", "rbf_svm"}
    assert len(cfg["split"]["seeds"]) >= 3
    lasa = _plain(_compose(["experiment=paper_real_lasa"]))
    assert lasa["dataset"]["name"] == "lasa" and lasa["split"] == cfg["split"]


def test_hydra_settings():
    cfg = _compose(hydra_cfg=True)
    hydra_cfg = cfg.hydra
    assert (
        hydra_cfg.callbacks.mlflow_parent._target_ == "aldmp_torch.tracking.MlflowMultirunCallback"
    )
    assert hydra_cfg.job.chdir is False
    # the project's INFO messages reach stderr and the job's cli.log; other libraries' warnings
    assert hydra_cfg.job_logging.loggers.aldmp_torch.level == "INFO"
    assert hydra_cfg.job_logging.root.level == "WARNING"
    assert set(hydra_cfg.job_logging.root.handlers) == {"console", "file"}
    assert str(hydra_cfg.run.dir).startswith("outputs/")
    assert str(hydra_cfg.sweep.dir).startswith("outputs/")


def test_tracking_uri_lives_in_the_tracking_group(monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    assert _plain(_compose())["tracking"]["uri"] == "sqlite:///mlflow.db"
    assert _plain(_compose(["tracking=server"]))["tracking"]["uri"].startswith("http://127.0.0.1")
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://example:5000")
    assert _plain(_compose())["tracking"]["uri"] == "http://example:5000"


def test_compare_config_composes():
    cfg = _plain(_compose(["experiments=paper_sim"], name="compare"))
    assert (
        cfg["experiments"] == "paper_sim" and cfg["output_dir"] == "outputs/reports"
    )  # never the committed reports/ by default
    assert "uri" in cfg["tracking"]


# --------------------------------------------------------------------------------------------
# bad configuration: one clear message, exit code 2
# --------------------------------------------------------------------------------------------


def _run_main_in_process(capsys, argv):
    """`aldmp-run argv` in this process (the caller has moved into a temporary directory)."""
    with pytest.raises(SystemExit) as exc:
        cli.run_main(argv)
    err = capsys.readouterr().err
    return exc.value.code, err


@pytest.mark.parametrize(
    "argv,expected",
    [
        (["dataset=no_such_set"], "unknown dataset 'no_such_set'"),
        (["features=[aldmp,no_such_feature]"], "unknown feature type 'no_such_feature'"),
        (["classifier=[svm9]"], "unknown classifier 'svm9'"),
        (["-m", "dataset=tiny,nope"], "unknown dataset 'nope'"),
        (["split.ratio=0.2"], "split.ratio"),
    ],
)
def test_bad_choice_is_one_message(capsys, monkeypatch, tmp_path, argv, expected):
    monkeypatch.chdir(tmp_path)
    code, err = _run_main_in_process(capsys, argv)
    assert code == 2
    assert err.startswith("error: ") and expected in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_unknown_dataset_lists_the_available_ones():
    with pytest.raises(ConfigError, match="available: .*tiny"):
        cli.check_overrides(["dataset=nope"])
    cli.check_overrides(["dataset=tiny", "features=[aldmp,dmp]", "split.ratios=[0.1]", "~peers"])


@pytest.mark.parametrize(
    "argv,expected",
    [
        (["split.ratios=[0.0,0.5]"], "not a train ratio in (0, 1)"),
        (["split.ratios=[1.5]"], "not a train ratio in (0, 1)"),
        (["features=[]", "peers=[]"], "no feature type selected"),
        (["split.seeds=[]"], "split.seeds"),
        (["task=dance"], "task='dance'"),
    ],
)
def test_invalid_values_are_one_message(capsys, monkeypatch, tmp_path, argv, expected):
    monkeypatch.chdir(tmp_path)
    code, err = _run_main_in_process(capsys, ["dataset=tiny", "tracking=none", *argv])
    assert code == 2, err
    assert err.startswith("error: ") and expected in err
    assert "Traceback" not in err


def _run_cli(args, tmp_path):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run(
        [sys.executable, "-m", "aldmp_torch.cli", *args],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_missing_data_path_is_one_message(tmp_path):
    proc = _run_cli(
        ["dataset=msr_action3d", f"dataset.loader.path={tmp_path}/nowhere", "tracking=none"],
        tmp_path,
    )
    assert proc.returncode == 2, proc.stderr
    assert "error: " in proc.stderr and "nowhere" in proc.stderr
    assert "dataset.loader.path=" in proc.stderr  # the override a CLI user types
    assert "Traceback" not in proc.stderr


def test_fewer_samples_than_classes_is_one_message(capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    argv = ["dataset=tiny", "dataset.loader.n_per_class=1", "tracking=none", "progress=false"]
    code, err = _run_main_in_process(capsys, argv)
    assert code == 2
    # found after loading: the progress messages come first, the one error line last
    lines = err.strip().splitlines()
    assert lines[-1].startswith("error: ") and "fewer than 2 trajectories" in lines[-1]
    assert sum(line.startswith("error:") for line in lines) == 1
    assert "Traceback" not in err


# --------------------------------------------------------------------------------------------
# unknown keys, logging, quiet, help
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv,expected",
    [
        (["split.ratio=0.3"], "'split.ratios'"),
        (["+split.ratio=0.3"], "'split.ratios'"),  # Hydra's hint must not train silently
        (["-m", "+split.ratio=0.1,0.3"], "'split.ratios'"),
        (["+features.aldmp.n_basi=3"], "'features.aldmp.n_basis'"),
        (["+dataset.loader.n_per_clas=3"], "'dataset.loader.n_per_class'"),
        (["+quite=true"], "'quiet'"),
    ],
)
def test_unknown_keys_are_refused_naming_the_close_match(
    capsys, monkeypatch, tmp_path, argv, expected
):
    monkeypatch.chdir(tmp_path)
    flags = [a for a in argv if a == "-m"]
    argv = [*flags, "dataset=tiny", "tracking=none", *(a for a in argv if a != "-m")]
    code, err = _run_main_in_process(capsys, argv)
    assert code == 2
    assert err.startswith("error: unknown config key") and expected in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "outputs").exists()  # refused before Hydra creates anything


def test_keys_a_target_accepts_and_free_form_keys_pass():
    cli.check_keys(["dataset=tiny", "+dataset.loader.progress=false"])  # a loader keyword
    cli.check_keys(["+classifier.linear_svm.params.tol=0.01", "features.aldmp.n_basis=5"])
    cli.check_keys(["experiment=paper_real", "split.ratios=[0.1]", "hydra.verbose=true"])
    cli.check_keys(["+skill=default", "task=skills", "dataset=sim_skill", "skill.n_basis=5"])
    with pytest.raises(ConfigError, match="'features.aldmp.n_basis'"):
        cli.check_keys(["features.aldmp.nbasis=5"])
    with pytest.raises(ConfigError, match="unknown config key 'metrc'.*'metric'"):
        cli.check_keys(["metrc=accuracy"], "compare")


def _tiny_job(tmp_path, *extra):
    return [
        "dataset=tiny",
        "features=[aldmp]",
        "features.aldmp.n_basis=6",
        "warp=none",
        "tracking=none",
        f"hydra.run.dir={tmp_path}/run",
        *extra,
    ]


def test_a_job_logs_to_stderr_and_to_its_log_file(capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    cli.run_main(_tiny_job(tmp_path, "progress=false"))
    err = capsys.readouterr().err
    assert "loading the data set tiny" in err and "fitting and evaluating" in err
    text = (tmp_path / "run" / "cli.log").read_text()
    assert "[aldmp_torch.recognition.experiment][INFO]" in text and "loaded 18 trajectories" in text


def test_quiet_keeps_the_console_to_warnings_and_the_results(capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    cli.run_main(_tiny_job(tmp_path, "quiet=true"))
    captured = capsys.readouterr()
    assert "loading" not in captured.err and "fit+evaluate" not in captured.err
    assert "accuracy (%)" in captured.out  # the results are still printed
    assert "loading the data set tiny" in (tmp_path / "run" / "cli.log").read_text()


@pytest.mark.slow
def test_quiet_tracked_run_with_model_logging_prints_no_mlflow_info(tmp_path, new_store):
    # MLflow logs through a stderr handler of its own, at INFO unless told otherwise
    job = [a for a in _tiny_job(tmp_path, "quiet=true") if a != "tracking=none"]
    proc = _run_cli_app("run", [*job, f"tracking.uri={new_store(tmp_path)}"])
    assert proc.returncode == 0, proc.stderr
    assert "MLflow run:" in proc.stdout and "models: aldmp-" in proc.stdout
    assert "INFO" not in proc.stderr, proc.stderr


def test_hydra_verbose_shows_the_projects_debug_messages(capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    cli.run_main(_tiny_job(tmp_path, "progress=false", "hydra.verbose=true"))
    assert "features aldmp of original" in capsys.readouterr().err


@pytest.mark.parametrize(
    "app,expected,absent",
    [
        (
            "run",
            [
                "aldmp-run",
                "experiment=paper_sim",
                "'split.seeds=[0],[1],[2]'",
                "quiet=true",
                "classifier:",
            ],
            [],
        ),
        (
            "compare",
            ["aldmp-compare", "experiments=", "sweep=", "output_dir"],
            ["classifier:", "peers:", "warp:"],
        ),
    ],
)
def test_help_texts(app, expected, absent):
    proc = _run_cli_app(app, ["--help"])
    assert proc.returncode == 0, proc.stderr
    for text in expected:
        assert text in proc.stdout, text
    for text in absent:
        assert text not in proc.stdout, text
    assert "powered by Hydra" not in proc.stdout


def _run_cli_app(app, args):
    code = f"import sys; from aldmp_torch.cli import {app}_main; {app}_main(sys.argv[1:])"
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )
