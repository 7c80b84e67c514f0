"""Fit AL-DMP, DMP and B-spline to a simulated demonstration and print reproduction errors.

The demonstration is a curved planar reach with minimum-jerk timing, also re-timed by the
paper's warp (Sec. 6.1: speed multiplied by 2(t+1)exp((t+1)^2 - 2)). For each representation the
script reports how well it reproduces the demonstration and how much its weights move under the
warp (AL-DMP weights should not move; DMP and B-spline weights do).

Usage::

    python scripts/demo_reproduction.py [--samples 200] [--plot reports/demo_reproduction.png]
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import torch

from aldmp_torch.primitives import (
    evaluate_bspline,
    fit_aldmp,
    fit_bspline,
    fit_dmp,
    rollout_aldmp,
    rollout_dmp,
)
from aldmp_torch.primitives._batch import hermite_resample


def demonstration(k: int) -> tuple[torch.Tensor, torch.Tensor]:
    t = torch.linspace(0.0, 1.0, k, dtype=torch.float64)
    p = 10 * t**3 - 15 * t**4 + 6 * t**5
    y = torch.stack([0.5 * p + 0.1 * torch.sin(math.pi * p), 0.15 * torch.sin(2 * math.pi * p)], -1)
    return y, t


def paper_warp(y: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Re-time by sigma(t') = exp((t'+1)^2 - 2) - exp(-1), sampled at the original step."""
    t_old = float(t[-1])
    t_new_end = math.sqrt(2.0 + math.log(t_old + math.exp(-1.0))) - 1.0
    step = float(t[1] - t[0])
    tn = torch.arange(0.0, t_new_end, step, dtype=torch.float64)
    tn = torch.cat([tn, torch.tensor([t_new_end], dtype=torch.float64)])
    sigma = (torch.exp((tn + 1) ** 2 - 2) - math.exp(-1.0)).clamp(0.0, t_old)
    yw, _, _ = hermite_resample(y[None], t[None], torch.tensor([len(t)]), sigma[None])
    return yw[0], tn


def at_times(rt: np.ndarray, ry: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(t, rt, ry[:, j]) for j in range(ry.shape[1])], -1)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--plot", default=None, help="write a PNG of the reproductions here")
    args = ap.parse_args(argv)
    y, t = demonstration(args.samples)
    yw, tw = paper_warp(y, t)
    L = float(torch.linalg.vector_norm(y[1:] - y[:-1], dim=-1).sum())

    al = fit_aldmp(y[None], t[None])
    al_w = fit_aldmp(yw[None], tw[None])
    roll = rollout_aldmp(al)
    n = int(roll.lengths[0])
    rt, ry = roll.times[0, :n].numpy(), roll.positions[0, :n].numpy()
    err_al = np.abs(at_times(rt, ry, t.numpy()) - y.numpy()).max()

    dmp = fit_dmp(y[None], t[None])
    dmp_w = fit_dmp(yw[None], tw[None])
    rd = rollout_dmp(dmp)
    nd = int(rd.lengths[0])
    err_dmp = np.abs(
        at_times(rd.times[0, :nd].numpy(), rd.positions[0, :nd].numpy(), t.numpy()) - y.numpy()
    ).max()

    bs = fit_bspline(y[None], t[None])
    bs_w = fit_bspline(yw[None], tw[None])
    yb = evaluate_bspline(bs, args.samples)[0].numpy()
    err_bs = np.abs(yb - y.numpy()).max()

    def rel(a, b):
        return float((a - b).norm() / b.norm())

    print(f"demonstration: {args.samples} samples over 1 s, path length L = {L:.3f}")
    print(
        f"{'representation':14s} {'max reproduction error / L':>28s} {'weight change under warp':>26s}"
    )
    print(f"{'AL-DMP':14s} {err_al / L:28.4f} {rel(al_w.weights, al.weights):26.4f}")
    print(f"{'DMP':14s} {err_dmp / L:28.4f} {rel(dmp_w.weights, dmp.weights):26.4f}")
    print(
        f"{'B-spline':14s} {err_bs / L:28.4f} {rel(bs_w.control_points, bs.control_points):26.4f}"
    )
    print(
        f"AL-DMP goal error at the end of the phase: "
        f"{float(torch.linalg.vector_norm(roll.positions[0, n - 1] - y[-1])) / L:.2e} L; "
        f"reproduced duration {rt[-1]:.3f} s of {float(t[-1]):.3f} s"
    )
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        ax[0].plot(y[:, 0], y[:, 1], "k--", label="demonstration")
        ax[0].plot(ry[:, 0], ry[:, 1], label="AL-DMP (Algorithm 1)")
        ax[0].plot(yb[:, 0], yb[:, 1], ":", label="B-spline")
        ax[0].set(title="path", xlabel="y1", ylabel="y2")
        ax[0].legend()
        ax[1].plot(t, y[:, 0], "k--", label="demonstration y1")
        ax[1].plot(rt, ry[:, 0], label="AL-DMP y1")
        ax[1].plot(tw, yw[:, 0], label="warped demonstration y1")
        ax[1].set(title="timing", xlabel="t [s]")
        ax[1].legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
