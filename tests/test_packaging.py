"""The built wheel works outside any checkout: configs and example data ship in the package."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from aldmp_torch._resources import CHECKOUT_DIR, package_resource

ROOT = Path(__file__).resolve().parents[1]
#: What a wheel is built from (the build step copies configs/ and data/ into the package).
SOURCES = ("aldmp_torch", "configs", "data", "pyproject.toml", "setup.py", "README.md")


def test_checkout_resources_are_the_top_level_folders():
    assert package_resource("configs") == CHECKOUT_DIR / "configs" == ROOT / "configs"
    assert package_resource("data/example_trajectories.csv").is_file()


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A wheel built from a copy of the sources, installed (no deps) into a fresh venv that
    sees the running interpreter's site-packages for the third-party packages."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=ignore)
        else:
            shutil.copy2(path, src / name)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "-w", str(tmp / "dist"), str(src)], check=True)
    (wheel,) = (tmp / "dist").glob("aldmp_torch-*.whl")
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", str(wheel)], check=True)
    purelib = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    # the project's dependencies come from this interpreter (appended after the venv's own)
    (Path(purelib) / "zz_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "ALDMP_CONFIG_DIR")}
    env.pop("MLFLOW_TRACKING_URI", None)
    return {"wheel": wheel, "venv": venv, "python": python, "env": env, "tmp": tmp}


@pytest.mark.slow
def test_wheel_holds_configs_and_example_data(installed):
    names = set(zipfile.ZipFile(installed["wheel"]).namelist())
    configs = {p.relative_to(ROOT).as_posix() for p in (ROOT / "configs").rglob("*.yaml")}
    assert {f"aldmp_torch/{c}" for c in configs} <= names
    assert "aldmp_torch/data/example_trajectories.csv" in names
    assert any(n.endswith(".urdf") for n in names)


@pytest.mark.slow
def test_installed_aldmp_run_works_in_an_empty_folder(installed):
    work = installed["tmp"] / "empty"
    work.mkdir()
    where = subprocess.run(
        [str(installed["python"]), "-c", "import aldmp_torch.cli as c; print(c.CONFIG_DIR)"],
        cwd=work,
        env=installed["env"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    assert Path(where).is_relative_to(installed["venv"]), where
    run = subprocess.run(
        [
            str(installed["venv"] / "bin" / "aldmp-run"),
            "dataset=csv",  # the example data shipped in the wheel
            "features=[aldmp]",
            "progress=false",
        ],
        cwd=work,
        env=installed["env"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert "aldmp linear_svm" in run.stdout
    assert (work / "mlflow.db").is_file()  # the default tracking store, in the folder run from
    bad = subprocess.run(
        [str(installed["venv"] / "bin" / "aldmp-run"), "dataset=nope"],
        cwd=work,
        env=installed["env"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and bad.stderr.strip().startswith("error: unknown dataset 'nope'")
    features = subprocess.run(
        [str(installed["venv"] / "bin" / "aldmp-features"), "missing.parquet", "out.parquet"],
        cwd=work,
        env=installed["env"],
        capture_output=True,
        text=True,
    )
    assert features.returncode == 2 and "does not exist" in features.stderr
