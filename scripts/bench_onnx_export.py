"""Cost of exporting the ONNX feature graph, and its parity with the eager graph (issue 10).

For each feature type (AL-DMP, DMP, B-spline; ``n_basis=6``, fitted on a small synthetic set of
2-D trajectories) the script exports the feature graph with
:func:`aldmp_torch.export.onnx_features.export_features_onnx` (``torch.export`` with dynamic
batch and sample axes, then ``torch.onnx.export(..., dynamo=True)``) and prints:

- the export time, the number of nodes and the file size;
- the largest difference between onnxruntime and the eager
  :class:`~aldmp_torch.features.graph.FeatureGraph` on a ragged batch of 30 trajectories, and
  whether their statuses are identical;
- onnxruntime's time for that batch (one intra-op thread, median of 5).

Run with ``nice``; times are of a shared machine, ratios come from one run::

    nice -n 10 python scripts/bench_onnx_export.py [--types aldmp dmp bspline]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from aldmp_torch.datasets import TrajectorySet
from aldmp_torch.export.onnx_features import export_features_onnx
from aldmp_torch.export.runtime import pad_batch
from aldmp_torch.features import ALDMPFeatures, BSplineFeatures, DMPFeatures
from aldmp_torch.features.graph import FeatureGraph

TYPES = {
    "aldmp": lambda: ALDMPFeatures(n_basis=6),
    "dmp": lambda: DMPFeatures(n_basis=6),
    "bspline": lambda: BSplineFeatures(n_basis=6),
}


def _trajectories(n: int, seed: int) -> TrajectorySet:
    """Ragged 2-D reaches (25-60 samples) with jittered timestamps."""
    rng = np.random.default_rng(seed)
    positions, times = [], []
    for _ in range(n):
        k = int(rng.integers(25, 60))
        u = np.linspace(0.0, 1.0, k) ** rng.uniform(0.7, 1.4)
        positions.append(np.stack([u, np.sin(np.pi * u) * rng.uniform(0.5, 1.5)], 1))
        times.append(np.cumsum(rng.uniform(0.5, 1.5, k)) * 0.01)
    return TrajectorySet(positions, timestamps=times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--types", nargs="+", choices=sorted(TYPES), default=list(TYPES))
    args = parser.parse_args()
    import onnx
    import onnxruntime as ort

    train, test = _trajectories(30, 0), _trajectories(30, 1)
    print("type     export (s)  nodes  size (kB)  max |ORT - eager|  status equal  ORT (ms)")
    for name in args.types:
        transformer = TYPES[name]().fit(train)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "features.onnx"
            start = time.perf_counter()
            export_features_onnx(transformer, path)
            seconds = time.perf_counter() - start
            nodes = len(onnx.load(str(path)).graph.node)
            size = path.stat().st_size / 1000
            options = ort.SessionOptions()
            options.intra_op_num_threads = 1
            session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        dtype = np.float32 if transformer.dtype == "float32" else np.float64
        pos, tim, lengths = pad_batch(test.positions, test.timestamps, dtype)
        feed = {"positions": pos, "timestamps": tim, "lengths": lengths}
        got, status = session.run(None, feed)
        runs = []
        for _ in range(5):
            start = time.perf_counter()
            session.run(None, feed)
            runs.append(time.perf_counter() - start)
        with torch.no_grad():
            ref, ref_status = FeatureGraph(transformer).eval()(
                *map(torch.from_numpy, (pos, tim, lengths))
            )
        diff = float(np.nanmax(np.abs(got - ref.numpy())))
        same = bool(np.array_equal(status, ref_status.numpy()))
        print(
            f"{name:8s} {seconds:10.1f}  {nodes:5d}  {size:9.0f}  {diff:17.3g}  {same!s:12s}  "
            f"{1000 * float(np.median(runs)):8.1f}"
        )


if __name__ == "__main__":
    main()
