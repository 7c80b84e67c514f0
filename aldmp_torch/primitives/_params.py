"""Shared behaviour of the parameter containers (thin dataclasses of tensors)."""

from __future__ import annotations

import dataclasses

import torch
from torch import Tensor

from ..errors import TrajectoryProblem

#: The resampled grid of a fit has at least this many points, and this many per basis function.
MIN_RESAMPLE, RESAMPLE_PER_BASIS = 100, 5


def resample_size(n_resample: int | None, *n_bases: int) -> int:
    """Points of a fit's resampled grid: ``n_resample``, else ``max(100, 5 n)`` over the bases."""
    return n_resample or max(MIN_RESAMPLE, *(RESAMPLE_PER_BASIS * n for n in n_bases))


class TensorParams:
    """Mixin for dataclasses whose tensor fields all have the batch as first dimension."""

    valid: Tensor
    problems: list[TrajectoryProblem]

    def _tensor_fields(self) -> list[str]:
        return [f.name for f in dataclasses.fields(self) if torch.is_tensor(getattr(self, f.name))]

    @property
    def batch_size(self) -> int:
        return int(self.valid.shape[0])

    def to(self, *args, **kwargs):
        """Move/cast every tensor (``valid`` stays bool); returns a new object."""
        changes = {}
        for name in self._tensor_fields():
            value = getattr(self, name)
            if value.dtype == torch.bool:
                device = kwargs.get(
                    "device", next((a for a in args if not isinstance(a, torch.dtype)), None)
                )
                changes[name] = value.to(device) if device is not None else value
            else:
                changes[name] = value.to(*args, **kwargs)
        return dataclasses.replace(self, **changes)

    def subset(self, index) -> TensorParams:
        """Trajectories selected by an int/bool index; problem indices are renumbered."""
        idx = torch.as_tensor(index, device=self.valid.device)
        if idx.dtype == torch.bool:
            idx = torch.nonzero(idx).flatten()
        idx = idx.reshape(-1).to(torch.long)
        changes = {name: getattr(self, name)[idx] for name in self._tensor_fields()}
        old_to_new = {int(o): n for n, o in enumerate(idx.tolist())}
        problems = [
            dataclasses.replace(p, index=old_to_new[p.index])
            for p in self.problems
            if p.index in old_to_new
        ]
        return dataclasses.replace(self, problems=problems, **changes)

    def flat_weights(self) -> Tensor:
        """Weights flattened per dimension, shape (B, d * N)."""
        w = self.weights if hasattr(self, "weights") else self.control_points  # type: ignore[attr-defined]
        return w.reshape(w.shape[0], -1)


def nan_invalid(valid: Tensor, *tensors: Tensor) -> list[Tensor]:
    """Set the rows of invalid trajectories to NaN (floating tensors only)."""
    out = []
    for x in tensors:
        if x.is_floating_point() and not bool(valid.all()):
            shape = (-1,) + (1,) * (x.dim() - 1)
            x = torch.where(valid.view(shape), x, torch.full_like(x, float("nan")))
        out.append(x)
    return out


def concat_params(parts: list, offsets: list[int]):
    """Concatenate parameter objects of consecutive chunks of one batch (problems re-indexed)."""
    first = parts[0]
    changes = {
        name: torch.cat([getattr(p, name) for p in parts], dim=0) for name in first._tensor_fields()
    }
    problems = [
        dataclasses.replace(pr, index=pr.index + off)
        for p, off in zip(parts, offsets, strict=True)
        for pr in p.problems
    ]
    return dataclasses.replace(first, problems=problems, **changes)


def default_chunk_size(device: torch.device) -> int:
    """Trajectories per chunk: small on CPU (large temporaries page-fault), large on GPUs."""
    return 8192 if device.type == "cpu" else 131072


def run_chunked(fit, positions, timestamps, lengths, chunk_size, **kwargs):
    """Apply a batched fit to consecutive chunks of the batch and concatenate the results.

    Bad trajectories are collected over all chunks before ``on_error="raise"`` raises, so the
    error lists every problem of the batch.
    """
    from ..errors import InvalidTrajectoryError

    if not torch.is_tensor(positions):
        positions = torch.as_tensor(positions)
    if positions.dim() != 3:
        return fit(positions, timestamps, lengths, **kwargs)  # raises a ShapeError
    b = positions.shape[0]
    if chunk_size is None:
        chunk_size = default_chunk_size(positions.device)
    if b <= chunk_size:
        return fit(positions, timestamps, lengths, **kwargs)
    on_error = kwargs.pop("on_error", "raise")
    parts, offsets = [], []
    for start in range(0, b, chunk_size):
        sl = slice(start, start + chunk_size)
        parts.append(
            fit(
                positions[sl],
                None if timestamps is None else timestamps[sl],
                None if lengths is None else lengths[sl],
                on_error="skip",
                **kwargs,
            )
        )
        offsets.append(start)
    out = concat_params(parts, offsets)
    if on_error == "raise" and out.problems:
        raise InvalidTrajectoryError(out.problems)
    return out


def scatter_deferred(results: dict, ok: Tensor, refit) -> list[TrajectoryProblem]:
    """Fill the rows an accelerator left (``~ok``) from the reference fit of those rows.

    ``results`` maps field names to the accelerator's tensors (changed in place); ``refit(idx)``
    returns the reference parameters of the trajectories ``idx`` (``on_error="skip"``). Returns
    their problems, renumbered to the chunk.
    """
    if bool(ok.all()):
        return []
    idx = torch.nonzero(~ok).flatten()
    sub = refit(idx)
    for name, out in results.items():
        out[idx] = getattr(sub, name)
    return [dataclasses.replace(p, index=int(idx[p.index])) for p in sub.problems]
