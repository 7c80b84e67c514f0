"""Benchmark of the streaming feature path (issue 14): loader rate, features rate, peak memory.

Writes (once) a long-format Parquet data set of ``--n`` random-walk trajectories of
``--length`` samples x ``--dim`` coordinates, then measures, each in a fresh process (peak
RSS = ``VmHWM`` of ``/proc/self/status`` at the end of that process):

- ``raw pyarrow``: the same files decoded by pyarrow alone, row group by row group, the columns
  the loader reads (text as dictionary codes, as the loader reads them), to Arrow, no numpy: the ceiling of the
  loader on this machine at this moment (the default memory pool); ``pyarrow.parquet.read_table(file)``
  (every column, defaults), what a plain read costs; and the loader's own reader alone (the same
  columns through a dataset fragment into ``read_memory_pool()``, jemalloc where pyarrow has it);
- ``loader``: :class:`~aldmp_torch.datasets.streaming.ParquetTrajectorySource` alone
  (trajectories/s of whole, validated, padded batches, including its planning pass over the
  id column);
- ``in-memory kernel``: ``ALDMPFeatures.extract`` on one ``(m, length, dim)`` array already in
  memory (``--kernel-n`` trajectories, no timestamps: its fastest input; the reference rate),
  the faster of torch's default threads and one thread;
- ``stream local``: ``aldmp-features IN OUT`` (``write_features``, engine local) on all ``--n``;
- ``aldmp-run`` (``--experiment-n`` > 0): the recognition experiment (AL-DMP features of the
  original and the paper-warped set, an SGD classifier, one split) on the first
  ``--experiment-n`` trajectories, once streamed (``dataset=parquet_stream``) and once in memory
  (``load_long``): time and peak RSS;
- ``stream ray`` (``--ray-n`` > 0): the same on the first ``--ray-n`` trajectories with
  ``--engine ray`` on a local instance of ``--ray-cpus`` CPUs, and the local engine on the same
  subset, for Ray's overhead; its memory is the peak PSS of the whole process tree (the driver,
  Ray's workers, daemons and actors, sampled every 0.2 s), listed by process.

``--repeat R`` runs the raw, loader, kernel and stream figures R times each, interleaved, and
reports the fastest run of each (on a shared machine the fastest run is the one least disturbed
by others; the ratios are taken between figures of the same run). Each figure also has the
system CPU of its timed part and the transparent huge pages faulted in meanwhile (machine-wide,
``/proc/vmstat``): on this virtual machine fresh huge pages cost milliseconds each, which is why
the reader decodes into ``read_memory_pool()``; ``ARROW_DEFAULT_MEMORY_POOL=mimalloc`` before the
command measures the loader and the stream with pyarrow's default pool instead.

Usage::

    nice -n 10 python scripts/bench_streaming.py --n 1000000 --repeat 2 --kernel-n 100000  # target
    nice -n 10 python scripts/bench_streaming.py --n 200000 --ab OLD_TREE .  # A/B two checkouts
    nice -n 10 python scripts/bench_streaming.py --n 200000 --repeat 3  # loaded machine
    nice -n 10 python scripts/bench_streaming.py --n 20000 --ray-n 20000  # quick, with Ray
    ARROW_DEFAULT_MEMORY_POOL=mimalloc python scripts/bench_streaming.py --n 1000000 --ab .
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def make_data(folder: Path, n: int, length: int, dim: int, chunk: int = 20_000) -> Path:
    """``folder/part-*.parquet``: n trajectories (ids ``t0000000`` ...), rows in sample order."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    done = folder / "_SUCCESS"
    if done.is_file() and json.loads(done.read_text()) == [n, length, dim]:
        return folder
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.glob("part-*.parquet"):
        old.unlink()
    rng = np.random.default_rng(0)
    files_every = 250_000  # trajectories a file
    writer, current = None, None
    for a in range(0, n, chunk):
        b = min(n, a + chunk)
        m = b - a
        steps = rng.normal(scale=0.01, size=(m, length, dim))
        steps[:, :, 0] += 0.02  # a drift: paths that move
        pos = np.cumsum(steps, axis=1).reshape(-1, dim)
        ids = np.char.add("t", np.char.zfill(np.arange(a, b).astype(str), 7))
        table = pa.table(
            {
                "trajectory_id": pa.array(np.repeat(ids, length)),
                "t": np.tile(np.arange(length) / 100.0, m),
                **{f"x{j}": pos[:, j] for j in range(dim)},
                "label": np.repeat(np.arange(a, b) % 5, length),
            }
        )
        path = folder / f"part-{a // files_every:03d}.parquet"
        if path != current:
            if writer is not None:
                writer.close()
            writer, current = pq.ParquetWriter(path, table.schema), path
        writer.write_table(table, row_group_size=1_000_000)
    if writer is not None:
        writer.close()
    done.write_text(json.dumps([n, length, dim]))
    return folder


