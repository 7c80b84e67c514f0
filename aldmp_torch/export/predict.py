"""``aldmp-predict``: classify the trajectories of a CSV / Parquet / C3D file.

The model is an export folder (``aldmp-export``: numpy + onnxruntime), a saved model folder, an
MLflow URI (``models:/name@alias``, ``models:/<model id>``, ``runs:/<run id>/model``) or a run
id. Output: one row per trajectory id, ``trajectory_id, label, valid, problem`` and one
``proba.<class>`` or ``decision.<class>`` column per class (plus ``true_label`` when the file
has labels), printed as CSV or written to ``--output`` (``.csv``, ``.parquet``, ``.json``).
Bad trajectories in the file (NaN samples, non-increasing time, too short, degenerate paths)
are reported by id on stderr and in the ``problem`` column; the rest are still classified::

    aldmp-predict recordings.csv --model models:/reach-classifier@champion
    aldmp-predict session.parquet --model exported_model/ --output predictions.csv
    aldmp-predict trials/ --format c3d --model <run id> --markers RFIN
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from aldmp_torch.errors import ALDMPError, ConfigError, DataError, ModelError, TrajectoryProblem

__all__ = ["load_predictor", "read_trajectories", "predict_file", "main"]

log = logging.getLogger(__name__)


class _ExportPredictor:
    """Adapter of an export folder (runtime) to the interface used here."""

    def __init__(self, path: Path):
        from aldmp_torch.export.runtime import load

        self.runtime = load(path)
        self.coord_names = list(self.runtime.coord_names)
        self.units = self.runtime.manifest["input"].get("units")

    def predict_frame(self, ts: Any) -> Any:
        import pandas as pd

        times = list(ts.sample_times()) if ts.has_timestamps or ts.dt else None
        result = self.runtime.predict(list(ts.positions), times, list(ts.ids))
        return pd.DataFrame(result.rows())


class _ModelPredictor:
    def __init__(self, model: Any):
        self.model = model
        self.coord_names = list(model.coord_names_)
        self.units = model.input_units_

    def predict_frame(self, ts: Any) -> Any:
        # a set without timestamps (no time column): the features' step dt applies
        return self.model.predict_trajectories(ts).to_frame()


def load_predictor(
    source: str, *, tracking_uri: str | None = None, model_name: str = "model"
) -> Any:
    """An object with ``coord_names``, ``units`` and ``predict_frame(TrajectorySet)``.

    Raises
    ------
    ModelError
        Unknown source, tampered export or model.
    """
    from aldmp_torch.export.runtime import MANIFEST

    path = Path(source)
    if path.is_dir() and (path / MANIFEST).is_file():
        return _ExportPredictor(path)
    if path.is_file() and path.suffix == ".zip":
        return _ExportPredictor(path)
    from aldmp_torch.export.mlflow_model import load_model, resolve_model_uri

    if path.exists():
        return _ModelPredictor(load_model(path))
    uri = resolve_model_uri(source, tracking_uri=tracking_uri, name=model_name)
    return _ModelPredictor(load_model(uri, tracking_uri=tracking_uri))


def _file_format(path: Path, fmt: str | None) -> str:
    if fmt:
        return fmt
    if path.is_dir():
        if any(path.rglob("*.c3d")):
            return "c3d"
        return "csv" if any(path.glob("*.csv")) else "parquet"
    suffix = path.suffix.lower()
    if suffix == ".c3d":
        return "c3d"
    if suffix in (".parquet", ".pq"):
        return "parquet"
    return "csv"


def _unreadable(path: Path, fmt: str, exc: BaseException) -> DataError:
    """The one message for a data file that cannot be read at all (exception -> DataError)."""
    if isinstance(exc, FileNotFoundError):
        return DataError(f"{path}: no such file or folder")
    if isinstance(exc, IsADirectoryError | PermissionError):
        return DataError(f"{path}: cannot be read ({exc.strerror or exc})")
    if isinstance(exc, UnicodeDecodeError):
        return DataError(
            f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}): "
            "a binary file, or a CSV saved in another encoding; save it as UTF-8 CSV or give a "
            "Parquet file"
        )
    if fmt == "parquet":
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return DataError(
            f"{path}: not a readable Parquet file ({first}); it is truncated, damaged or not "
            "Parquet (write it again, or give --format csv for a CSV file)"
        )
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return DataError(f"{path}: cannot be read as CSV ({first})")


def _read_errors() -> tuple[type[BaseException], ...]:
    """Exceptions of the file readers that mean "this file cannot be read"."""
    import pandas as pd

    errors: list[type[BaseException]] = [
        OSError,
        UnicodeDecodeError,
        pd.errors.ParserError,
        pd.errors.EmptyDataError,
    ]
    try:
        import pyarrow as pa

        errors.append(pa.ArrowException)
    except ImportError:  # pragma: no cover - pyarrow is a dependency
        pass
    return tuple(errors)


def _check_readable(path: Path) -> None:
    if not path.exists():
        raise DataError(f"{path}: no such file or folder")
    if path.is_file() and path.stat().st_size == 0:
        raise DataError(f"{path}: the file is empty (0 bytes)")


def _columns(path: Path, fmt: str) -> list[str] | None:
    if path.is_dir():
        return None
    import pandas as pd

    try:
        if fmt == "csv":
            return [str(c) for c in pd.read_csv(path, nrows=0, encoding="utf-8").columns]
        import pyarrow.parquet as pq

        return list(pq.read_schema(path).names)
    except pd.errors.EmptyDataError:
        raise DataError(f"{path}: no header line (the file holds only blank lines)") from None
    except _read_errors() as exc:
        raise _unreadable(path, fmt, exc) from None


def read_trajectories(
    path: str | Path,
    coord_names: Sequence[str],
    *,
    fmt: str | None = None,
    coords: Sequence[str] | None = None,
    markers: Sequence[str] | None = None,
    units: str | None = None,
) -> tuple[Any, list[TrajectoryProblem]]:
    """Read a file with the model's coordinates; bad trajectories are returned as problems.

    Parameters
    ----------
    path : path-like
        CSV / Parquet in the long format (``trajectory_id``, ``t``, coordinates) or C3D
        file(s).
    coord_names : sequence of str
        The model's coordinates (columns looked for in the file, in this order).
    fmt : {"csv", "parquet", "c3d"}, optional
        Default from the suffix.
    coords : sequence of str, optional
        File columns to use instead of ``coord_names`` (same order as the model's).
    markers : sequence of str, optional
        C3D markers (default: derived from ``coord_names`` such as ``RFIN_x``).
    units : str, optional
        C3D output unit (default the model's input unit, else metres).

    Returns
    -------
    TrajectorySet (None when nothing could be read), list of TrajectoryProblem

    Raises
    ------
    ModelError
        When the file lacks the model's coordinates.
    """
    from aldmp_torch.datasets import load_c3d, load_long

    path = Path(path)
    _check_readable(path)
    fmt = _file_format(path, fmt)
    columns = list(coords) if coords else list(coord_names)
    has_time = True
    if len(columns) != len(coord_names):
        raise ModelError(
            f"--coords gives {len(columns)} columns, the model takes {len(coord_names)} "
            f"({', '.join(coord_names)})"
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the skipped trajectories are reported below
        try:
            if fmt == "c3d":
                if markers is None:
                    markers = list(dict.fromkeys(c.rsplit("_", 1)[0] for c in coord_names))
                unit = units if isinstance(units, str) else "m"
                ts = load_c3d(path, markers=markers, units=unit, on_error="skip")
            elif fmt in ("csv", "parquet"):
                header = _columns(path, fmt)
                if header is not None:
                    missing = [c for c in ["trajectory_id", *columns] if c not in header]
                    if missing:
                        raise ModelError(
                            f"{path}: no column(s) {missing}; the model needs 'trajectory_id', "
                            f"optionally 't', and the coordinates {columns} (the file has "
                            f"{header}); map other column names with --coords"
                        )
                has_time = header is None or "t" in header
                ts = load_long(
                    path,
                    coords=columns,
                    time_column="t" if has_time else None,
                    file_format=fmt,
                    query_columns=None,
                    group_column=None,
                    on_error="skip",
                )
            else:
                raise ConfigError(f"unknown format {fmt!r}; use csv, parquet or c3d")
        except DataError as exc:
            if exc.problems and "nothing left" in str(exc):
                return None, list(exc.problems)
            raise
        except _read_errors() as exc:
            raise _unreadable(path, fmt, exc) from None
    problems = list(ts.metadata.get("skipped", []))
    if fmt == "c3d" and ts.dim != len(coord_names):
        raise ModelError(
            f"the C3D markers give {ts.dim} coordinates, the model takes {len(coord_names)}"
        )
    return ts, problems


def _integral_labels(labels: Any) -> list[Any]:
    """Labels as read from a file, with whole-number floats as integers (a numeric label column
    read as float would print ``0.0`` next to a predicted ``0``)."""
    values = np.asarray(labels)
    if (
        values.dtype.kind == "f"
        and np.isfinite(values).all()
        and (values == np.round(values)).all()
    ):
        return values.astype(np.int64).tolist()
    return list(labels)


def predict_file(
    predictor: Any, path: str | Path, **read_options: Any
) -> tuple[Any, list[TrajectoryProblem]]:
    """Predictions and every problem found.

    Returns
    -------
    frame : DataFrame
        Exactly one row per trajectory id of the file: the classified ones, then those that
        could not be read or fitted (``valid`` False, every problem of the trajectory in
        ``problem``, joined by ``"; "``).
    problems : list of TrajectoryProblem
        Every problem, also several of one trajectory and those of the file itself (no id).
    """
    import pandas as pd

    log.info("reading %s ...", path)
    ts, problems = read_trajectories(path, predictor.coord_names, **read_options)
    nothing = ts is None or not len(ts)
    unreadable = all(str(p.reason).startswith("cannot read") for p in problems)
    if nothing and (
        not any(p.trajectory_id is not None for p in problems)
        or (Path(path).is_file() and problems and unreadable)
    ):
        # nothing read and no trajectory to report (or one file that cannot be read at all,
        # such as a damaged C3D file): the file itself is the problem
        raise DataError(
            "; ".join(p.describe() for p in problems) or f"{path}: no trajectories in the file"
        )
    frames = []
    done: set[str] = set()
    if ts is not None and len(ts):
        log.info("classifying %d trajectories ...", len(ts))
        frame = predictor.predict_frame(ts)
        if ts.labels is not None:
            frame.insert(1, "true_label", _integral_labels(ts.labels))
        frame = frame.drop_duplicates("trajectory_id", keep="first")
        frames.append(frame)
        done = set(map(str, frame["trajectory_id"]))
        for _, row in frame.iterrows():
            if not row["valid"]:
                problems.append(
                    TrajectoryProblem(None, str(row["problem"]), trajectory_id=row["trajectory_id"])
                )
    by_id: dict[str, list[TrajectoryProblem]] = {}
    for p in problems:  # trajectories left out while reading: one row each
        if p.trajectory_id is not None and str(p.trajectory_id) not in done:
            by_id.setdefault(str(p.trajectory_id), []).append(p)
    read_rows = [
        {
            "trajectory_id": tid,
            "label": None,
            "valid": False,
            "problem": "; ".join(dict.fromkeys(p.describe() for p in found)),
        }
        for tid, found in by_id.items()
    ]
    if read_rows:
        frames.append(pd.DataFrame(read_rows))
    if not frames:
        return pd.DataFrame(columns=["trajectory_id", "label", "valid", "problem"]), problems
    out = pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]
    return out.reset_index(drop=True), problems


def _check_output(output: str | None) -> None:
    """Refuse an ``--output`` that cannot be written before any work is done."""
    if output is None:
        return
    path = Path(output)
    if path.is_dir():
        raise DataError(
            f"--output {output}: is a folder; give a file name ending in .csv, .parquet or .json"
        )
    if not path.parent.is_dir():
        raise DataError(f"--output {output}: the folder {path.parent} does not exist")


def _write(frame: Any, output: str | None) -> None:
    if output is None:
        frame.to_csv(sys.stdout, index=False)
        return
    path = Path(output)
    if path.suffix == ".parquet":
        frame.to_parquet(path, index=False)
    elif path.suffix == ".json":
        frame.to_json(path, orient="records", indent=1)
    else:
        frame.to_csv(path, index=False)


def _from_onnxruntime(exc: BaseException) -> bool:
    """Whether ``exc`` is onnxruntime's (its type, or raised inside its Python layer)."""
    import traceback

    if type(exc).__module__.startswith("onnxruntime"):
        return True
    frames = traceback.extract_tb(exc.__traceback__)
    return bool(frames) and f"{os.sep}onnxruntime{os.sep}" in frames[-1].filename


@contextlib.contextmanager
def _model_errors(model: str) -> Iterator[None]:
    """onnxruntime's own errors (a damaged or swapped graph that passed the manifest's checks)
    as one :class:`ModelError` naming the model."""
    try:
        yield
    except ALDMPError:
        raise
    except Exception as exc:
        if not _from_onnxruntime(exc):
            raise
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(
            f"model {model}: onnxruntime cannot run it ({first}); the export is damaged or its "
            "files do not belong together: export the model again"
        ) from None


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``aldmp-predict``; exit 0 when something was classified, 1 when nothing
    could be, 2 on errors (bad model, missing columns, unreadable file)."""
    from aldmp_torch.commands import predict_parser

    parser = predict_parser()
    args = parser.parse_args(argv)
    try:
        _check_output(args.output)
        uri = args.tracking_uri or os.environ.get("MLFLOW_TRACKING_URI") or ""
        if not Path(args.model).exists() and uri.split(":", 1)[0].lower() in ("http", "https"):
            from aldmp_torch.tracking import check_server

            check_server(uri)  # in seconds, before the model code and MLflow are imported
        log.info("loading the model %s ...", args.model)
        with _model_errors(args.model):
            predictor = load_predictor(
                args.model, tracking_uri=args.tracking_uri, model_name=args.model_name
            )
            frame, problems = predict_file(
                predictor,
                args.data,
                fmt=args.format,
                coords=args.coords,
                markers=args.markers,
                units=args.units or predictor.units,
            )
        try:
            _write(frame, args.output)
        except OSError as exc:
            raise DataError(f"--output {args.output}: cannot be written ({exc})") from None
    except ALDMPError as exc:
        print(f"error: {str(exc).strip()}", file=sys.stderr)
        return 2
    for p in problems:
        print(f"not classified: {p.describe()}", file=sys.stderr)
    n_ok = int(np.asarray(frame["valid"], dtype=bool).sum()) if len(frame) else 0
    print(
        f"{n_ok} of {len(frame)} trajectories classified"
        + (f", written to {args.output}" if args.output else ""),
        file=sys.stderr,
    )
    return 0 if n_ok else 1
