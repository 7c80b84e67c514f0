"""Which files a loader reads: one file, the matching files of a folder, or a list."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from aldmp_torch.errors import DatasetNotFoundError

__all__ = ["list_files", "suffix"]

PathLike = str | os.PathLike


def list_files(
    path: PathLike | Sequence[PathLike], suffixes: Sequence[str], what: str, recursive: bool = False
) -> list[Path]:
    """Files to read: one file, the matching files of a directory (sorted), or a list."""
    if isinstance(path, str | os.PathLike):
        p = Path(path).expanduser()
        if not p.exists():
            raise DatasetNotFoundError(
                f"{what}: {p} does not exist; pass an existing file or folder"
            )
        if p.is_dir():
            pattern = p.rglob("*") if recursive else p.iterdir()
            files = sorted(
                f for f in pattern if f.is_file() and suffix(f) in {s.lower() for s in suffixes}
            )
            if not files:
                raise DatasetNotFoundError(
                    f"{what}: no {'/'.join(suffixes)} files in folder {p}"
                    + (" (searched subfolders too)" if recursive else "")
                )
            return files
        return [p]
    files = [Path(f).expanduser() for f in path]
    missing = [str(f) for f in files if not f.exists()]
    if missing:
        raise DatasetNotFoundError(f"{what}: files do not exist: {missing}")
    if not files:
        raise DatasetNotFoundError(f"{what}: empty list of files")
    return files


def suffix(f: Path) -> str:
    suffixes = [s.lower() for s in f.suffixes]
    if len(suffixes) >= 2 and suffixes[-1] in (".gz", ".bz2", ".zip", ".xz"):
        return suffixes[-2]
    return f.suffix.lower()
