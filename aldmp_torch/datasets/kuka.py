"""ds-opt KUKA demonstrations (Figueroa and Billard): kinesthetic demos of a KUKA arm.

MATLAB files (MAT v5, read with ``scipy.io.loadmat``; v7.3/HDF5 files are detected and reported
with a hint, since reading them needs ``h5py``): ``data`` is a cell array with one ``2d x T``
array per demonstration (rows ``0..d-1`` positions in m, rows ``d..2d-1`` velocities; ``d = 3``
for the KUKA files), ``dt`` the sampling step in seconds. Some files (the C-shapes) have no
``dt``: then ``default_dt`` is used and ``metadata["dt_source"]`` says so.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from aldmp_torch.datasets._paths import resolve_data_path
from aldmp_torch.datasets._report import Candidate, build_set
from aldmp_torch.datasets.trajectory_set import TrajectorySet
from aldmp_torch.errors import ConfigError, DatasetNotFoundError, TrajectoryProblem, check_on_error

__all__ = ["load_kuka", "read_mat", "DEFAULT_FILE", "FOLDER"]

FOLDER = "ds-opt-kuka"
SOURCE = (
    "the ds-opt repository of N. Figueroa (github.com/nbfigueroa/ds-opt, folder datasets/, GPL-3.0)"
)
DEFAULT_FILE = "3D-cube-pick.mat"
_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"


def read_mat(path: Path) -> dict:
    """Variables of a MAT file (v4-v7.2) as a dict, with a clear error for v7.3 (HDF5) files.

    Raises
    ------
    ValueError, OSError, NotImplementedError
        From scipy for unreadable files; v7.3 files raise NotImplementedError with a hint.
    """
    import scipy.io

    with open(path, "rb") as fh:
        head = fh.read(512 + 8)
    if head[512 : 512 + 8] == _HDF5_MAGIC or head[:8] == _HDF5_MAGIC:
        raise NotImplementedError(
            "MAT v7.3 (HDF5) file; re-save it in MATLAB with save(..., '-v7') or read it with h5py"
        )
    return scipy.io.loadmat(path, squeeze_me=False, struct_as_record=True)


def load_kuka(
    path: str | os.PathLike | None = None,
    *,
    files: str | Sequence[str] = (DEFAULT_FILE,),
    dt: float | None = None,
    default_dt: float = 0.01,
    min_samples: int = 2,
    on_error: str = "raise",
) -> TrajectorySet:
    """Load ds-opt demonstrations; one trajectory per demonstration.

    Parameters
    ----------
    path : path-like, optional
        Folder with the ``.mat`` files (or one file); ``None`` looks for ``ds-opt-kuka`` under
        ``$ALDMP_DATA_DIR`` or ``<repo root>/../shared/data``.
    files : str or sequence of str
        File names to read (default ``3D-cube-pick.mat``: 14 demos, one start, goals spread over
        about 9 x 5 cm); ``"all"`` reads every ``.mat`` file of the folder.
    dt : float, optional
        Sampling step in s; ``None`` uses each file's ``dt`` (or ``default_dt`` if it has none).
    on_error : {"raise", "skip"}

    Returns
    -------
    TrajectorySet
        Ids ``"3D-cube-pick/00"``; labels the file (task) name without suffix; queries the goal
        (the demonstration's end point, metres); coordinates ``x, y, z`` (m).
        ``metadata["dt"]`` maps file names to the step used.
    """
    check_on_error(on_error)
    if dt is not None and not float(dt) > 0:
        raise ConfigError(f"dt must be positive, got {dt}")
    root = resolve_data_path(path, FOLDER, dataset="ds-opt KUKA demonstrations", source=SOURCE)
    if root.is_file():
        paths = [root]
    elif isinstance(files, str) and files == "all":
        paths = sorted(root.glob("*.mat"))
    else:
        names = [files] if isinstance(files, str) else list(files)
        paths = [root / n for n in names]
        absent = [p.name for p in paths if not p.exists()]
        if absent:
            available = sorted(p.name for p in root.glob("*.mat"))
            raise DatasetNotFoundError(
                f"ds-opt KUKA: {absent} not in {root}; available: {available}. "
                f"Get them from {SOURCE}."
            )
    if not paths:
        raise DatasetNotFoundError(f"ds-opt KUKA: no .mat files in {root}. Get them from {SOURCE}.")
    file_problems: list[TrajectoryProblem] = []
    candidates: list[Candidate] = []
    steps: dict[str, float] = {}
    dt_source: dict[str, str] = {}
    dim: int | None = None
    for f in paths:
        task = f.stem
        try:
            mat = read_mat(f)
        except (NotImplementedError, ValueError, OSError, TypeError) as exc:
            file_problems.append(
                TrajectoryProblem(None, f"cannot read MAT file: {exc}", source=str(f))
            )
            continue
        if "data" not in mat:
            keys = sorted(k for k in mat if not k.startswith("__"))
            file_problems.append(
                TrajectoryProblem(None, f"no variable 'data' (variables: {keys})", source=str(f))
            )
            continue
        if dt is not None:
            step, how = float(dt), "argument"
        elif "dt" in mat:
            step, how = float(np.asarray(mat["dt"]).ravel()[0]), "file"
        else:
            step, how = float(default_dt), "default"
        demos = np.asarray(mat["data"], dtype=object).ravel()
        for k, demo in enumerate(demos):
            tid = f"{task}/{k:02d}"
            arr = np.asarray(demo, dtype=np.float64)
            if arr.ndim != 2 or arr.shape[0] % 2 or arr.shape[0] == 0:
                file_problems.append(
                    TrajectoryProblem(
                        k,
                        f"demonstration has shape {arr.shape}; expected (2d, T): d position rows "
                        "then d velocity rows",
                        trajectory_id=tid,
                        source=str(f),
                    )
                )
                continue
            d = arr.shape[0] // 2
            if dim is None:
                dim = d
            if d != dim:
                file_problems.append(
                    TrajectoryProblem(
                        k,
                        f"{d}-D positions, but the first file read has {dim}-D; "
                        "load them separately",
                        trajectory_id=tid,
                        source=str(f),
                    )
                )
                continue
            positions = np.ascontiguousarray(arr[:d].T)
            candidates.append(
                Candidate(
                    trajectory_id=tid,
                    positions=positions,
                    timestamps=np.arange(positions.shape[0], dtype=np.float64) * step,
                    label=task,
                    query=positions[-1].copy(),
                    source=str(f),
                )
            )
        steps[f.name] = step
        dt_source[f.name] = how
    dim = dim or 3
    coord_names = ["x", "y", "z"] if dim == 3 else [f"x{j}" for j in range(dim)]
    return build_set(
        "kuka",
        candidates,
        file_problems,
        on_error,
        coord_names=coord_names,
        metadata={
            "source": str(root),
            "files": [p.name for p in paths],
            "units": "m",
            "dt": steps,
            "dt_source": dt_source,
            "query_names": [f"goal_{c}" for c in coord_names],
        },
        min_samples=min_samples,
        has_labels=True,
        has_groups=False,
        has_queries=True,
    )
