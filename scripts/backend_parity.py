"""Kernel (``backend="numba"``) against torch (``backend="torch"``) on the real data sets.

For each data set, the largest relative difference of the weights, the speed weights and L
between the two backends in float64 (per column, relative to the column's largest magnitude),
and how far each backend's float32 weights lie from the float64 reference
(``||w32 - w64|| / ||w64||`` per trajectory: median and max, with the worst trajectory).

Usage::

    python scripts/backend_parity.py                 # MSR Action3D, ROAG, LASA, KUKA, Panda
    python scripts/backend_parity.py --datasets roag
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np
import torch

from aldmp_torch.datasets import load_dataset
from aldmp_torch.primitives import fit_aldmp

DATASETS = {"msr_action3d": {"cvpr12_only": True}, "roag": {}, "lasa": {}, "kuka": {}, "panda": {}}


def column_difference(a: torch.Tensor, b: torch.Tensor) -> float:
    """max over columns of max |a - b| / max |b| (trajectories in rows)."""
    a, b = a.reshape(len(a), -1).double(), b.reshape(len(b), -1).double()
    return float(((a - b).abs().amax(0) / b.abs().amax(0).clamp_min(1e-300)).max())


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--datasets", nargs="+", default=list(DATASETS))
    args = ap.parse_args(argv)
    print(f"{'data set':14s} {'n':>5s}  float64 kernel vs torch: w / v / L   float32 vs float64")
    for name in args.datasets:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds = load_dataset(name, **DATASETS.get(name, {}))
        pos, t, lengths = (torch.as_tensor(a, dtype=torch.float64) for a in ds.to_padded())
        lengths = lengths.long()
        fits = {
            (backend, dtype): fit_aldmp(
                pos.to(dtype), t.to(dtype), lengths, backend=backend, on_error="skip"
            )
            for backend in ("numba", "torch")
            for dtype in (torch.float64, torch.float32)
        }
        k64, t64 = fits["numba", torch.float64], fits["torch", torch.float64]
        ok = k64.valid & t64.valid
        diffs = [
            column_difference(getattr(k64, f)[ok], getattr(t64, f)[ok])
            for f in ("weights", "speed_weights", "length")
        ]
        cells = []
        for backend in ("numba", "torch"):
            w32 = fits[backend, torch.float32].weights[ok].flatten(1).double()
            w64 = t64.weights[ok].flatten(1)
            rel = ((w32 - w64).norm(dim=1) / w64.norm(dim=1)).numpy()
            worst = int(torch.nonzero(ok).flatten()[int(np.argmax(rel))])
            cells.append(f"{backend} {np.median(rel):.1e} / {rel.max():.1e} (#{worst})")
        print(
            f"{name:14s} {int(ok.sum()):5d}  {diffs[0]:.1e} / {diffs[1]:.1e} / {diffs[2]:.1e}"
            f"     {'   '.join(cells)}"
        )


if __name__ == "__main__":
    main()