_CHILD = r"""
import json, resource, sys, time
import numpy as np
job = json.loads(sys.argv[1])
def thp_faults():  # huge pages faulted in, machine-wide (/proc/vmstat; None where absent)
    try:
        for line in open("/proc/vmstat"):
            if line.startswith("thp_fault_alloc "):
                return int(line.split()[1])
    except OSError:
        pass
    return None
marks = {}
def mark():  # the start of the timed part: system CPU and huge-page faults from here on
    marks["sys"] = resource.getrusage(resource.RUSAGE_SELF).ru_stime
    marks["thp"] = thp_faults()
    return time.process_time()
def hwm_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
out = {}
if job["kind"] == "raw":
    from pathlib import Path
    import pyarrow.parquet as pq
    files = sorted(Path(job["data"]).glob("*.parquet"))
    if job["columns"] == "pool":  # imported before the timing, as the other figures' imports
        import pyarrow.dataset as ds, pyarrow.fs as pafs
        from aldmp_torch.datasets.streaming import read_memory_pool
    t = time.perf_counter(); cpu0 = mark(); rows = 0
    for f in files:
        if job["columns"] == "all":
            rows += pq.read_table(f).num_rows
            continue
        cols = ["trajectory_id", "t", *[f"x{j}" for j in range(job["dim"])], "label"]
        if job["columns"] == "pool":  # the loader's reader: a fragment into its memory pool
            fmt = ds.ParquetFileFormat(
                read_options=ds.ParquetReadOptions(dictionary_columns=["trajectory_id"]))
            frag = fmt.make_fragment(str(f), filesystem=pafs.LocalFileSystem(use_mmap=True))
            for b in frag.to_batches(columns=cols, batch_size=1 << 20, batch_readahead=1,
                                     fragment_readahead=1, memory_pool=read_memory_pool()):
                rows += b.num_rows
            continue
        pf = pq.ParquetFile(f, read_dictionary=["trajectory_id"])
        for g in range(pf.num_row_groups):
            rows += pf.read_row_group(g, columns=cols).num_rows
    out["seconds"] = time.perf_counter() - t; out["n"] = rows // job["length"]
elif job["kind"] == "loader":
    from aldmp_torch.datasets.streaming import ParquetTrajectorySource
    import pyarrow.compute, pyarrow.parquet  # one-off imports (seconds on a loaded machine)
    t = time.perf_counter(); cpu0 = mark(); n = 0
    for batch in ParquetTrajectorySource(job["data"], batch_trajectories=job["batch"]):
        n += len(batch)
    out["seconds"] = time.perf_counter() - t; out["n"] = n
elif job["kind"] == "kernel":
    import yaml
    from aldmp_torch.features import ALDMPFeatures
    spec = yaml.safe_load(open(job["config"]))["aldmp"]; spec.pop("_target_")
    spec["progress"] = False
    rng = np.random.default_rng(1)
    X = np.cumsum(rng.normal(scale=0.01, size=(job["n"], job["length"], job["dim"])), axis=1)
    X[..., 0] += np.arange(job["length"]) * 0.02
    import torch
    tr = ALDMPFeatures(**spec).fit(X[:10]); tr.extract(X[:200])  # compile / warm up
    # the faster of torch's default threads and 1 thread (what aldmp-features uses)
    runs, cpus = [], []
    for threads in (torch.get_num_threads(), 1):
        torch.set_num_threads(threads)
        t = time.perf_counter(); c = time.process_time(); tr.extract(X)
        runs.append(time.perf_counter() - t); cpus.append(time.process_time() - c)
    out["seconds"] = min(runs); out["threads_seconds"] = runs
    out["cpu_s"] = cpus[runs.index(min(runs))]
    out["n"] = job["n"]
elif job["kind"] == "experiment":
    from aldmp_torch.recognition import experiment as ex
    from aldmp_torch.runlog import NullLogger
    loader = {"_target_": "aldmp_torch.datasets.generic.load_long", "path": job["data"]}
    if job["streamed"]:
        loader = {"_target_": "aldmp_torch.datasets.streaming.ParquetTrajectorySource",
                  "path": job["data"], "batch_trajectories": job["batch"]}
    cfg = {"task": "recognition", "name": "bench", "progress": False, "print_table": False,
           "model_logging": False, "dataset": {"name": "bench", "loader": loader},
           "features": {"aldmp": {"_target_": "aldmp_torch.features.ALDMPFeatures"}},
           "classifier": {"lin": {"_target_": "sklearn.linear_model.SGDClassifier",
                                  "params": {"loss": "hinge"}, "scale": True}},
           "split": {"protocol": "ratio", "ratios": [0.5], "seeds": [0]},
           "warp": {"tests": {"warped": {"_target_": "aldmp_torch.datasets.warps.warp_set",
                                         "warp": "paper"}}}}
    t = time.perf_counter(); cpu0 = mark(); final = ex.run(cfg, NullLogger())
    out["seconds"] = time.perf_counter() - t; out["n"] = job["n"]
    out["accuracy"] = final["accuracy/aldmp/lin/r0.5/mean"]
else:
    from aldmp_torch.streaming import write_features
    if job["engine"] == "local":  # one-time costs outside the timing, as for the kernel's figure:
        # the kernel's compilation (or cache load) and the reader's imports (pyarrow.dataset loads
        # pandas, 0.2-0.3 s; before 8cfc0c5 scikit-learn had loaded it with the transformers)
        import pyarrow.dataset  # noqa: F401
        from aldmp_torch.streaming import build_transformers, feature_specs
        tr = build_transformers(feature_specs(["aldmp"]), job["dim"])["aldmp"]
        tr.extract(np.cumsum(np.ones((4, 50, job["dim"])), axis=1))
    cpu0 = mark()
    s = write_features(job["data"], job["out"], engine=job["engine"], num_cpus=job.get("cpus"),
                       progress=False, batch_trajectories=job["batch"])
    out["seconds"] = s["seconds"]; out["n"] = s["n_trajectories"]
out["rate"] = out["n"] / out["seconds"]
if "cpu_s" not in out:  # CPU time of the timed part, every thread of the process
    out["cpu_s"] = time.process_time() - cpu0
out["peak_rss_mb"] = hwm_mb()
if marks:  # system CPU (page faults, I/O) and huge pages faulted in during the timed part
    out["sys_s"] = resource.getrusage(resource.RUSAGE_SELF).ru_stime - marks["sys"]
    end = thp_faults()
    out["thp_faults"] = None if end is None or marks["thp"] is None else end - marks["thp"]
out["package"] = getattr(sys.modules.get("aldmp_torch"), "__file__", None)  # which checkout
print("RESULT " + json.dumps(out))
"""


