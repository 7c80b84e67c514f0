"""Motion data: the :class:`TrajectorySet` container, loaders and simulated sets.

Every loader has the signature ``load_<name>(path=None, *, on_error="raise", ...) ->
TrajectorySet``. ``path=None`` looks for the data set folder under ``$ALDMP_DATA_DIR`` or
``<repo root>/../shared/data`` (see :mod:`aldmp_torch.datasets._paths`); a missing data set raises
:class:`~aldmp_torch.errors.DatasetNotFoundError` saying where it was looked for and where to get
it. Bad input is described by :class:`~aldmp_torch.errors.TrajectoryProblem` records (file,
trajectory id, row, sample): ``on_error="raise"`` raises a :class:`~aldmp_torch.errors.DataError`
listing them all, ``"skip"`` loads the good trajectories, warns once and lists the skipped ones in
``ts.metadata["skipped"]``.

Loader modules (and the simulated data sets and time warps) are imported on first use, and so
is :class:`TrajectorySet` (torch): the streaming reader and planning need neither.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from aldmp_torch.datasets._paths import ENV_VAR, resolve_data_path
from aldmp_torch.datasets._report import SkippedTrajectoriesWarning
from aldmp_torch.datasets._samples import find_sample_problems

if TYPE_CHECKING:
    from aldmp_torch.datasets.trajectory_set import TrajectorySet, concat

__all__ = [
    "TrajectorySet",
    "concat",
    "find_sample_problems",
    "SkippedTrajectoriesWarning",
    "ENV_VAR",
    "resolve_data_path",
    "TrajectoryDataset",
    "collate_trajectories",
    "load_dataset",
    "register_dataset",
    "available_datasets",
    "load_long",
    "load_csv",
    "load_parquet",
    "load_c3d",
    "load_msr_action3d",
    "load_roag",
    "load_kuka",
    "load_panda",
    "load_lasa",
    "simulated",
    "warps",
]

# public name -> "module:attribute" (module relative to this package), imported on first use
_LAZY: dict[str, str] = {
    # torch: imported on first use, so that the streaming reader (a Ray driver) needs none
    "TrajectorySet": "trajectory_set:TrajectorySet",
    "concat": "trajectory_set:concat",
    "load_long": "long_format:load_long",
    "load_csv": "long_format:load_csv",
    "load_parquet": "long_format:load_parquet",
    "load_c3d": "generic:load_c3d",
    "load_msr_action3d": "msr_action3d:load_msr_action3d",
    "load_roag": "roag:load_roag",
    "load_kuka": "kuka:load_kuka",
    "load_panda": "panda:load_panda",
    "load_lasa": "lasa:load_lasa",
    "TrajectoryDataset": "torch_data:TrajectoryDataset",
    "collate_trajectories": "torch_data:collate_trajectories",
    "simulated": "simulated:",
    "warps": "warps:",
}

# data set name -> loader ("module:function" or a callable), for load_dataset
_REGISTRY: dict[str, str | Callable[..., TrajectorySet]] = {
    "csv": "long_format:load_long",
    "parquet": "long_format:load_long",
    "long": "long_format:load_long",
    "c3d": "generic:load_c3d",
    "msr_action3d": "msr_action3d:load_msr_action3d",
    "roag": "roag:load_roag",
    "kuka": "kuka:load_kuka",
    "panda": "panda:load_panda",
    "lasa": "lasa:load_lasa",
    # written in aldmp_torch/datasets/simulated.py (Sec. 6.1 and Sec. 5.1 of the paper)
    "simulated_recognition": "aldmp_torch.datasets.simulated:make_recognition_set",
    "simulated_skill": "aldmp_torch.datasets.simulated:make_skill_set",
}


def _resolve(spec: str) -> Any:
    module_name, _, attr = spec.partition(":")
    module = importlib.import_module(f"{__name__}.{module_name}")
    return getattr(module, attr) if attr else module


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = _resolve(_LAZY[name])
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


def register_dataset(name: str, loader: str | Callable[..., TrajectorySet]) -> None:
    """Make ``load_dataset(name, ...)`` call ``loader`` (a callable or ``"module:function"``
    with the module relative to ``aldmp_torch.datasets`` or absolute, e.g.
    ``"aldmp_torch.datasets.simulated:make_recognition_set"``)."""
    _REGISTRY[str(name)] = loader


def available_datasets() -> list[str]:
    """Names accepted by :func:`load_dataset`."""
    return sorted(_REGISTRY)


def load_dataset(name: str, **kwargs: Any) -> TrajectorySet:
    """Load a data set by name: ``load_dataset("msr_action3d", joints=[12])``.

    ``kwargs`` go to the loader. See :func:`available_datasets` for the names and
    :func:`register_dataset` to add one.
    """
    from aldmp_torch.errors import ConfigError

    if name not in _REGISTRY:
        raise ConfigError(
            f"unknown data set {name!r}; available: {available_datasets()} "
            "(register_dataset adds one)"
        )
    loader = _REGISTRY[name]
    if isinstance(loader, str):
        module_name, _, attr = loader.partition(":")
        if "." in module_name:
            loader = getattr(importlib.import_module(module_name), attr)
        else:
            loader = _resolve(loader)
    return loader(**kwargs)
