"""``aldmp-features``: features of a long-format Parquet data set, streamed to Parquet.

::

    aldmp-features IN.parquet OUT.parquet                      # AL-DMP features, this machine
    aldmp-features IN_FOLDER/ OUT.parquet --features aldmp dmp --batch-size 8192
    aldmp-features IN/ OUT.parquet --engine ray                 # a local Ray instance
    aldmp-features IN/ OUT.parquet --engine ray --address ray://head:10001   # a Ray cluster

The input is read by :class:`~aldmp_torch.datasets.streaming.ParquetTrajectorySource` in
batches of whole trajectories (see its module for the layout the data must have); each batch
goes through the feature transformers of ``configs/features/<name>.yaml`` and its rows are
appended to ``OUT``: ``trajectory_id``, ``label`` and ``subject`` (when the input has them),
``n_samples``, ``valid`` (False: a problem in the data or a fit that failed; its features are NaN),
``problem`` (what went wrong, "" when valid), then ``<feature>.<column>`` for every feature
column (:meth:`get_feature_names_out`), in the fit's dtype (the transformer's ``dtype``, float32
by default: the fits compute float32 numbers, written exactly). Memory is bounded by a few
batches, not the data set. The batches' dtype follows the data (float32 columns give float32
batches, as ``load_long`` gives float32 arrays); a float32 batch is fitted as the in-memory
path fits a float32 TrajectorySet, so the features are the same numbers.

The local engine is a pipeline of threads with bounded queues: a reader, ``workers`` fit threads
and the writer (see :func:`_local_tables`).

``--engine ray`` maps the same per-unit computation (:func:`unit_features`) over the row-group
units of :func:`~aldmp_torch.datasets.streaming.plan_units` with Ray Data (the ``ray`` extra),
in order, and writes the same file: the output is identical to the local run. Ray's own
``read_parquet`` is not used because its blocks may cut a trajectory in two. On a cluster,
every node needs ``aldmp_torch`` installed (``pip install aldmp_torch-*.whl``) and read access
to ``IN``.

Errors a user can make (a missing file, a bad layout, an unknown feature type) end with one
line ``error: ...`` and exit code 2.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from aldmp_torch._resources import package_resource
from aldmp_torch.errors import ALDMPError, ConfigError, DataError

__all__ = [
    "feature_specs",
    "build_transformers",
    "batch_features",
    "unit_features",
    "write_features",
    "main",
]


def feature_specs(
    names: Sequence[str], config_dir: str | Path | None = None
) -> dict[str, dict[str, Any]]:
    """The transformer specs ``{name: {"_target_": ..., params}}`` of ``features/<name>.yaml``."""
    from omegaconf import OmegaConf

    folder = Path(config_dir or package_resource("configs")) / "features"
    available = sorted(p.stem for p in folder.glob("*.yaml"))
    specs: dict[str, dict[str, Any]] = {}
    for name in names:
        if name not in available:
            raise ConfigError(
                f"unknown feature type {name!r} (no features/{name}.yaml in {folder.parent}); "
                f"available: {', '.join(available)}"
            )
        loaded = OmegaConf.to_container(OmegaConf.load(folder / f"{name}.yaml"), resolve=True)
        specs.update(dict(loaded))  # type: ignore[arg-type]
    return specs


def build_transformers(specs: Mapping[str, Mapping[str, Any]], n_dims: int) -> dict[str, Any]:
    """Transformers built from ``specs``, fitted for ``n_dims``-dimensional trajectories.

    The feature transformers learn nothing from data (``fit`` checks the parameters and records
    the dimension), so they are fitted on one straight two-sample path: every worker gets the
    same transformers whatever batch it sees first. The built-in feature types are built as
    their computation without scikit-learn (:func:`~aldmp_torch.features.extraction.extraction_for`:
    the same parameters and numbers, about 60 MB and 1 s less in every process that fits);
    any other ``_target_`` as it is named.
    """
    from aldmp_torch._specs import build
    from aldmp_torch.features.extraction import extraction_for

    line = np.stack([np.zeros(n_dims), np.ones(n_dims)])[None]  # (1, 2, d)
    out = {}
    for name, spec in specs.items():
        spec = dict(spec)
        light = extraction_for(spec.get("_target_", ""))
        if light is not None:
            spec["_target_"] = f"{light.__module__}.{light.__qualname__}"
        transformer = build(spec, where=f"features.{name}")
        if hasattr(transformer, "progress"):
            transformer.progress = False  # a parameter, stored as such
        out[name] = transformer.fit(line)
    return out


@dataclass
class _Fitted:
    """What the output table of one batch needs once its fits are done (no padded arrays, so
    that the batch's buffers are free for the reader again while the table is written)."""

    ids: np.ndarray
    labels: np.ndarray | None
    groups: np.ndarray | None
    lengths: np.ndarray
    valid: np.ndarray
    reasons: dict[int, list[str]]
    features: dict[str, tuple[np.ndarray, np.ndarray]]  # name -> (column names, (n_f, B) values)


def _fit(batch: Any, transformers: Mapping[str, Any], check: bool = True) -> _Fitted:
    """The fits of one batch (the numba kernels: the costly part).

    ``check``: verify that the features are exact in the fit's dtype (a pass over them; the
    local engine checks its first batch, where a transformer that computed in another dtype
    would show).
    """
    b = len(batch)
    valid = batch.valid.copy()
    reasons: dict[int, list[str]] = {}
    for p in batch.problems:
        reasons.setdefault(p.index, []).append(p.reason)
    index = np.flatnonzero(batch.valid)
    every = index.size == b
    good = batch if every else batch.select(batch.valid)
    rows = slice(None) if every else index  # a slice: 4x faster than the same fancy index
    features = {}
    for name, transformer in transformers.items():
        names = transformer.get_feature_names_out()
        # the fit's dtype ("float32" by default): the features of a float32 fit are float32
        # numbers (extract returns them as float64), so they are written exactly in it
        full = np.full((len(names), b), np.nan, dtype=np.dtype(transformer.dtype))
        if index.size:
            feats, ok, problems = transformer.extract(good)
            full[:, rows] = feats.T
            if (
                check
                and full.dtype != feats.dtype
                and not np.array_equal(full[:, rows], feats.T, equal_nan=True)
            ):  # a guard: never round a feature silently
                raise RuntimeError(f"{name}: features not exact in the fit's dtype {full.dtype}")
            valid[index[~ok]] = False
            for p in problems:
                reasons.setdefault(int(index[p.index]), []).append(f"{name}: {p.reason}")
        features[name] = (names, full)
    return _Fitted(batch.ids, batch.labels, batch.groups, batch.lengths, valid, reasons, features)


def _table(fitted: _Fitted) -> Any:
    """The output table (pyarrow) of one fitted batch."""
    import pyarrow as pa

    columns: dict[str, Any] = {"trajectory_id": pa.array(fitted.ids.tolist(), type=pa.string())}
    if fitted.labels is not None:
        columns["label"] = pa.array(fitted.labels)
    if fitted.groups is not None:
        columns["subject"] = pa.array(fitted.groups)
    problem = [""] * len(fitted.lengths)
    for i, texts in fitted.reasons.items():
        problem[i] = "; ".join(texts)
    columns["n_samples"] = pa.array(fitted.lengths)
    columns["valid"] = pa.array(fitted.valid)
    columns["problem"] = pa.array(problem, type=pa.string())
    for name, (names, values) in fitted.features.items():
        for j, column in enumerate(names):
            columns[f"{name}.{column}"] = pa.array(values[j])  # a contiguous row: no copy
    return pa.table(columns)


def batch_features(batch: Any, transformers: Mapping[str, Any]) -> Any:
    """One output table (pyarrow) for a :class:`~aldmp_torch.datasets.streaming.TrajectoryBatch`.

    Invalid trajectories (data problems) are not fitted; their features are NaN. A fit that
    fails also gives ``valid=False`` with the fit's problem. The feature columns have the dtype
    of the fit (the transformer's ``dtype``: float32 by default), which holds their values
    exactly.
    """
    return _table(_fit(batch, transformers))


#: Output rows a row group holds at least (the batches' tables written together): fewer, larger
#: column chunks; 4 batches of 4,096 took 2.0-2.8 instead of 2.7-3.3 ms of CPU a batch to write
#: (60 float32 features; measured on this machine).
_ROW_GROUP_ROWS = 16_384


def _fit_dtype(transformers: Mapping[str, Any]) -> Any:
    """The dtype every transformer fits the positions in (``input_dtype()``), or None (the
    data's) when they differ or one does not say."""
    dtypes = set()
    for transformer in transformers.values():
        if not hasattr(transformer, "input_dtype"):
            return None
        dtypes.add(np.dtype(transformer.input_dtype()))
    return dtypes.pop() if len(dtypes) == 1 else None


def unit_features(
    source_args: Mapping[str, Any], unit: Any, specs: Mapping[str, Mapping[str, Any]]
) -> Iterator[Any]:
    """Output tables of one read unit (the task one Ray worker runs)."""
    from aldmp_torch.datasets.streaming import ParquetTrajectorySource

    source = ParquetTrajectorySource(**source_args, units=[unit])
    transformers = build_transformers(specs, len(source.coord_names))
    for batch in source.iter_unit(unit):
        yield batch_features(batch, transformers)


def _fits(
    batches: Iterator[Any], transformers: Mapping[str, Any], workers: int = 1
) -> Iterator[_Fitted]:
    """The fits of ``batches`` in order, up to ``workers`` batches at a time (threads: the
    kernels release the GIL). The first batch is fitted alone, so that the kernels compile (or
    load from numba's cache) once before threads share them."""
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    pending: deque[Any] = deque()
    try:
        stream = iter(batches)
        first = next(stream, None)
        if first is None:
            return
        yield _fit(first, transformers)
        del first  # its buffers go back to the reader
        if workers <= 1:
            for batch in stream:
                yield _fit(batch, transformers, check=False)
                del batch
            return
        with ThreadPoolExecutor(workers, thread_name_prefix="aldmp-fit") as pool:
            for batch in stream:
                pending.append(pool.submit(_fit, batch, transformers, False))
                del batch
                if len(pending) >= workers:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
    finally:
        for future in pending:
            future.cancel()
        close = getattr(batches, "close", None)
        if close is not None:
            close()


def _local_tables(source: Any, transformers: Mapping[str, Any], workers: int = 1) -> Iterator[Any]:
    """The output tables, by a pipeline of threads with bounded queues between them:

    - a reader thread builds the batches (pyarrow decodes in its own threads, GIL released);
    - ``workers`` fit threads run the transformers, each on its own batch and on one thread
      (the numba kernels release the GIL), results kept in order;
    - the caller's thread makes each output table and writes it (pyarrow: GIL released).

    At most two batches wait for the fits, ``workers`` are fitted and two fitted batches wait
    for the writer, so memory stays bounded by a few batches. On two cores the time is then
    about the pipeline's CPU time over the two cores (the fits take the second core whenever
    the reader waits), instead of the fits plus the reading plus the writing.
    """
    from aldmp_torch.datasets.streaming import prefetch

    batches = prefetch(iter(source), depth=2, name="aldmp-reader")
    fitted = prefetch(_fits(batches, transformers, workers), depth=2, name="aldmp-fits")
    try:
        for item in fitted:
            yield _table(item)
    finally:
        fitted.close()


def _prepare(specs: Mapping[str, Mapping[str, Any]], n_dims: int) -> np.dtype | None:
    """Build the transformers of ``specs`` (which checks their parameters) and return the dtype
    they fit the positions in (:func:`_fit_dtype`): the first task of a Ray run, so that the
    driver needs neither torch nor scikit-learn and a bad parameter stops the run before any
    data is read."""
    return _fit_dtype(build_transformers(specs, n_dims))


def _project_error(exc: BaseException, wrapper: type) -> ALDMPError | None:
    """The project error that made a Ray task fail, or None. Ray raises it wrapped (``wrapper``,
    Ray's ``RayError``, in a class derived from both whose text holds the remote traceback);
    the original is its ``cause`` (else ``__cause__``)."""
    e: Any = exc
    for _ in range(8):  # a few wrappers deep at most
        if isinstance(e, ALDMPError) and not isinstance(e, wrapper):
            return e
        e = getattr(e, "cause", None) or getattr(e, "__cause__", None)
        if not isinstance(e, BaseException):
            return None
    return None


def _ray_tables(
    source: Any,
    source_args: Mapping[str, Any],
    specs: Any,
    *,
    address: str | None,
    num_cpus: int | None,
) -> Iterator[Any]:
    """The output tables of every unit of ``source``, in order, fitted by Ray workers.

    This process (the driver) only plans, collects and writes: it imports neither torch nor
    scikit-learn nor numba, which saves about 250 MB beside the workers'. The transformers are
    built in the workers (:func:`_prepare` first, then :func:`unit_features` per unit).
    """
    try:
        import ray
    except ImportError:
        raise ConfigError(
            "--engine ray needs Ray Data: pip install 'aldmp_torch[ray]' (or 'ray[data]')"
        ) from None
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address:
            kwargs["address"] = address
        else:
            kwargs.update(num_cpus=num_cpus, _node_ip_address="127.0.0.1")
        ray.init(**kwargs)
        started = True
    try:
        args, feature_specs_ = dict(source_args), dict(specs)
        if "positions_dtype" not in args:  # the batches in the fits' dtype, as the local engine
            prepare = ray.remote(num_cpus=1)(_prepare)
            args["positions_dtype"] = ray.get(prepare.remote(feature_specs_, len(args["coords"])))
        context = ray.data.DataContext.get_current()
        context.execution_options.preserve_order = True
        context.enable_progress_bars = False
        # a worker's error as itself (Ray Data's UserCodeException would carry only its text:
        # the cause does not survive the trip to the driver), so that _project_error finds it
        context.raise_original_map_exception = True
        items = [{"unit": i} for i in range(len(source.units))]
        units = list(source.units)

        def compute(batch: dict[str, np.ndarray]) -> Any:
            import pyarrow as pa

            tables = [
                t for i in batch["unit"] for t in unit_features(args, units[int(i)], feature_specs_)
            ]
            return pa.concat_tables(tables)

        ds = ray.data.from_items(items, override_num_blocks=max(1, len(items)))
        ds = ds.map_batches(compute, batch_size=1, batch_format="numpy")
        yield from ds.iter_batches(batch_size=None, batch_format="pyarrow")
    except Exception as exc:
        error = _project_error(exc, ray.exceptions.RayError)
        if error is None:
            raise
        raise error from None  # one line for the command line, not the remote traceback
    finally:
        if started:
            ray.shutdown()


def write_features(
    source_path: str | Path,
    output: str | Path,
    *,
    features: Sequence[str] = ("aldmp",),
    engine: str = "local",
    address: str | None = None,
    num_cpus: int | None = None,
    progress: bool = True,
    config_dir: str | Path | None = None,
    torch_threads: int | None = 1,
    workers: int | None = None,
    **source_options: Any,
) -> dict[str, Any]:
    """Stream ``source_path`` through the feature transformers into the Parquet file ``output``.

    Parameters
    ----------
    source_path : path-like
        Long-format Parquet file or folder.
    output : path-like
        Output Parquet file (overwritten).
    features : sequence of str
        Feature types (``configs/features/<name>.yaml``).
    engine : {"local", "ray"}
    address : str, optional
        Ray cluster address (``ray.init(address=...)``); None starts a local instance.
    num_cpus : int, optional
        CPUs of a local Ray instance.
    progress : bool
        A progress bar over the input rows.
    torch_threads : int or None
        Torch's intra-op threads during a local run (restored after it); None leaves them. The
        numba kernels take as many threads as torch has, in each fit thread (``workers``). The
        default 1: the ``workers`` fit threads share the cores instead, and torch's own (OpenMP)
        pool around the kernels only competed for them (``scripts/bench_streaming.py``: 10^5
        trajectories on this 2-core machine, 5,200 trajectories/s with torch's 2 threads,
        31,000 with 1; with 2 fit threads, 2 torch threads cost 20-40 % more CPU, loaded).
    workers : int or None
        Batches fitted at a time by the local engine, each in its own thread (None: the CPUs
        this process may use). Beside the reader and the writer, the fits then use every core
        whenever the reader waits (see :func:`_local_tables`).
    **source_options
        Passed to :class:`~aldmp_torch.datasets.streaming.ParquetTrajectorySource`
        (``batch_trajectories``, ``coords``, ``id_column``, ...).

    Returns
    -------
    dict
        ``n_trajectories``, ``n_invalid``, ``n_rows`` (input samples), ``seconds``,
        ``trajectories_per_s``, ``output``, ``file_problems`` (rows that belong to no
        trajectory, as :class:`~aldmp_torch.errors.TrajectoryProblem` records).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq
    from tqdm.auto import tqdm

    from aldmp_torch.datasets.streaming import ParquetTrajectorySource

    if engine not in ("local", "ray"):
        raise ConfigError(f"engine must be 'local' or 'ray', got {engine!r}")
    if workers is None:  # the CPUs this process may run on
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
        workers = workers or os.cpu_count() or 1
    if int(workers) < 1:
        raise ConfigError(f"workers must be >= 1 or None, got {workers}")
    specs = feature_specs(features, config_dir)
    start = time.perf_counter()
    if torch_threads is not None and int(torch_threads) < 1:
        raise ConfigError(f"torch_threads must be >= 1 or None, got {torch_threads}")
    source = ParquetTrajectorySource(source_path, **source_options)
    threads: Any = contextlib.nullcontext()
    if engine == "local":
        from aldmp_torch.primitives import intra_op_threads

        transformers = build_transformers(specs, len(source.coord_names))
        if "positions_dtype" not in source_options:  # the batches in the fits' dtype: no cast
            source.positions_dtype = _fit_dtype(transformers)
        threads = intra_op_threads(torch_threads)
        tables = _local_tables(source, transformers, int(workers))
    else:  # this process plans and writes; the workers fit (see _ray_tables)
        # workers resolve nothing themselves: the same columns (and dtype) in every unit
        source_args = {**source_options, "path": str(source.path), "coords": source.coord_names}
        tables = _ray_tables(source, source_args, specs, address=address, num_cpus=num_cpus)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    n = n_invalid = 0
    writer = None
    bar = tqdm(total=source.n_rows, unit="rows", disable=not progress, desc="features")
    restore = contextlib.ExitStack()  # torch's thread count, restored however the run ends
    restore.enter_context(threads)
    try:
        pending: list[Any] = []  # batches' tables written together, one row group
        for table in tables:
            if writer is None:
                # dictionary pages only for text: trying them on the float feature columns cost
                # 10x the write (36 vs 3.5 ms for 4096 rows of 60 features)
                text = [f.name for f in table.schema if pa.types.is_string(f.type)]
                writer = pq.ParquetWriter(output, table.schema, use_dictionary=text)
            if pending and not table.schema.equals(pending[0].schema):
                writer.write_table(pa.concat_tables(pending))
                pending = []
            pending.append(table)
            if sum(t.num_rows for t in pending) >= _ROW_GROUP_ROWS:
                writer.write_table(pa.concat_tables(pending))  # chunks kept: no copy
                pending = []
            n += table.num_rows
            n_invalid += table.num_rows - int(np.count_nonzero(table.column("valid")))
            bar.update(int(np.sum(table.column("n_samples"))))
            bar.set_postfix(trajectories=n, refresh=False)
        if pending:
            writer.write_table(pa.concat_tables(pending))  # type: ignore[union-attr]
    finally:
        restore.close()
        bar.close()
        if writer is not None:
            writer.close()
    if writer is None:
        raise DataError(f"{source_path}: no trajectories")
    seconds = time.perf_counter() - start
    return {
        "n_trajectories": n,
        "n_invalid": n_invalid,
        "n_rows": source.n_rows,
        "seconds": seconds,
        "trajectories_per_s": n / seconds if seconds > 0 else float("inf"),
        "output": str(output),
        "file_problems": list(source.file_problems),
    }


# --------------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2 (no usage block)
        _fail(f"{message} (see aldmp-features --help)")


def _fail(message: str) -> NoReturn:
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="aldmp-features",
        description="Features of a long-format Parquet data set (file or folder), streamed in "
        "batches of whole trajectories to a Parquet file: trajectory_id, label, subject, "
        "n_samples, valid, problem, <feature>.<column>...",
    )
    p.add_argument("input", help="long-format .parquet file or folder of them")
    p.add_argument("output", help="output .parquet file (overwritten)")
    p.add_argument(
        "--features",
        nargs="+",
        default=["aldmp"],
        metavar="NAME",
        help="feature types from configs/features/ (default: aldmp)",
    )
    p.add_argument("--engine", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (default: local Ray)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of a local Ray instance")
    p.add_argument(
        "--batch-size", type=int, default=4096, help="trajectories a batch (default 4096)"
    )
    p.add_argument("--coords", nargs="+", default=None, help="coordinate columns (default: all)")
    p.add_argument("--id-column", default="trajectory_id")
    p.add_argument("--time-column", default="t", help="'none' for uniform samples")
    p.add_argument(
        "--dt", type=float, default=None, help="sampling step of data without a time column"
    )
    p.add_argument("--label-column", default="label")
    p.add_argument("--group-column", default="subject")
    p.add_argument("--min-samples", type=int, default=2)
    p.add_argument(
        "--torch-threads",
        type=int,
        default=1,
        help="torch intra-op threads during the run, also the kernels' threads in each fit "
        "thread (default 1: --workers fit threads share the cores)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="batches fitted at a time, one thread each (default: the CPUs this process may use)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


@contextlib.contextmanager
def _quiet_ray_console() -> Iterator[None]:
    """Ray Data's console log silenced for a run of the command line: its execution plans and,
    when a map task fails, the task's remote traceback. Its log files (``ray-data.log`` under the
    Ray session's ``logs`` folder) keep every record; what goes wrong ends the run as one
    ``error:`` line (a project error) or Python's traceback (anything else)."""
    import logging

    try:
        import ray.data  # noqa: F401  (configures its logger on import)
    except ImportError:  # write_features says what to install
        yield
        return
    handlers = [h for h in logging.getLogger("ray.data").handlers if h.get_name() == "console"]
    levels = [h.level for h in handlers]
    for handler in handlers:
        handler.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for handler, level in zip(handlers, levels, strict=True):
            handler.setLevel(level)


def main(argv: Sequence[str] | None = None) -> None:
    """Console script ``aldmp-features``."""
    args = _parser().parse_args(argv)
    time_column = None if str(args.time_column).lower() == "none" else args.time_column
    quiet = _quiet_ray_console() if args.engine == "ray" else contextlib.nullcontext()
    try:
        with quiet:
            summary = write_features(
                args.input,
                args.output,
                features=args.features,
                engine=args.engine,
                address=args.address,
                num_cpus=args.num_cpus,
                progress=not args.no_progress,
                batch_trajectories=args.batch_size,
                coords=args.coords,
                id_column=args.id_column,
                time_column=time_column,
                label_column=args.label_column,
                group_column=args.group_column,
                min_samples=args.min_samples,
                dt=args.dt,
                torch_threads=args.torch_threads,
                workers=args.workers,
            )
    except ALDMPError as exc:
        _fail(str(exc))
    for problem in summary["file_problems"]:
        print(f"warning: {problem.describe()}", file=sys.stderr)
    print(
        f"{summary['n_trajectories']} trajectories ({summary['n_invalid']} invalid) -> "
        f"{summary['output']} in {summary['seconds']:.1f} s "
        f"({summary['trajectories_per_s']:.0f} trajectories/s)"
    )


if __name__ == "__main__":  # pragma: no cover
    main()
