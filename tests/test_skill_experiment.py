"""Tests of the skill-learning experiment function and its configs (Sec. 5)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from aldmp_torch.errors import ConfigError, DataError
from aldmp_torch.runlog import NullLogger
from aldmp_torch.skills.experiment import (
    DEFAULTS,
    check_config,
    example_indices,
    parse_result_key,
    result_key,
    run,
    skill_settings,
    via_distances,
)

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
FAST = {"n_basis": 10, "n_speed_basis": 8, "steps": 200, "n_eval": 100, "chunk_size": 16}


def _sim_cfg(n: int = 30, **skill) -> dict:
    return {
        "task": "skills",
        "progress": False,
        "dataset": {
            "name": "sim_skill",
            "loader": {
                "_target_": "aldmp_torch.datasets.simulated.make_skill_set",
                "n": n,
                "seed": 1,
            },
        },
        "skill": {**FAST, **skill},
    }


def test_settings_defaults_and_unknown_keys():
    s = skill_settings({})
    assert s == DEFAULTS and s is not DEFAULTS
    assert skill_settings({"skill": {"method": "linear"}})["method"] == "linear"
    with pytest.raises(ConfigError, match="unknown skill option"):
        skill_settings({"skill": {"bandwith": 0.1}})


@pytest.mark.parametrize(
    "bad",
    [
        {"method": "cubic"},
        {"bandwidth": "wide"},
        {"bandwidth": -1.0},
        {"bandwidth_factor": 1.0},
        {"steps": 0},
        {"n_basis": 2.5},
        {"on_empty": "nan"},
        {"rank_tol": 1.0},
        {"subsets": "each"},
        {"aldmp": {"n_bases": 3}},
        {"dmp": {"scaling": "weird"}},
    ],
)
def test_check_config_rejects_bad_values(bad):
    with pytest.raises(ConfigError):
        check_config(_sim_cfg(**bad))


def test_check_config_needs_a_loader():
    with pytest.raises(ConfigError):
        check_config({"skill": {}})
    with pytest.raises(ConfigError):
        check_config({"dataset": {"name": "x", "loader": {"path": "y"}}})


def test_result_keys_round_trip():
    key = result_key("mse_p90", "aldmp", "roag", "p03")
    assert key == "mse_p90/aldmp/roag/p03"
    assert parse_result_key(key) == {
        "metric": "mse_p90",
        "primitive": "aldmp",
        "dataset": "roag",
        "subset": "p03",
    }
    assert parse_result_key("time/loo/roag") is None


def test_example_indices_are_median_and_upper_ranks():
    mse = np.array([5.0, 1.0, 3.0, 2.0, 4.0])
    assert example_indices(mse, 2) == [2, 0]  # median (3.0) and the 90th-percentile rank (5.0)
    assert example_indices(mse, 1) == [2]
    assert example_indices(mse, 0) == [] and example_indices(np.zeros(0), 2) == []


def test_via_distance_of_a_path_through_the_point_is_zero():
    from aldmp_torch.kinematics import load_arm

    arm = load_arm("arm_4dof")
    q = np.linspace([0.1, 0.2, 0.0, 1.2], [0.7, 0.3, 0.1, 1.8], 50)[None]
    hand = arm.fk(q)[0].numpy()
    d = via_distances(q, arm, hand[20], None)
    assert d.shape == (1,) and d[0] < 1e-9
    # against a brute-force distance to a densely interpolated polyline
    point = hand[20] + np.array([0.03, -0.02, 0.05])
    u = np.linspace(0, 1, 200)[:, None]
    dense = np.concatenate([(1 - u) * a + u * b for a, b in zip(hand[:-1], hand[1:], strict=True)])
    off = via_distances(q, arm, point, None)
    assert off[0] == pytest.approx(np.linalg.norm(dense - point, axis=1).min(), rel=1e-4)
    # a 2-D via point lies on the plane z = plane_z
    flat = via_distances(q, arm, hand[20][:2], float(hand[20][2]))
    assert flat[0] < 1e-9


def test_end_to_end_on_the_simulated_set():
    logger = NullLogger()
    metrics = run(_sim_cfg(n=30), logger)
    key = lambda m, p: result_key(m, p, "sim_skill", "all")  # noqa: E731
    n_int = metrics[key("n_internal", "data")]
    assert n_int >= 10
    for m in ("mse_median", "mse_mean", "mse_p90", "repro_mse_median"):
        for p in ("aldmp", "dmp"):
            assert math.isfinite(metrics[key(m, p)])
    # the paper's claim on its simulated set (Sec. 5.1): better generalization, via point kept
    assert metrics[key("mse_median", "aldmp")] < metrics[key("mse_median", "dmp")]
    assert metrics[key("mse_p90", "aldmp")] < metrics[key("mse_p90", "dmp")]
    assert metrics[key("via_distance_median", "aldmp")] < metrics[key("via_distance_median", "dmp")]
    assert metrics[key("via_distance_median", "demo")] < 1e-3
    assert set(logger.figures) == {
        "figures/fig3_plane_sim_skill_all.png",
        "figures/fig4_mse_sim_skill_all.png",
        "figures/fig6_paths_sim_skill_all.png",
    }
    table = logger.tables["tables/loo_sim_skill_all.csv"]
    assert len(table) == n_int
    assert {"trajectory_id", "q0", "q1", "mse_aldmp", "mse_dmp", "via_distance_aldmp"} <= set(
        table.columns
    )
    assert logger.metrics == {k: v for k, v in metrics.items() if not k.startswith("time/load")}


def _grouped_parquet(tmp_path: Path) -> Path:
    from aldmp_torch.datasets.simulated import make_skill_set

    a = make_skill_set(n=16, seed=2, space="cartesian")
    b = make_skill_set(n=16, seed=3, space="cartesian")
    from aldmp_torch.datasets import concat

    ts = concat(
        [a.replace(ids=[f"a{i}" for i in range(16)]), b.replace(ids=[f"b{i}" for i in range(16)])]
    )
    ts = ts.replace(groups=np.array(["A"] * 16 + ["B"] * 16))
    return ts.to_parquet(tmp_path / "grouped.parquet")


def test_groups_and_pooled_subsets_without_kinematics(tmp_path):
    path = _grouped_parquet(tmp_path)
    cfg = {
        "progress": False,
        "skill": {
            **FAST,
            "figures": False,
            "datasets": {
                "toy": {
                    "loader": {
                        "_target_": "aldmp_torch.datasets.generic.load_parquet",
                        "path": str(path),
                    },
                    "subsets": "groups_and_pooled",
                }
            },
        },
    }
    logger = NullLogger()
    metrics = run(cfg, logger)
    for subset in ("A", "B", "all"):
        assert result_key("n_internal", "data", "toy", subset) in metrics
        assert math.isfinite(metrics[result_key("mse_median", "aldmp", "toy", subset)])
    assert not any(k.startswith("via_distance") for k in metrics)  # no arm: no via distance
    assert (
        metrics[result_key("n_internal", "data", "toy", "all")]
        > metrics[result_key("n_internal", "data", "toy", "A")]
    )
    assert logger.figures == {}


def test_missing_queries_or_groups_are_data_errors(tmp_path):
    from aldmp_torch.datasets.simulated import make_skill_set

    ts = make_skill_set(n=8, seed=0, space="cartesian")
    path = ts.to_parquet(tmp_path / "nogroups.parquet")
    loader = {"_target_": "aldmp_torch.datasets.generic.load_parquet", "path": str(path)}
    cfg = {
        "progress": False,
        "skill": {**FAST, "subsets": "groups"},
        "dataset": {"name": "x", "loader": loader},
    }
    with pytest.raises(DataError, match="groups"):
        run(cfg)
    nq = ts.replace(queries=None).to_parquet(tmp_path / "noq.parquet")
    cfg["dataset"]["loader"] = {**loader, "path": str(nq)}
    cfg["skill"]["subsets"] = "pooled"
    with pytest.raises(DataError, match="queries"):
        run(cfg)


@pytest.mark.parametrize("experiment", ["skill_sim", "skill_real"])
def test_experiment_configs_compose_and_validate(experiment):
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("train", overrides=[f"experiment={experiment}"])
    plain = OmegaConf.to_container(cfg, resolve=True)
    assert plain["task"] == "skills" and plain["name"] == experiment
    check_config(plain)
    if experiment == "skill_real":
        ds = plain["skill"]["datasets"]
        assert set(ds) == {"roag", "kuka"}
        assert ds["roag"]["subsets"] == "groups_and_pooled"
        assert ds["roag"]["loader"]["_target_"].endswith("load_roag")


def test_run_through_the_pipeline_on_a_temporary_tracking_store(tmp_path, new_store):
    from hydra import compose, initialize_config_dir

    from aldmp_torch.cli import run_task
    from aldmp_torch.tracking import load_runs

    uri = new_store(tmp_path)
    overrides = [
        "experiment=skill_sim",
        "dataset.loader.n=20",
        "skill.n_basis=8",
        "skill.n_speed_basis=6",
        "skill.steps=150",
        "skill.n_eval=60",
        "skill.n_examples=1",
        "progress=false",
        f"tracking.uri={uri}",
        f"tracking.artifact_location={(tmp_path / 'artifacts').as_uri()}",
    ]
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("train", overrides=overrides)
    run_task(cfg, context={})
    runs, metrics = load_runs(uri, experiments="skill_sim")
    assert len(runs) == 1 and runs["status"].iloc[0] == "FINISHED"
    keys = set(metrics["key"])
    assert (
        "mse_median/aldmp/sim_skill/all" in keys and "via_distance_median/dmp/sim_skill/all" in keys
    )
    figures = list((tmp_path / "artifacts").rglob("fig4_mse_sim_skill_all.png"))
    assert len(figures) == 1


def test_format_table_lists_datasets_and_subsets():
    from aldmp_torch.skills.experiment import format_table

    metrics = {
        result_key("n_internal", "data", "roag", "p01"): 38.0,
        result_key("mse_median", "aldmp", "roag", "p01"): 0.1,
        result_key("mse_median", "dmp", "roag", "p01"): 0.2,
        result_key("mse_median", "aldmp", "kuka", "all"): 0.003,
        "time/load/roag": 1.0,
    }
    text = format_table(metrics)
    lines = text.splitlines()
    assert len(lines) == 3 and "mse_median/aldmp" in lines[0]
    assert "roag/p01" in text and "38" in text and "kuka/all" in text
    assert format_table({}) == "(no results)"


def test_loading_shows_the_loaders_progress_bar(capsys):
    from aldmp_torch.skills.experiment import _load

    spec = {"loader": {"_target_": "aldmp_torch.datasets.simulated.make_skill_set", "n": 4}}
    assert len(_load("sim", spec, progress=True)) == 4
    assert "IK arm_4dof" in capsys.readouterr().err  # the simulated set's IK (tens of seconds)
    _load("sim", spec, progress=False)
    assert "IK" not in capsys.readouterr().err
