"""Files the project ships beside its code (no heavy imports: the CLI reads this at start-up)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["PACKAGE_DIR", "CHECKOUT_DIR", "package_resource"]

#: The installed ``aldmp_torch`` package folder.
PACKAGE_DIR = Path(__file__).resolve().parent
#: The folder above it: the checkout's root when run from a source tree.
CHECKOUT_DIR = PACKAGE_DIR.parent


def package_resource(relative: str | os.PathLike) -> Path:
    """A file or folder the project ships: ``configs``, ``data/example_trajectories.csv``.

    An installed wheel holds them inside the package (``aldmp_torch/configs``,
    ``aldmp_torch/data/...``, copied there by the build step in ``setup.py``); a checkout has
    them at its top level. The packaged copy is used when it exists, else the checkout's.
    """
    packaged = PACKAGE_DIR / relative
    return packaged if packaged.exists() else CHECKOUT_DIR / relative
