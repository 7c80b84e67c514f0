"""Benchmark of batched feature extraction against the memory limits of the same run.

For B trajectories of K samples x d dimensions (float32, CPU by default) it times two memory
limits,

- the bandwidth limit: one copy of the input into a preallocated buffer (what a pass over the
  data costs when the memory is already mapped),
- the floor: one copy of the input into a fresh allocation (``clone``; it also pays the page
  faults, as every fit that returns new tensors does),

and the fits:

- AL-DMP weights, fast method (``method="uniform"``) on the fused CPU kernel (the default on
  CPUs) and on the batched torch code (the reference, also used on GPUs), with and without the
  speed profile, and the paper's eq. (20) (``"adaptive"``),
- DMP weights and cubic B-spline control points, on their fused CPU kernel (the default on CPUs)
  and on the torch code,

and prints trajectories per second, the ratio of each time to the floor and to the bandwidth
limit, and the target of issue 13 (as a multiple of the floor). The floor moves by up to 3x within
minutes on this kind of machine (it is mostly page faults), so every row's own timing is also
preceded by a fresh copy, and ``paired`` is the median over the repeats of the row's time over
that copy's; the fastest, median and slowest copy of the run (and their page faults) are printed
below the table. Every floor copy starts after glibc's ``malloc_trim(0)``, so that "fresh" means
fresh whatever ran before (otherwise a clone could land in memory freed by the previous row); the
rows are timed as before, in whatever state the heap is. Every row is measured with the
process's thread count and with one thread, in the same run (``scaling`` = time on one thread /
time on all of them); the repeats go round the rows, so that a burst of load from elsewhere hits
every row alike, and the two thread settings of a row run back to back. Machines here are noisy: compare ratios, not absolute times. ``--million``
also streams 10^6 trajectories through ``ALDMPFeatures`` in chunks and reports the peak resident
memory.

Usage::

    python scripts/bench_features.py                  # B = 100000, K = 200, d = 3, N = 20
    python scripts/bench_features.py --batch 20000 --repeat 3 --device cuda
    python scripts/bench_features.py --million
    python scripts/bench_features.py --batch 20000 --cpu-time   # steadier on a busy machine
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import time

import torch

from aldmp_torch.features import ALDMPFeatures
from aldmp_torch.primitives import (
    ALDMPConfig,
    BSplineConfig,
    DMPConfig,
    fit_aldmp,
    fit_bspline,
    fit_dmp,
)


def make_batch(b: int, k: int, d: int, *, seed: int = 0, device="cpu", dtype=torch.float32):
    """Smooth point-to-point movements with minimum-jerk timing and random shapes.

    Built in pieces of 8192 trajectories so that the float64 temporaries stay small next to the
    result (the streaming benchmark measures the memory of the transform, not of this).
    """
    g = torch.Generator().manual_seed(seed)
    u = torch.linspace(0, 1, k, dtype=torch.float64)
    p = (10 * u**3 - 15 * u**4 + 6 * u**5).view(1, k, 1)
    out = torch.empty(b, k, d, dtype=dtype, device=device)
    for lo in range(0, b, 8192):
        n = min(8192, b - lo)
        freq = 1.0 + 2.0 * torch.rand(n, 1, d, generator=g, dtype=torch.float64)
        amp = 0.2 + torch.rand(n, 1, d, generator=g, dtype=torch.float64)
        goal = torch.randn(n, 1, d, generator=g, dtype=torch.float64)
        out[lo : lo + n] = goal * p + amp * torch.sin(torch.pi * freq * p)
    return out


def warmups(x, n: int) -> dict:
    """First calls that compile (or load from numba's cache) each CPU kernel, by name."""
    return {
        "AL-DMP kernel": lambda: fit_aldmp(x, config=ALDMPConfig(n_basis=n), fit_speed=True),
        "DMP kernel": lambda: fit_dmp(x, config=DMPConfig(n_basis=n)),
        "B-spline kernel": lambda: fit_bspline(x, config=BSplineConfig(n_basis=n)),
    }


def _malloc_trim():
    """glibc's ``malloc_trim(0)`` (a no-op elsewhere): the heap's free memory goes back to the
    system, so that the next large allocation is fresh and pays its page faults.

    Without it the floor depended on what ran before it: after some rows a clone of 120 MB
    found room in the heap's free memory and took 0.012 s with no page fault instead of
    0.033-0.056 s with 29,297 (session 7, ``ru_minflt`` around each clone).
    """
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return lambda: None
    return lambda: libc.malloc_trim(0)


trim_heap = _malloc_trim()


def minor_faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def timed(fn, repeat: int, sync, clock=time.perf_counter, before=None) -> float:
    """Fastest of ``repeat`` calls of ``fn``, each after ``before()`` (untimed) if given."""
    best = float("inf")
    for _ in range(repeat):
        if before is not None:
            before()
        sync()
        t0 = clock()
        fn()
        sync()
        best = min(best, clock() - t0)
    return best


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batch", type=int, default=100_000)
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--dims", type=int, default=3)
    ap.add_argument("--basis", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    ap.add_argument("--threads", type=int, default=None, help="torch.set_num_threads")
    ap.add_argument("--no-scaling", action="store_true", help="skip the 1-thread measurements")
    ap.add_argument(
        "--cpu-time",
        action="store_true",
        help="one thread, timed by the process's CPU time instead of the wall clock (steadier on "
        "a shared machine, where other processes take the cores; the targets are wall time)",
    )
    ap.add_argument("--skip-adaptive", action="store_true", help="skip the slow eq. (20) method")
    ap.add_argument("--million", action="store_true", help="also stream 10^6 trajectories")
    ap.add_argument("--stream-only", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.stream_only:
        print(stream_million(args))
        return
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.cpu_time:
        torch.set_num_threads(1)
    clock = time.process_time if args.cpu_time else time.perf_counter
    dtype = getattr(torch, args.dtype)
    device = torch.device(args.device)
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    b, n = args.batch, args.basis
    x = make_batch(b, args.samples, args.dims, device=device, dtype=dtype)
    print(
        f"B={b} trajectories x K={args.samples} samples x d={args.dims}, N={n}, {args.dtype}, "
        f"{device}, torch {torch.__version__}, {torch.get_num_threads()} threads"
        + (", timed by CPU time" if args.cpu_time else "")
    )
    buffer = torch.empty_like(x)
    limits = [
        ("bandwidth: copy into a preallocated buffer", lambda: buffer.copy_(x)),
        ("floor: copy into a fresh allocation (clone)", lambda: x.clone()),
    ]
    if device.type == "cpu":
        # The kernels are compiled on their first call (or loaded from numba's cache): not timed.
        for name, warm in warmups(x[:64], n).items():
            t0 = time.perf_counter()
            warm()
            print(
                f"first call of the {name} (kernel compile or cache load): "
                f"{time.perf_counter() - t0:.1f} s"
            )
    g = torch.Generator().manual_seed(1)
    t_ragged = (0.5 + torch.rand(args.samples, generator=g, dtype=torch.float64)).cumsum(0)
    t_ragged = t_ragged.to(device).expand(b, -1)
    cases = [
        (
            "AL-DMP weights, uniform (fast)",
            4,
            lambda: fit_aldmp(x, config=ALDMPConfig(n_basis=n), fit_speed=False),
        ),
        (
            "AL-DMP weights, uniform, torch backend",
            40,
            lambda: fit_aldmp(x, config=ALDMPConfig(n_basis=n), fit_speed=False, backend="torch"),
        ),
        (
            "AL-DMP weights, uniform, Hermite interpolation",
            None,
            lambda: fit_aldmp(
                x, config=ALDMPConfig(n_basis=n, interpolation="hermite"), fit_speed=False
            ),
        ),
        (
            "AL-DMP weights + speed profile v, uniform",
            6,
            lambda: fit_aldmp(x, config=ALDMPConfig(n_basis=n), fit_speed=True),
        ),
        (
            "AL-DMP weights + speed profile v, torch backend",
            None,
            lambda: fit_aldmp(x, config=ALDMPConfig(n_basis=n), fit_speed=True, backend="torch"),
        ),
        ("DMP weights", 6, lambda: fit_dmp(x, config=DMPConfig(n_basis=n))),
        (  # samples uniform in time (above) take the linear fast path; these the spline path
            "DMP weights, timestamps not uniform (spline)",
            None,
            lambda: fit_dmp(x, t_ragged, config=DMPConfig(n_basis=n)),
        ),
        (
            "DMP weights, torch backend",
            None,
            lambda: fit_dmp(x, config=DMPConfig(n_basis=n), backend="torch"),
        ),
        ("B-spline control points", 6, lambda: fit_bspline(x, config=BSplineConfig(n_basis=n))),
        (
            "B-spline control points, torch backend",
            None,
            lambda: fit_bspline(x, config=BSplineConfig(n_basis=n), backend="torch"),
        ),
    ]
    if not args.skip_adaptive:
        small = x[: max(1, b // 10)]
        cases.append(
            (
                "AL-DMP weights, adaptive eq. (20) [on B/10]",
                None,
                lambda: fit_aldmp(
                    small, config=ALDMPConfig(n_basis=n, method="adaptive"), fit_speed=False
                ),
            )
        )
    threads = torch.get_num_threads()
    settings = [threads] if threads == 1 or args.no_scaling else [threads, 1]
    every = [(name, fn) for name, fn in limits] + [(name, fn) for name, _, fn in cases]
    floor_fn = limits[1][1]
    best: dict[tuple[str, int], float] = {}
    paired: dict[str, list[float]] = {name: [] for name, _ in every}
    floor_times: list[float] = []
    floor_faults: list[int] = []
    for _ in range(args.repeat):
        for name, fn in every:
            for th in settings:  # back to back, so that both settings see the same load
                torch.set_num_threads(th)
                scale = b / max(1, b // 10) if "B/10" in name else 1.0  # per B trajectories
                if th == threads:  # the floor again just before the row: a paired ratio
                    faults = minor_faults()
                    t_floor = timed(floor_fn, 1, sync, clock, trim_heap)
                    floor_faults.append(minor_faults() - faults)
                    floor_times.append(t_floor)
                trim = trim_heap if fn is floor_fn else None  # the floor: always fresh pages
                t = timed(fn, 1, sync, clock, trim) * scale
                best[(name, th)] = min(best.get((name, th), float("inf")), t)
                if th == threads:
                    paired[name].append(t / t_floor)
    torch.set_num_threads(threads)
    bandwidth, floor = (best[(name, threads)] for name, _ in limits)
    head = f"{'':48s} {'seconds':>8s} {'traj/s':>10s} {'x floor':>8s} {'paired':>7s} "
    head += f"{'target':>6s} {'x bw':>6s}"
    if len(settings) > 1:
        head += f" {'1 thread':>8s} {'scaling':>7s}"
    print(head)
    targets = {name: target for name, target, _ in cases}
    for name, _ in every:
        t = best[(name, threads)]
        target = targets.get(name)
        line = f"{name:48s} {t:8.3f} {b / t:10,.0f} {t / floor:8.1f} "
        line += f"{statistics.median(paired[name]):7.1f} "
        line += f"{'' if target is None else target:>6} {t / bandwidth:6.1f}"
        if len(settings) > 1:
            t1 = best[(name, 1)]
            line += f" {t1:8.3f} {t1 / t:7.2f}"
        print(line)
    lo, mid, hi = min(floor_times), statistics.median(floor_times), max(floor_times)
    print(
        f"the floor over the run: {len(floor_times)} fresh copies, fastest {lo:.3f} s, "
        f"median {mid:.3f} s, slowest {hi:.3f} s; page faults per copy "
        f"{min(floor_faults):,}-{max(floor_faults):,} ({x.numel() * x.element_size() // 4096:,} "
        "pages of 4 KiB in the input)"
    )
    legend = "x floor: fastest time / fastest fresh copy of the input; paired: median over the "
    legend += "repeats of time / a fresh copy timed just before it; target: issue 13, as x floor; "
    legend += "x bw: time / copy into a preallocated buffer"
    if len(settings) > 1:
        legend += f"; scaling: 1-thread time / {threads}-thread time"
    print(f"({legend})")

    if args.million:
        # In a fresh process, so that its peak memory is its own and not the batches' above.
        argv = [a for a in (argv if argv is not None else sys.argv[1:]) if a != "--million"]
        subprocess.run([sys.executable, __file__, *argv, "--stream-only"], check=True)


def peak_rss_mib() -> float:
    """Peak resident memory of this process in MiB.

    Linux's ``VmHWM`` belongs to the process image; ``ru_maxrss`` would also count the peak of
    the parent that started this process (it survives fork and exec).
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def stream_million(args, total: int = 1_000_000, chunk: int = 100_000) -> str:
    """Stream 10^6 trajectories through ``ALDMPFeatures``; time and peak memory of the transform."""
    if args.threads:
        torch.set_num_threads(args.threads)
    dtype, device = getattr(torch, args.dtype), torch.device(args.device)
    x = make_batch(10, args.samples, args.dims, device=device, dtype=dtype)
    feats = ALDMPFeatures(n_basis=args.basis, device=args.device, dtype=args.dtype).fit(x)
    feats.transform(x)  # compile or load the kernel
    rss0 = peak_rss_mib()
    rows_out, spent = 0, 0.0
    for start in range(0, total, chunk):
        xb = make_batch(chunk, args.samples, args.dims, seed=start, device=device, dtype=dtype)
        t0 = time.perf_counter()
        rows_out += feats.transform(xb).shape[0]
        spent += time.perf_counter() - t0
        del xb
    rss1 = peak_rss_mib()
    mib = chunk * args.samples * args.dims * torch.finfo(dtype).bits / 8 / 2**20
    return (
        f"10^6 trajectories streamed through ALDMPFeatures in batches of {chunk}: {rows_out} "
        f"feature rows, transform time {spent:.1f} s ({rows_out / spent:,.0f} traj/s); peak RSS "
        f"{rss1:.0f} MiB, {rss1 - rss0:.0f} MiB above the process after start-up "
        f"(one input batch: {mib:.0f} MiB)"
    )


if __name__ == "__main__":
    main()
