"""Tests of the comparison reports: DataFrame layer, figures, and the command on a temporary store."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest

from aldmp_torch import cli
from aldmp_torch.errors import ConfigError, DataError
from aldmp_torch.recognition.experiment import result_key
from aldmp_torch.reporting import compare as rc


def _fake_metrics() -> tuple[pd.DataFrame, pd.DataFrame]:
    """Runs and long metrics as tracking.load_runs returns them (two runs, two data sets)."""
    runs = pd.DataFrame(
        {
            "run_id": ["r1", "r2"],
            "run_name": ["a", "b"],
            "experiment": ["e", "e"],
            "status": ["FINISHED", "FINISHED"],
            "start_time": pd.to_datetime([0, 1], unit="s"),
            "parent_run_id": ["", ""],
            "sweep_id": ["s", "s"],
            "role": ["job", "job"],
            "params.dataset.name": ["sim", "msr"],
        }
    )
    rows = []
    rng = np.random.default_rng(0)
    for run_id, feature, clf, ratio, seed, testset in itertools.product(
        ["r1", "r2"],
        ["aldmp", "dmp"],
        ["linear_svm", "rbf_svm"],
        [0.1, 0.3],
        [0, 1, 2],
        ["original", "warped", "warped0.5", "warped1"],
    ):
        base = 0.9 if feature == "aldmp" else 0.7
        drop = 0.0 if feature == "aldmp" or testset == "original" else 0.3
        value = base - drop + 0.05 * ratio + 0.01 * rng.standard_normal()
        split = f"r{ratio:g}"
        rows.append((run_id, result_key("accuracy", feature, clf, split, seed, testset), value))
        rows.append((run_id, result_key("time_fit", feature, clf, split, seed), 0.01))
    rows.append(("r1", "accuracy/aldmp/linear_svm/r0.1/mean", 0.123))  # aggregates are ignored
    rows.append(("r1", "time/features_per_trajectory/aldmp", 0.002))
    metrics = pd.DataFrame(rows, columns=["run_id", "key", "value"])
    metrics["step"] = 0
    return runs, metrics


def test_results_from_metrics_parses_per_seed_values():
    runs, metrics = _fake_metrics()
    results = rc.results_from_metrics(runs, metrics)
    assert list(results.columns) == rc.RESULT_COLUMNS
    acc = results[results["metric"] == "accuracy"]
    assert len(acc) == 2 * 2 * 2 * 2 * 3 * 4
    assert set(acc["dataset"]) == {"sim", "msr"}
    assert 0.123 not in set(acc["value"])
    assert set(acc["strength"].dropna()) == {0.0, 0.5, 1.0}
    times = rc.feature_times_from_metrics(runs, metrics)
    assert times["seconds"].tolist() == [0.002] and times["feature"].tolist() == ["aldmp"]


def test_summary_mean_std_over_seeds():
    runs, metrics = _fake_metrics()
    summary = rc.summarize_results(rc.results_from_metrics(runs, metrics))
    row = summary[
        (summary.dataset == "sim")
        & (summary.feature == "dmp")
        & (summary.classifier == "rbf_svm")
        & (summary.split == "r0.3")
        & (summary.testset == "warped")
    ].iloc[0]
    assert row["n"] == 3
    assert row["mean"] == pytest.approx(0.7 - 0.3 + 0.015, abs=0.03)
    assert 0 <= row["std"] < 0.05
    assert list(dict.fromkeys(summary["feature"])) == ["aldmp", "dmp"]  # first-seen order kept
    table = rc.markdown_table(summary, "sim")
    assert table.splitlines()[0] == "| feature | classifier | test set | r0.1 | r0.3 |"
    assert "(n=3)" in table and "| dmp | rbf_svm | warped |" in table


def test_figures():
    runs, metrics = _fake_metrics()
    summary = rc.summarize_results(rc.results_from_metrics(runs, metrics))
    fig9 = rc.plot_original_vs_warped(summary, "sim", "r0.1")
    # 4 groups (feature x classifier) x 2 test sets (strength sweeps are not in Fig. 9)
    assert len(fig9.axes[0].patches) == 8
    fig10 = rc.plot_accuracy_vs_ratio(summary, "sim")
    lines = fig10.axes[0].get_lines()
    assert len(lines) == 4
    # every series differs in more than colour, and the legend is outside the axes
    looks = {(ln.get_color(), ln.get_marker(), ln.get_linestyle()) for ln in lines}
    assert len(looks) == 4 and len({(m, s) for _, m, s in looks}) == 2
    fig10.canvas.draw()
    legend = fig10.axes[0].get_legend().get_window_extent()
    assert legend.x0 >= fig10.axes[0].get_window_extent().x1
    sweep = rc.plot_accuracy_vs_strength(summary, "msr", "r0.3")
    line = sweep.axes[0].get_lines()[0]
    assert list(line.get_xdata()) == [0.0, 0.5, 1.0]
    with pytest.raises(DataError):
        rc.plot_accuracy_vs_ratio(summary, "nope")


def test_series_styles_tell_eight_series_apart_without_colour():
    pairs = [(f, c) for f in ("aldmp", "dmp", "bspline") for c in ("linear_svm", "rbf_svm")]
    pairs += [("raw", "dtw_1nn"), ("raw", "minirocket")]
    styles = rc.series_styles(pairs)
    assert len({(s["marker"], s["linestyle"], s["color"]) for s in styles.values()}) == 8
    assert styles["aldmp", "linear_svm"]["color"] == styles["aldmp", "rbf_svm"]["color"]
    assert styles["raw", "dtw_1nn"]["marker"] != styles["raw", "minirocket"]["marker"]


def test_write_report(tmp_path):
    runs, metrics = _fake_metrics()
    results = rc.results_from_metrics(runs, metrics)
    path = rc.write_report(results, tmp_path / "rep", title="T", runs=runs)
    text = path.read_text()
    assert text.startswith("# T")
    assert "## sim" in text and "## msr" in text
    for png in ("fig9_sim_r0.1.png", "fig10_sim_original.png", "warp_sweep_msr_r0.3.png"):
        assert (tmp_path / "rep" / png).stat().st_size > 1000
        assert f"]({png})" in text
    assert (tmp_path / "rep" / "summary.csv").is_file()
    with pytest.raises(DataError, match="no 'macro_f1' results"):
        rc.write_report(results, tmp_path / "x", metric="macro_f1")


def test_compare_command_on_a_temporary_store(tmp_path, capsys, monkeypatch, new_store):
    """A real tiny experiment into a temporary SQLite store, then `aldmp-compare` over it."""
    store = new_store(tmp_path)
    cfg = {
        "task": "recognition",
        "name": "cmp_test",
        "progress": False,
        "print_table": False,
        "tracking": {"enabled": True, "uri": store},
        "dataset": {
            "name": "tiny",
            "loader": {
                "_target_": "aldmp_torch.datasets.simulated.make_recognition_set",
                "n_per_class": 6,
                "n_classes": 3,
                "rate": 50.0,
            },
        },
        "features": {
            "aldmp": {"_target_": "aldmp_torch.features.ALDMPFeatures", "n_basis": 8},
            "bspline": {"_target_": "aldmp_torch.features.BSplineFeatures", "n_basis": 8},
        },
        "classifier": {"linear_svm": {"kind": "linear_svm", "params": {}}},
        "split": {"ratios": [0.3, 0.5], "seeds": [0, 1]},
        "warp": {
            "tests": {
                "warped": {"_target_": "aldmp_torch.datasets.warps.warp_set", "warp": "paper"}
            }
        },
    }
    cli.run_task(cfg, context={})
    monkeypatch.chdir(tmp_path)
    cli.compare_main(["experiments=cmp_test", f"tracking.uri={store}", "name=my report"])
    captured = capsys.readouterr()
    assert "report written to" in captured.out
    assert "reading runs" in captured.err and "report section 1 of 1" in captured.err
    # the user's reports go to the ignored outputs/ folder, never over the committed reports/
    assert not (tmp_path / "reports").exists()
    report = tmp_path / "outputs" / "reports" / "my_report" / "report.md"
    text = report.read_text()
    assert "| aldmp | linear_svm | original |" in text
    assert "| bspline | linear_svm | warped |" in text
    assert "(n=2)" in text
    assert (report.parent / "fig9_tiny_r0.3.png").is_file()
    assert (report.parent / "fig10_tiny_original.png").is_file()

    with pytest.raises(ConfigError, match="known experiments: .*cmp_test"):
        rc.compare(store, experiments="nope", output_dir=tmp_path)
    with pytest.raises(DataError, match="no recognition or skill-learning results"):
        rc.compare(store, experiments="cmp_test", sweep_id="no-such-sweep", output_dir=tmp_path)
    with pytest.raises(SystemExit) as exc:
        cli.compare_main(["experiments=nope", f"tracking.uri={store}"])
    assert exc.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines[-1].startswith("error: no MLflow experiment named 'nope'")
    assert sum(line.startswith("error:") for line in lines) == 1
    cli.compare_main(["experiments=cmp_test", f"tracking.uri={store}", "quiet=true"])
    assert "reading runs" not in capsys.readouterr().err


def test_run_variants_pool_seeds_and_separate_other_differences():
    runs = pd.DataFrame(
        {
            "run_id": ["a", "b", "c"],
            "experiment": ["e"] * 3,
            "params.split.seeds": ["[0]", "[1]", "[2]"],
            "params.dataset.fingerprint": ["x", "x", "y"],
            "params.features.aldmp.n_basis": ["20", "20", "10"],
            "params.features.dmp.n_basis": ["20", None, None],  # absent is no difference
        }
    )
    assert rc.run_variants(runs) == {
        "a": "features.aldmp.n_basis=20",
        "b": "features.aldmp.n_basis=20",
        "c": "features.aldmp.n_basis=10",
    }
    assert set(rc.run_variants(runs.iloc[:2]).values()) == {""}
    # different data sets are told apart by name: their loader settings are no variant
    runs["params.dataset.name"] = ["msr", "msr", "lasa"]
    runs["params.dataset.loader._target_"] = ["load_msr", "load_msr", "load_lasa"]
    assert set(rc.run_variants(runs).values()) == {""}


def test_skill_runs_get_their_own_report(tmp_path):
    """Skill-learning metrics (<metric>/<primitive>/<dataset>/<subset>) are tabulated."""
    import pandas as pd

    from aldmp_torch.reporting.compare import (
        skill_results_from_metrics,
        skill_table,
        write_skill_report,
    )

    metrics = pd.DataFrame(
        [
            {"run_id": "r1", "key": "mse_median/aldmp/sim_skill/all", "value": 1e-5, "step": 0},
            {"run_id": "r1", "key": "mse_median/dmp/sim_skill/all", "value": 2e-3, "step": 0},
            {"run_id": "r1", "key": "mse_p90/aldmp/sim_skill/all", "value": 5e-5, "step": 0},
            {"run_id": "r1", "key": "mse_p90/dmp/sim_skill/all", "value": 6e-3, "step": 0},
            {"run_id": "r1", "key": "win_rate/aldmp/sim_skill/all", "value": 1.0, "step": 0},
            {"run_id": "r1", "key": "accuracy/aldmp/linear_svm/r0.2/s0", "value": 0.9, "step": 0},
        ]
    )
    res = skill_results_from_metrics(metrics)
    assert len(res) == 5 and set(res.primitive) == {"aldmp", "dmp"}
    table = skill_table(res, "sim_skill")
    assert "| all | mse_median | 1e-05 | 0.002 |" in table
    path = write_skill_report(res, tmp_path / "rep", title="t")
    text = path.read_text()
    assert "## sim_skill" in text and (tmp_path / "rep" / "mse_sim_skill.png").exists()


def test_warp_sweep_starts_from_the_resampled_test_set_when_there_is_one():
    # issue 12: the strength-0 point must go through the warps' interpolation too
    runs, metrics = _fake_metrics()
    summary = rc.summarize_results(rc.results_from_metrics(runs, metrics))
    original = summary[(summary["dataset"] == "msr") & (summary["testset"] == "original")]
    resampled = original.assign(testset="resampled", strength=np.nan, mean=0.123)
    with_ref = pd.concat([summary, resampled], ignore_index=True)
    line = rc.plot_accuracy_vs_strength(with_ref, "msr", "r0.3").axes[0].get_lines()[0]
    assert list(line.get_xdata()) == [0.0, 0.5, 1.0]
    assert line.get_ydata()[0] == pytest.approx(12.3)
