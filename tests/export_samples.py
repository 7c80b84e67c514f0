"""Small labelled trajectory sets shared by the export, registry and predict tests."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from aldmp_torch.datasets import TrajectorySet

CLASSES = ("reach", "wave", "circle")


def tiny_set(
    n_per_class: int = 10,
    seed: int = 0,
    *,
    d: int = 2,
    names: Sequence[str] = ("x", "y"),
    z_slope: float = 0.2,
    time_scale: float = 1.0,
    metadata: dict | None = None,
) -> TrajectorySet:
    """3 classes of movements, ragged lengths (25-60 samples), jittered timestamps.

    ``d=3`` adds a rising third coordinate ``z_slope * u``; timestamps are multiplied by
    ``time_scale``.
    """
    rng = np.random.default_rng(seed)
    pos, times, labels, ids = [], [], [], []
    for c, name in enumerate(CLASSES):
        for i in range(n_per_class):
            k = int(rng.integers(25, 60))
            u = np.linspace(0.0, 1.0, k) ** rng.uniform(0.7, 1.4)
            shape = [
                np.stack([u, np.sin(np.pi * u)], 1),
                np.stack([u, -0.5 * np.sin(2 * np.pi * u)], 1),
                np.stack([np.cos(np.pi * u), np.sin(np.pi * u)], 1),
            ][c]
            if d == 3:
                shape = np.concatenate([shape, z_slope * u[:, None]], 1)
            pos.append(shape * rng.uniform(0.8, 1.2) + rng.normal(0, 0.003, shape.shape))
            times.append(np.cumsum(rng.uniform(0.5, 1.5, k)) * time_scale)
            labels.append(name)
            ids.append(f"{name}_{seed}_{i}")
    return TrajectorySet(
        pos, timestamps=times, labels=labels, ids=ids, coord_names=list(names), metadata=metadata
    )


def long_frame(ts: TrajectorySet, with_time: bool = True) -> pd.DataFrame:
    """The long format (one row per sample) of a TrajectorySet as a DataFrame."""
    rows = []
    for tid, p, t in zip(ts.ids, ts.positions, ts.timestamps, strict=True):
        for k in range(len(p)):
            row = {"trajectory_id": tid}
            if with_time:
                row["t"] = float(t[k])
            row.update({c: float(p[k, j]) for j, c in enumerate(ts.coord_names)})
            rows.append(row)
    return pd.DataFrame(rows)