def _process_tree(root: int) -> list[int]:
    """``root`` and every process below it (from the parent ids in ``/proc/*/stat``)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    parent = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            children.setdefault(parent, []).append(int(entry))
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo += children.get(pid, [])
    return out


def _pss_mb(pid: int) -> tuple[float, str]:
    """Proportional set size (MB; shared pages split between the processes that map them) and
    command line of a process; 0 for one that is gone."""
    try:
        with open(f"/proc/{pid}/smaps_rollup") as f:
            pss = next((int(x.split()[1]) for x in f if x.startswith("Pss:")), 0)
        with open(f"/proc/{pid}/cmdline") as f:
            cmd = f.read().replace("\0", " ").strip()
    except OSError:
        return 0.0, ""
    return pss / 1024, cmd


class _TreeMemory:
    """Samples the summed PSS of a process and everything it starts (Ray's local instance:
    raylet, GCS, workers, actors) every 0.2 s; keeps the peak and its processes."""

    def __init__(self, pid: int) -> None:
        import threading

        self.pid, self.peak, self.at_peak, self._stop = pid, 0.0, [], threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.2):
            procs = [_pss_mb(p) for p in _process_tree(self.pid)]
            total = sum(m for m, _ in procs)
            if total > self.peak:
                self.peak, self.at_peak = total, sorted(procs, reverse=True)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


def child(job: dict, tree: str | None = None) -> dict:
    """Run one job in a fresh process (``tree``: import ``aldmp_torch`` from that checkout; the
    child runs in it, since ``python -c`` puts its working folder before ``PYTHONPATH``).
    ``job["tree_memory"]``: also the peak PSS of the child's whole process tree (``tree_pss_mb``,
    with the processes at that peak in ``tree_at_peak``)."""
    env, cwd = None, None
    if tree is not None:
        cwd = str(Path(tree).resolve())
        env = {**os.environ, "PYTHONPATH": cwd}
    proc = subprocess.Popen(
        [sys.executable, "-c", _CHILD, json.dumps(job)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=cwd,
    )
    memory = _TreeMemory(proc.pid) if job.get("tree_memory") else None
    stdout, stderr = proc.communicate()
    if memory is not None:
        memory.stop()
    lines = [x for x in stdout.splitlines() if x.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise SystemExit(f"{job['kind']} failed:\n{stderr[-3000:]}")
    result = json.loads(lines[-1][len("RESULT ") :])
    if memory is not None:
        result["tree_pss_mb"], result["tree_at_peak"] = memory.peak, memory.at_peak
    return result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=1_000_000)
    p.add_argument("--length", type=int, default=200)
    p.add_argument("--dim", type=int, default=3)
    p.add_argument("--batch", type=int, default=4096)
    p.add_argument("--kernel-n", type=int, default=20_000)
    p.add_argument("--ray-n", type=int, default=0)
    p.add_argument(
        "--experiment-n",
        type=int,
        default=0,
        help="also run the recognition experiment (AL-DMP, paper warp, SGD) on this many, "
        "streamed and in memory",
    )
    p.add_argument("--ray-cpus", type=int, default=2)
    p.add_argument("--repeat", type=int, default=1, help="runs of each figure; the fastest counts")
    p.add_argument("--workdir", default="/tmp/aldmp_bench_streaming")
    p.add_argument(
        "--ab",
        nargs="+",
        metavar="TREE",
        default=None,
        help="A/B mode: only the in-memory kernel and aldmp-features, with aldmp_torch imported "
        "from each checkout TREE in turn, --repeat rounds interleaved; prints every run's ratio",
    )
    args = p.parse_args()
    work = Path(args.workdir).resolve()
    load_start = os.getloadavg()
    t = time.perf_counter()
    data = make_data(
        work / f"data_{args.n}x{args.length}x{args.dim}", args.n, args.length, args.dim
    )
    print(f"data: {data} ({time.perf_counter() - t:.0f} s to make or find)")
    common = {"data": str(data), "batch": args.batch, "dim": args.dim, "length": args.length}
    jobs = {
        "raw": {**common, "kind": "raw", "columns": "loader"},
        "raw_all": {**common, "kind": "raw", "columns": "all"},
        "raw_pool": {**common, "kind": "raw", "columns": "pool"},
        "loader": {**common, "kind": "loader"},
        "kernel": {
            **common,
            "kind": "kernel",
            "n": args.kernel_n,
            "config": str(ROOT / "configs/features/aldmp.yaml"),
        },
        "local": {**common, "kind": "stream", "engine": "local", "out": str(work / "out.parquet")},
    }
    if args.ab:
        for r in range(args.repeat):
            for tree in args.ab:
                k, s = child(jobs["kernel"], tree), child(jobs["local"], tree)
                print(
                    f"  round {r + 1} {tree}: load {os.getloadavg()[0]:.1f}, in-memory kernel "
                    f"{k['rate']:.0f}/s, aldmp-features {s['rate']:.0f}/s ({s['seconds']:.1f} s, "
                    f"{s['cpu_s']:.1f} s CPU of which {s.get('sys_s', float('nan')):.1f} s "
                    f"system, {s.get('thp_faults')} huge-page faults, {s['peak_rss_mb']:.0f} MB), "
                    f"ratio {s['rate'] / k['rate']:.2f} [{Path(s['package']).parents[1]}]",
                    flush=True,
                )
        return
    best: dict[str, dict] = {}
    for r in range(args.repeat):
        for key, job in jobs.items():
            result = child(job)
            print(f"  run {r + 1}/{args.repeat} {key}: {result['rate']:.0f} trajectories/s")
            if key not in best or result["seconds"] < best[key]["seconds"]:
                best[key] = result
    raw, loader, kernel, local = best["raw"], best["loader"], best["kernel"], best["local"]
    rows = [
        ("raw pyarrow, the loader's columns (to Arrow)", raw),
        ("raw pyarrow.parquet.read_table (all columns)", best["raw_all"]),
        ("raw, the loader's reader (fragment, its memory pool)", best["raw_pool"]),
        ("loader (Parquet -> validated, padded batches)", loader),
        (f"in-memory kernel ({args.kernel_n} in one array)", kernel),
        ("stream local (aldmp-features)", local),
    ]
    if args.experiment_n:
        sub = make_data(
            work / f"data_{args.experiment_n}x{args.length}x{args.dim}",
            args.experiment_n,
            args.length,
            args.dim,
        )
        for streamed in (True, False):
            result = child(
                {
                    **common,
                    "kind": "experiment",
                    "data": str(sub),
                    "n": args.experiment_n,
                    "streamed": streamed,
                }
            )
            what = "dataset=parquet_stream" if streamed else "in memory (load_long)"
            rows.append((f"aldmp-run, {what}, {args.experiment_n}", result))
            print(f"  aldmp-run {what}: accuracy {result['accuracy']:.4f}")
    ray_memory = None
    if args.ray_n:
        sub = make_data(
            work / f"data_{args.ray_n}x{args.length}x{args.dim}", args.ray_n, args.length, args.dim
        )
        sub_common = {**common, "data": str(sub)}
        sub_local = child(
            {
                **sub_common,
                "kind": "stream",
                "engine": "local",
                "out": str(work / "sub_local.parquet"),
            }
        )
        ray = child(
            {
                **sub_common,
                "kind": "stream",
                "engine": "ray",
                "cpus": args.ray_cpus,
                "out": str(work / "sub_ray.parquet"),
                "tree_memory": True,
            }
        )
        rows.append((f"stream local, {args.ray_n}", sub_local))
        rows.append((f"stream ray ({args.ray_cpus} CPUs, local instance), {args.ray_n}", ray))
        import pyarrow.parquet as pq

        same = pq.read_table(work / "sub_local.parquet").equals(
            pq.read_table(work / "sub_ray.parquet")
        )
        print(f"ray output identical to local: {same}")
        ray_memory = (ray["tree_pss_mb"], ray["tree_at_peak"])
    load_end = os.getloadavg()
    print(f"\n{args.n} trajectories of {args.length} x {args.dim}, batch {args.batch}")
    print(
        f"machine: {os.cpu_count()} CPUs, load average {load_start[0]:.1f} at the start, "
        f"{load_end[0]:.1f} at the end (above ~0.5 the wall-clock figures are disturbed)"
    )
    print(
        f"{'what':58s} {'trajectories/s':>15s} {'seconds':>9s} {'CPU s':>7s} {'sys s':>6s} "
        f"{'THP':>5s} {'peak RSS MB':>12s}"
    )
    for name, r in rows:
        cpu, sys_s = r.get("cpu_s", float("nan")), r.get("sys_s", float("nan"))
        thp = "-" if r.get("thp_faults") is None else str(r["thp_faults"])
        print(
            f"{name:58s} {r['rate']:15.0f} {r['seconds']:9.1f} {cpu:7.1f} {sys_s:6.1f} {thp:>5s} "
            f"{r['peak_rss_mb']:12.0f}"
        )
    print(
        "(sys s: the CPU time of the timed part spent in the kernel, page faults included; THP: "
        "transparent huge pages faulted in meanwhile, machine-wide, /proc/vmstat)"
    )
    if ray_memory is not None:
        total, procs = ray_memory
        print(
            f"stream ray: peak RSS above is the driver's; the whole process tree (driver, Ray's "
            f"workers, its daemons and actors) peaked at {total:.0f} MB PSS (shared pages split "
            "between the processes), of which:"
        )
        for mb, cmd in procs:
            if mb >= 1:
                cmd = " ".join(cmd.split())
                if "RESULT" in cmd:  # the benchmark's child: python -c <its script>
                    cmd = "the driver (write_features, engine ray)"
                print(f"  {mb:7.0f} MB  {cmd[:90]}")
    print(f"loader / raw pyarrow (same columns): {loader['rate'] / raw['rate']:.2f}")
    ratio = local["rate"] / kernel["rate"]
    print(
        "\nissue 14 target: streaming throughput (aldmp-features, all --n, from Parquet to "
        "Parquet)\n  / in-memory kernel throughput (ALDMPFeatures.extract on --kernel-n "
        "trajectories in one array, no timestamps,\n  the faster of torch's default threads and "
        "1 thread), fastest run of each:"
    )
    verdict = "met" if ratio >= 0.5 else "NOT met"
    print(f"  stream local / in-memory kernel throughput = {ratio:.2f} (>= 0.50: {verdict})")
    peak = local["peak_rss_mb"]
    print(
        f"  peak RSS of aldmp-features: {peak:.0f} MB (< 2048 MB: {'met' if peak < 2048 else 'NOT met'})"
    )


if __name__ == "__main__":
    main()
