"""Write ``data/example_trajectories.csv``: a small example of the long format.

Eighteen 3-D hand paths (metres, sampled at 50 Hz) of three movement classes, performed by two
synthetic subjects three times each, at different speeds:

- ``reach``: a point-to-point reach forward to a goal with a slight sideways bow,
- ``lift``: an upward arc, as when putting an object on a shelf,
- ``circle``: a forward movement with one loop drawn in the vertical plane.

The timing follows a minimum-jerk profile (the classic model of human point-to-point
movement), each repetition with its own duration (0.9-2.1 s) and a mild nonlinear time warp, so
that the same path is travelled at different speeds. Subjects differ in arm reach (scale) and
starting position; 0.5 mm of sensor noise is added. The goal (final intended point) is stored as
the query ``q0, q1, q2``. The output is deterministic (seeded).

Usage::

    .venv/bin/python scripts/make_example_data.py [--out data/example_trajectories.csv]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from aldmp_torch.datasets import TrajectorySet

RATE = 50.0  # Hz
NOISE = 0.0005  # m


def min_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk progress 10u^3 - 15u^4 + 6u^5 for u in [0, 1]."""
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def path_point(kind: str, s: np.ndarray, goal: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Point at progress s in [0, 1] along the path of a class, shape (len(s), 3)."""
    s = s[:, None]
    line = start + s * (goal - start)
    if kind == "reach":
        bow = np.array([0.0, 0.06, 0.02]) * np.sin(np.pi * s)
        return line + bow
    if kind == "lift":
        up = np.array([0.0, 0.0, 0.25]) * np.sin(np.pi * s) ** 0.8
        return line + up
    if kind == "circle":
        # one loop in the vertical x-z plane on the way from start to goal
        r = 0.12
        angle = 2 * np.pi * s
        loop = r * np.concatenate([np.sin(angle), np.zeros_like(angle), 1 - np.cos(angle)], axis=1)
        return line + loop
    raise ValueError(kind)


def make_example(seed: int = 7) -> TrajectorySet:
    """The example set (see module docstring)."""
    rng = np.random.default_rng(seed)
    positions, timestamps, labels, groups, queries, ids = [], [], [], [], [], []
    subjects = {
        "s01": (1.0, np.array([0.30, -0.20, 0.90])),
        "s02": (1.12, np.array([0.28, -0.24, 0.95])),
    }
    for kind in ("reach", "lift", "circle"):
        for subject, (scale, start) in subjects.items():
            for rep in range(1, 4):
                duration = rng.uniform(0.9, 2.1)
                n = int(round(duration * RATE)) + 1
                t = np.arange(n) / RATE
                u = t / t[-1]
                warp = rng.uniform(-0.35, 0.35)
                u = np.clip(u + warp * u * (1 - u), 0.0, 1.0)  # monotone for |warp| < 1
                if kind == "circle":
                    goal = start + np.array([0.25, 0.0, 0.0]) * scale
                else:
                    offset = np.array([0.35, rng.uniform(-0.1, 0.1), rng.uniform(-0.05, 0.15)])
                    goal = start + scale * offset
                p = path_point(kind, min_jerk(u), goal, start)
                p = p + rng.normal(scale=NOISE, size=p.shape)
                positions.append(np.round(p, 4))
                timestamps.append(np.round(t, 3))
                labels.append(kind)
                groups.append(subject)
                queries.append(np.round(goal, 4))
                ids.append(f"{kind}_{subject}_r{rep}")
    return TrajectorySet(
        positions,
        timestamps,
        labels=labels,
        groups=groups,
        queries=np.stack(queries),
        ids=ids,
        coord_names=["x", "y", "z"],
        metadata={"units": "m", "rate_hz": RATE},
        name="example_trajectories",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("data/example_trajectories.csv"))
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    ts = make_example(args.seed)
    frame = pd.DataFrame(ts.to_long_columns())
    args.out.parent.mkdir(parents=True, exist_ok=True)
    frame.to_csv(args.out, index=False, float_format="%.4f")
    print(f"wrote {len(ts)} trajectories, {len(frame)} rows to {args.out}")


if __name__ == "__main__":
    main()
