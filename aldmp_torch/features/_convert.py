"""Turn the inputs users have (lists of arrays, 3-D arrays, TrajectorySets) into padded tensors."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from ..errors import ShapeError

__all__ = ["to_padded_batch", "n_trajectories"]


def _is_trajectory_set(x) -> bool:
    return hasattr(x, "to_padded") and hasattr(x, "positions")


def n_trajectories(X) -> int:
    """Number of trajectories in any accepted input."""
    if _is_trajectory_set(X):
        return len(X)
    if isinstance(X, np.ndarray | Tensor):
        return int(X.shape[0])
    return len(X)


def _real_array(x, what: str) -> np.ndarray:
    """``x`` as a real numeric numpy array; complex, text or object values are refused."""
    if isinstance(x, Tensor):
        if x.is_complex():
            raise ShapeError(f"Complex data not supported: {what} is complex; pass real values")
        return x.detach().cpu().numpy()
    arr = np.asarray(x)
    if arr.dtype.kind == "c":
        raise ShapeError(
            f"Complex data not supported: {what} has dtype {arr.dtype}; pass real values "
            "(e.g. np.real(x) if the imaginary part is zero)"
        )
    if arr.dtype.kind == "O":
        try:
            arr = arr.astype(np.float64)
        except (TypeError, ValueError) as exc:
            raise TypeError(
                f"argument must be a string or a number: {what} must be numeric ({exc})"
            ) from exc
    if arr.dtype.kind not in "fiub":
        raise TypeError(f"{what} must be numeric, got dtype {arr.dtype}")
    return arr


def to_padded_batch(
    X, *, dtype: torch.dtype = torch.float32, device: str | torch.device | None = None
) -> tuple[Tensor, Tensor | None, Tensor | None]:
    """Padded ``positions (B, K, d)``, ``timestamps (B, K)`` or None, ``lengths (B,)`` or None.

    Parameters
    ----------
    X : TrajectorySet, array-like (n, T, d), or sequence of (T_i, d) arrays/tensors
        A TrajectorySet brings its own timestamps; the other inputs are taken as uniformly
        sampled (the fits then use their ``dt``). A 3-D array is used without any Python loop over
        trajectories.
    dtype, device
        Of the returned tensors.
    """
    if _is_trajectory_set(X):
        pos, t, lengths = X.to_padded(dtype=dtype, device=device)
        return pos, t, lengths
    if hasattr(X, "toarray") or type(X).__module__.startswith("scipy.sparse"):
        raise ShapeError("sparse input is not supported: pass dense trajectories")
    if isinstance(X, Tensor | np.ndarray):
        if (
            X.dtype == np.complex64
            or X.dtype == np.complex128
            or (isinstance(X, Tensor) and X.is_complex())
        ):
            raise ShapeError("Complex data not supported: trajectories must be real-valued")
        if isinstance(X, np.ndarray) and X.dtype.kind == "O":
            X = _real_array(X, "X")
        if isinstance(X, np.ndarray) and not X.flags.writeable:
            X = X.copy()  # torch cannot wrap read-only memory (e.g. memory-mapped files)
        arr = torch.as_tensor(X, device=device)
        if arr.dim() != 3:
            raise ShapeError(
                f"expected an array of shape (n_trajectories, n_samples, n_dims), got "
                f"{tuple(arr.shape)}; pass a list of (T_i, d) arrays for ragged data"
            )
        return arr.to(dtype), None, None
    if not isinstance(X, Sequence) or isinstance(X, str | bytes):
        raise ShapeError(
            "X must be a TrajectorySet, an (n, T, d) array or a list of (T_i, d) arrays, "
            f"got {type(X).__name__}"
        )
    items = [_real_array(x, f"trajectory {i}") for i, x in enumerate(X)]
    if not items:
        raise ShapeError("X contains no trajectories")
    dims = set()
    for i, a in enumerate(items):
        if a.ndim == 1:
            items[i] = a = a[:, None]
        if a.ndim != 2:
            raise ShapeError(f"trajectory {i} must have shape (T, d), got {a.shape}")
        dims.add(a.shape[1])
    if len(dims) != 1:
        raise ShapeError(f"all trajectories must have the same number of dimensions, got {dims}")
    lengths = np.array([len(a) for a in items])
    k, d = int(lengths.max()), dims.pop()
    np_dtype = np.float64 if dtype == torch.float64 else np.float32
    out = np.empty((len(items), k, d), dtype=np_dtype)
    for i, a in enumerate(items):
        n = len(a)
        out[i, :n] = a
        out[i, n:] = a[-1] if n else 0.0
    lengths_t = torch.as_tensor(lengths, device=device)
    if bool((lengths == k).all()):
        lengths_t = None
    return torch.as_tensor(out, device=device), None, lengths_t
