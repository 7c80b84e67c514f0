"""Per-trajectory values (labels, groups) and the array conversions of the container."""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from aldmp_torch.errors import DataError

__all__ = ["normalize_values", "as_float_array", "value_kind", "kind_dtype", "group_rows"]


def _detached(x: Any) -> Any:
    """A torch tensor as a numpy array, anything else unchanged. torch is not imported here: a
    tensor exists only once torch is (the streaming reader and planning run without it)."""
    torch = sys.modules.get("torch")
    if torch is not None and isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return x


def normalize_values(values: Any, n: int, what: str) -> np.ndarray | None:
    """Labels or groups as an array of one kind: int64, float64, bool or str."""
    if values is None:
        return None
    values = _detached(values)
    if isinstance(values, str) or not hasattr(values, "__len__"):
        raise DataError(f"{what} must be a sequence of length {n}, got {type(values).__name__}")
    if isinstance(values, np.ndarray):
        arr = values
    else:  # inspect python sequences item by item: np.asarray([1, "b"]) would give strings
        arr = np.empty(len(values), dtype=object)
        arr[:] = list(values)
    if arr.dtype == object:
        items = list(arr.ravel())
        if all(isinstance(v, str) for v in items):
            arr = np.asarray(items, dtype=str) if items else np.asarray([], dtype=str)
        elif all(isinstance(v, bool | np.bool_) for v in items):
            arr = np.asarray(items, dtype=bool)
        elif all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in items):
            arr = np.asarray(items, dtype=np.int64)
        elif all(isinstance(v, int | float | np.integer | np.floating) for v in items):
            arr = np.asarray(items, dtype=np.float64)
        else:
            kinds = sorted({type(v).__name__ for v in items})
            raise DataError(
                f"{what} mix types {kinds}; use one type (all ints, all floats or all strings)"
            )
    if arr.ndim != 1 or arr.shape[0] != n:
        raise DataError(f"{what} must have shape ({n},), got {arr.shape}")
    kind = arr.dtype.kind
    if kind in "iu":
        return arr.astype(np.int64, copy=False)
    if kind == "f":
        return arr.astype(np.float64, copy=False)
    if kind == "b":
        return arr
    if kind in "US":
        return arr.astype(str, copy=False)
    raise DataError(f"{what} of dtype {arr.dtype} are not supported (use ints, floats or strings)")


def as_float_array(x: Any, what: str = "values") -> np.ndarray:
    """``x`` as a floating numpy array (float32 stays float32; ints become float64)."""
    arr = np.asarray(_detached(x))
    if arr.dtype.kind == "c":
        raise DataError(
            f"{what} are complex ({arr.dtype}); trajectories must be real-valued (take np.real "
            "if the imaginary part is zero)"
        )
    if arr.dtype.kind not in "f":
        try:
            arr = arr.astype(np.float64)
        except (TypeError, ValueError) as exc:
            raise DataError(f"{what} must be numeric, got dtype {arr.dtype} ({exc})") from exc
    return arr


def value_kind(arr: np.ndarray | None) -> str | None:
    if arr is None:
        return None
    return {"i": "int", "f": "float", "b": "bool", "U": "str"}[arr.dtype.kind]


def kind_dtype(kind: str) -> Any:
    return {"int": np.int64, "float": np.float64, "bool": bool, "str": str}[kind]


def group_rows(ids: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Rows of each id, ids in order of first appearance, rows in file order.

    Returns
    -------
    unique_ids : array, shape (n,)
    rows : list of n int arrays
    """
    uniq, first, inverse = np.unique(ids, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    sample_group = rank[inverse.ravel()]
    sorted_rows = np.argsort(sample_group, kind="stable")
    counts = np.bincount(sample_group, minlength=order.size)
    splits = np.split(sorted_rows, np.cumsum(counts)[:-1]) if order.size else []
    return uniq[order], splits
