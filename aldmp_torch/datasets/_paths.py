"""Where the loaders look for data sets when no path is given.

Search order for ``path=None`` and data set folder ``<folder>``:

1. ``$ALDMP_DATA_DIR/<folder>`` when the environment variable ``ALDMP_DATA_DIR`` is set (then
   only there: an explicit choice is never overridden);
2. ``<repo root>/../shared/data/<folder>``, where the repo root is the directory that holds the
   ``aldmp_torch`` package;
3. ``<cwd>/../shared/data/<folder>``.
"""

from __future__ import annotations

import os
from pathlib import Path

from aldmp_torch._resources import package_resource
from aldmp_torch.errors import DatasetNotFoundError

__all__ = ["ENV_VAR", "repo_root", "package_resource", "default_data_roots", "resolve_data_path"]

#: Environment variable naming the directory that holds the data set folders.
ENV_VAR = "ALDMP_DATA_DIR"


def repo_root() -> Path:
    """The checkout directory: two levels above this package directory."""
    return Path(__file__).resolve().parents[2]


def default_data_roots() -> list[Path]:
    """Directories searched for data set folders, in order (see module docstring)."""
    env = os.environ.get(ENV_VAR)
    if env:
        return [Path(env).expanduser()]
    roots = [repo_root().parent / "shared" / "data", Path.cwd().parent / "shared" / "data"]
    unique: list[Path] = []
    for r in roots:
        if r not in unique:
            unique.append(r)
    return unique


def resolve_data_path(
    path: str | os.PathLike | None,
    folder: str,
    *,
    dataset: str,
    source: str,
) -> Path:
    """The path a loader reads, or a :class:`DatasetNotFoundError` that says what to do.

    Parameters
    ----------
    path : path-like or None
        User-given file or directory; ``None`` searches the default roots for ``folder``.
    folder : str
        Name of the data set folder under a data root (e.g. ``"msr-action3d"``).
    dataset : str
        Human-readable name of the data set, for the message.
    source : str
        Where to get the data (public source), for the message.

    Returns
    -------
    path : Path
        An existing file or directory.
    """
    if path is not None:
        p = Path(path).expanduser()
        if p.exists():
            return p
        raise DatasetNotFoundError(
            f"{dataset} not found at {p} (the path you gave does not exist). Get it from "
            f"{source} and pass its location as path=... (aldmp-run: dataset.loader.path=...)"
        )
    tried = []
    for root in default_data_roots():
        candidate = root / folder
        tried.append(str(candidate))
        if candidate.exists():
            return candidate
    how = (
        f"${ENV_VAR} is set, so only there"
        if os.environ.get(ENV_VAR)
        else f"set ${ENV_VAR} to the directory that holds {folder}/ to look elsewhere"
    )
    raise DatasetNotFoundError(
        f"{dataset} not found; looked in: {', '.join(tried)} ({how}). Get it from {source}, "
        f"put it in a folder named {folder!r}, or pass path=... to the loader "
        "(aldmp-run: dataset.loader.path=...)."
    )
