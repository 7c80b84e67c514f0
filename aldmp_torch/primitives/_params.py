"""Shared behaviour of the parameter containers (thin dataclasses of tensors)."""

from __future__ import annotations

import dataclasses

import torch
from torch import Tensor

from ..errors import TrajectoryProblem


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
