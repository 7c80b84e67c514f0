"""A :class:`~aldmp_torch.datasets.TrajectorySet` as a torch ``Dataset``, and its collate function.

Torch's default collate cannot stack trajectories of different lengths and knows nothing of
labels or ids. :class:`TrajectoryDataset` gives one dict per trajectory and
:func:`collate_trajectories` pads a list of them into the core's shape contract (padding
repeats the last sample, as :meth:`~aldmp_torch.datasets.TrajectorySet.to_padded` does)::

    from torch.utils.data import DataLoader
    from aldmp_torch.datasets import TrajectoryDataset, collate_trajectories

    loader = DataLoader(TrajectoryDataset(ts), batch_size=32, shuffle=True,
                        collate_fn=collate_trajectories)
    for batch in loader:
        batch["positions"]   # (B, K, d), K = longest trajectory of the batch
        batch["timestamps"]  # (B, K), or None for a set without timestamps (and without dt)
        batch["lengths"]     # (B,) int64
        batch["labels"]      # (B,) tensor (ints, floats, bools), list of str, or None
        batch["ids"], batch["index"]
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from aldmp_torch.errors import DataError

__all__ = ["TrajectoryDataset", "collate_trajectories"]


class TrajectoryDataset(Dataset):
    """Map-style torch dataset over a :class:`~aldmp_torch.datasets.TrajectorySet`.

    Parameters
    ----------
    ts : TrajectorySet
    dtype : torch.dtype
        Of positions and timestamps (default float32).

    Items are dicts: ``positions`` (T_i, d), ``timestamps`` (T_i,) or None, ``label`` (python
    value or None), ``id`` (str), ``index`` (int).
    """

    def __init__(self, ts: Any, dtype: torch.dtype = torch.float32) -> None:
        self.ts = ts
        self.dtype = dtype
        has_time = ts.has_timestamps or ts.dt is not None
        self._times = ts.sample_times() if has_time else None

    def __len__(self) -> int:
        return len(self.ts)

    def __getitem__(self, i: int) -> dict[str, Any]:
        i = int(i)
        labels = self.ts.labels
        return {
            "positions": torch.as_tensor(self.ts.positions[i], dtype=self.dtype),
            "timestamps": None
            if self._times is None
            else torch.as_tensor(self._times[i], dtype=self.dtype),
            "label": None if labels is None else labels[i].item(),
            "id": str(self.ts.ids[i]),
            "index": i,
        }


def _labels(values: list[Any]) -> Any:
    if all(v is None for v in values):
        return None
    if any(v is None for v in values):
        raise DataError("collate_trajectories: some items have a label and others not")
    if all(isinstance(v, str) for v in values):
        return list(values)
    return torch.as_tensor(np.asarray(values))


def collate_trajectories(items: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Pad a list of :class:`TrajectoryDataset` items into one batch.

    Returns
    -------
    dict
        ``positions`` Tensor (B, K, d); ``timestamps`` Tensor (B, K) or None; ``lengths``
        LongTensor (B,); ``labels`` Tensor (B,) (ints, floats or bools), list of str, or None;
        ``ids`` list of str; ``index`` LongTensor (B,) (positions in the set). Samples
        ``k >= lengths[b]`` repeat the last sample of trajectory ``b``.
    """
    if not items:
        raise DataError("collate_trajectories got an empty batch")
    lengths = torch.as_tensor([it["positions"].shape[0] for it in items], dtype=torch.long)
    k = int(lengths.max())
    ref = items[0]["positions"]
    positions = ref.new_empty((len(items), k, ref.shape[1]))
    has_time = items[0]["timestamps"] is not None
    if any((it["timestamps"] is not None) != has_time for it in items):
        raise DataError("collate_trajectories: some items have timestamps and others not")
    timestamps = ref.new_empty((len(items), k)) if has_time else None
    for b, it in enumerate(items):
        n = it["positions"].shape[0]
        if n == 0:
            raise DataError(f"trajectory {it['id']!r} has no samples")
        positions[b, :n] = it["positions"]
        positions[b, n:] = it["positions"][-1]
        if timestamps is not None:
            timestamps[b, :n] = it["timestamps"]
            timestamps[b, n:] = it["timestamps"][-1]
    return {
        "positions": positions,
        "timestamps": timestamps,
        "lengths": lengths,
        "labels": _labels([it["label"] for it in items]),
        "ids": [it["id"] for it in items],
        "index": torch.as_tensor([it["index"] for it in items], dtype=torch.long),
    }
