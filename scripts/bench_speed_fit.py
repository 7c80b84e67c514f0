"""The numba speed fit of eq. (28) alone, one thread, timed by the process's CPU time.

Runs ``_uniform_kernel.speed_weights`` over the arc lengths of ``bench_features.make_batch``
(minimum-jerk movements, samples ``dt`` apart) for float32 and float64 data, and prints the
CPU time per trajectory (best of ``--repeat``). The stage of the AL-DMP benchmark row "AL-DMP
weights + speed profile v" that the speed profile adds, without the uniform fit around it; steadier
than the wall clock on a shared machine. Compare trees by running it with each on ``PYTHONPATH``.

Usage::

    python scripts/bench_speed_fit.py --batch 20000 --repeat 5
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_features import make_batch  # noqa: E402


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batch", type=int, default=20_000)
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--basis", type=int, default=20, help="M, the speed basis functions")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)

    from numba import njit

    from aldmp_torch.primitives import ALDMPConfig
    from aldmp_torch.primitives._uniform_kernel import speed_scratch, speed_weights
    from aldmp_torch.primitives.basis import basis_centers, basis_widths

    @njit
    def run(smov, t, lengths, centers, widths, alpha_x, reg, v):
        scratch = speed_scratch(centers, widths, np.finfo(t.dtype).eps, smov.shape[1])
        ok = 0
        for b in range(smov.shape[0]):
            n = lengths[b]
            length = smov[b, n - 1]
            args = (smov[b], t, b, False, 1.0, n, length, centers, widths, alpha_x, reg)
            ok += speed_weights(*args, scratch, v)
        return ok

    cfg = ALDMPConfig(n_speed_basis=args.basis)
    c = basis_centers(cfg.n_speed_basis, cfg.alpha_x)
    centers, widths = c.numpy(), basis_widths(c).numpy()
    b, k = args.batch, args.samples
    print(f"B={b} trajectories x K={k} samples, M={args.basis}, one thread, CPU time")
    for dtype in (np.float32, np.float64):
        x = make_batch(b, k, 3).numpy().astype(dtype)
        chords = np.sqrt((np.diff(x.astype(np.float64), axis=1) ** 2).sum(-1))
        smov = np.zeros((b, k))
        smov[:, 1:] = np.cumsum(chords, axis=1)
        t = np.zeros((1, 1), dtype=dtype)  # no timestamps: only its dtype is read
        lengths = np.full(b, k, dtype=np.int64)
        v = np.empty((b, args.basis))
        fit = (t, lengths, centers, widths, cfg.alpha_x, cfg.regularization, v)
        run(smov[:2], *fit)  # compile or load from the cache
        best = float("inf")
        for _ in range(args.repeat):
            start = time.process_time()
            ok = run(smov, *fit)
            best = min(best, time.process_time() - start)
        print(f"{np.dtype(dtype).name}: {best / b * 1e6:.2f} us a trajectory ({ok} of {b} fitted)")


if __name__ == "__main__":
    main()
