"""How much AL-DMP weights move when the uniform method keeps a slightly different set of samples.

The uniform method drops samples before it lays the C2 spline through the rest. Stationary
chords are dropped (``stationary_threshold``), and the samples are thinned to about one per
``min_step * L`` of arc length. Both are yes/no decisions per sample. On noisy recordings the
spline's second derivatives (eq. 23) depend on which samples are kept, so the weights jump
where a decision flips.

This script moves both thresholds by a relative ``--nudge`` (default 0.1 %) and prints, per data
set, the relative change of each trajectory's weight vector, ``||w' - w|| / ||w||``. It does this
with thinning (the default), without it (``min_step=0``) and for the penalised least-squares
spline (``interpolation="penalized"``, which uses every moving sample and no thinning), and for
a few widths of input smoothing (``--smoothing``, as the ``smoothing`` option of the features).

Usage::

    python scripts/selection_sensitivity.py                       # ROAG, MSR Action3D, LASA
    python scripts/selection_sensitivity.py --datasets lasa --nudge 0.01
"""

from __future__ import annotations

import argparse
import warnings
from dataclasses import replace

import numpy as np
import torch

from aldmp_torch.datasets import load_dataset
from aldmp_torch.primitives import ALDMPConfig, fit_aldmp, gaussian_smooth

DATASETS = {"roag": {}, "msr_action3d": {"cvpr12_only": True}, "lasa": {}}


def relative_changes(pos, t, lengths, base_cfg: ALDMPConfig, nudge: float) -> np.ndarray:
    """``||w(nudged) - w|| / ||w||`` per trajectory (thresholds scaled by ``1 + nudge``)."""
    moved = replace(
        base_cfg,
        stationary_threshold=base_cfg.stationary_threshold * (1 + nudge),
        min_step=base_cfg.thinning_step * (1 + nudge),
    )
    w0 = fit_aldmp(pos, t, lengths, base_cfg, fit_speed=False, on_error="skip").weights
    w1 = fit_aldmp(pos, t, lengths, moved, fit_speed=False, on_error="skip").weights
    w0, w1 = w0.flatten(1), w1.flatten(1)
    return ((w1 - w0).norm(dim=1) / w0.norm(dim=1)).numpy()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--datasets", nargs="+", default=list(DATASETS))
    ap.add_argument("--nudge", type=float, default=1e-3)
    ap.add_argument("--smoothing", type=float, nargs="+", default=[0.0, 1.0, 2.0])
    args = ap.parse_args(argv)
    print(
        f"relative change of the weights when both thresholds move by {args.nudge:.1%}: "
        "median / 90th percentile / max over the trajectories"
    )
    configs = {
        "thinning (default)": ALDMPConfig(),
        "min_step=0": ALDMPConfig(min_step=0.0),
        "penalized": ALDMPConfig(interpolation="penalized"),
    }
    print(f"{'data set':14s} {'sigma':>5s}  " + "  ".join(f"{c:>26s}" for c in configs))
    for name in args.datasets:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds = load_dataset(name, **DATASETS.get(name, {}))
        pos, t, lengths = (torch.as_tensor(a) for a in ds.to_padded())
        for sigma in args.smoothing:
            p = gaussian_smooth(pos, sigma, lengths) if sigma > 0 else pos
            cells = []
            for cfg in configs.values():
                r = relative_changes(p, t, lengths, cfg, args.nudge)
                r = r[np.isfinite(r)]
                cells.append(f"{np.median(r):7.1e} / {np.quantile(r, 0.9):7.1e} / {r.max():7.1e}")
            print(f"{name:14s} {sigma:5.1f}  " + "  ".join(f"{c:>26s}" for c in cells))


if __name__ == "__main__":
    main()
