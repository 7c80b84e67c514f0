"""Build step that ships the top-level ``configs/`` and the example data inside the package.

Everything else is declared in ``pyproject.toml``. The configs stay at the top level of the
checkout (Hydra's layout, edited there); ``build_py`` copies them into the built package as
``aldmp_torch/configs/`` and ``data/example_trajectories.csv`` as
``aldmp_torch/data/example_trajectories.csv``, so that a wheel installed anywhere finds them
(:func:`aldmp_torch.datasets._paths.package_resource`). A checkout uses the top-level folders.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent

#: (source in the checkout, destination inside the built package).
SHIPPED = (
    ("configs", "aldmp_torch/configs"),
    ("data/example_trajectories.csv", "aldmp_torch/data/example_trajectories.csv"),
)


class BuildPyWithConfigs(build_py):
    """``build_py`` that also copies :data:`SHIPPED` into the build directory."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return  # an editable install reads the checkout's folders directly
        for source, dest in SHIPPED:
            src, dst = ROOT / source, Path(self.build_lib) / dest
            if src.is_dir():
                shutil.copytree(src, dst, dirs_exist_ok=True)
            else:
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, dst)


setup(cmdclass={"build_py": BuildPyWithConfigs})
