"""The one adapter from what users have to a padded trajectory batch.

Accepted: a :class:`~aldmp_torch.datasets.TrajectorySet`, a long-format pandas DataFrame (read by
:func:`aldmp_torch.datasets.long_format.frame_to_set`, one trajectory per id, nothing dropped), an
``(n, T, d)`` array or tensor (``(n, T)``: ``n`` one-dimensional trajectories; other array-likes
with ``__array__`` likewise), or a sequence of ``(T_i, d)`` arrays / tensors. Complex, text and
sparse input is refused here, once for every transformer.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from ..errors import ShapeError

__all__ = ["to_padded_batch", "n_trajectories", "as_trajectories"]


def _is_trajectory_set(x) -> bool:
    return hasattr(x, "to_padded") and hasattr(x, "positions")


def _is_frame(x) -> bool:
    return type(x).__name__ == "DataFrame" and hasattr(x, "columns") and hasattr(x, "iloc")


def as_trajectories(X):
    """A long-format DataFrame as a TrajectorySet (every id kept); other inputs unchanged."""
    if _is_frame(X):
        from aldmp_torch.datasets.long_format import frame_to_set

        return frame_to_set(X)
    return X


def n_trajectories(X) -> int:
    """Number of trajectories in any accepted input."""
    X = as_trajectories(X)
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
    X,
    *,
    dtype: torch.dtype = torch.float32,
    device: str | torch.device | None = None,
    time_dtype: torch.dtype | None = None,
) -> tuple[Tensor, Tensor | None, Tensor | None]:
    """Padded ``positions (B, K, d)``, ``timestamps (B, K)`` or None, ``lengths (B,)`` or None.

    Parameters
    ----------
    X : TrajectorySet, DataFrame (long format), array-like (n, T, d), or sequence of (T_i, d)
        A TrajectorySet (or a DataFrame with a ``t`` column) brings its own timestamps; a set
        without timestamps and the other inputs are taken as uniformly sampled (the fits then
        use their ``dt``, or the set's ``dt`` when it has one). A 3-D array is used without any Python loop over
        trajectories.
    dtype, device
        Of the returned tensors.
    time_dtype : torch.dtype, optional
        Of the timestamps (default ``dtype``).
    """
    X = as_trajectories(X)
    if _is_trajectory_set(X):
        pos, t, lengths = X.to_padded(dtype=dtype, device=device, time_dtype=time_dtype)
        return pos, t, lengths
    if hasattr(X, "toarray") or type(X).__module__.startswith("scipy.sparse"):
        raise ShapeError("sparse input is not supported: pass dense trajectories")
    if not isinstance(X, Tensor | np.ndarray | Sequence) and hasattr(X, "__array__"):
        X = np.asarray(X)  # array-likes (objects with __array__)
    if isinstance(X, Tensor | np.ndarray):
        if (
            X.dtype == np.complex64
            or X.dtype == np.complex128
            or (isinstance(X, Tensor) and X.is_complex())
        ):
            raise ShapeError("Complex data not supported: trajectories must be real-valued")
        if isinstance(X, np.ndarray) and X.dtype.kind == "O":
            X = _real_array(X, "X")
        if X.ndim == 2:
            X = X[:, :, None]  # (n, T): n one-dimensional trajectories
        if isinstance(X, np.ndarray) and not X.flags.writeable:
            X = X.copy()  # torch cannot wrap read-only memory (e.g. memory-mapped files)
        arr = torch.as_tensor(X, device=device)
        if arr.dim() != 3:
            raise ShapeError(
                f"expected an array of shape (n_trajectories, n_samples, n_dims), got "
                f"{tuple(arr.shape)}. Reshape your data: x[None] is one trajectory, or pass a "
                "list of (T_i, d) arrays for ragged data"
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
