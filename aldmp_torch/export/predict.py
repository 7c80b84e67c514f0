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

import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from aldmp_torch.errors import ALDMPError, ConfigError, ModelError, TrajectoryProblem

__all__ = ["load_predictor", "read_trajectories", "predict_file", "main"]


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


def _columns(path: Path, fmt: str) -> list[str] | None:
    if path.is_dir():
        return None
    import pandas as pd

    if fmt == "csv":
        return [str(c) for c in pd.read_csv(path, nrows=0).columns]
    import pyarrow.parquet as pq

    return list(pq.read_schema(path).names)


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
    from aldmp_torch.errors import DataError

    path = Path(path)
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
    problems = list(ts.metadata.get("skipped", []))
    if fmt == "c3d" and ts.dim != len(coord_names):
        raise ModelError(
            f"the C3D markers give {ts.dim} coordinates, the model takes {len(coord_names)}"
        )
    return ts, problems


def predict_file(
    predictor: Any, path: str | Path, **read_options: Any
) -> tuple[Any, list[TrajectoryProblem]]:
    """Predictions (DataFrame, one row per trajectory id) and every problem found."""
    import pandas as pd

    ts, problems = read_trajectories(path, predictor.coord_names, **read_options)
    frames = []
    if ts is not None and len(ts):
        frame = predictor.predict_frame(ts)
        if ts.labels is not None:
            frame.insert(1, "true_label", list(ts.labels))
        frames.append(frame)
        for _, row in frame.iterrows():
            if not row["valid"]:
                problems.append(
                    TrajectoryProblem(None, str(row["problem"]), trajectory_id=row["trajectory_id"])
                )
    unread = [p for p in problems if p.trajectory_id is not None or p.source is not None]
    read_rows = [
        {
            "trajectory_id": p.trajectory_id if p.trajectory_id is not None else f"<{p.source}>",
            "label": None,
            "valid": False,
            "problem": p.describe(),
        }
        for p in unread
        if ts is None or p.trajectory_id not in set(map(str, ts.ids))
    ]
    if read_rows:
        frames.append(pd.DataFrame(read_rows))
    out = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(read_rows)
    return out, problems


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


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``aldmp-predict``; exit 0 when something was classified, 1 when nothing
    could be, 2 on errors (bad model, missing columns, unreadable file)."""
    from aldmp_torch.commands import predict_parser

    parser = predict_parser()
    args = parser.parse_args(argv)
    try:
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
    except ALDMPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    _write(frame, args.output)
    for p in problems:
        print(f"not classified: {p.describe()}", file=sys.stderr)
    n_ok = int(np.asarray(frame["valid"], dtype=bool).sum()) if len(frame) else 0
    print(
        f"{n_ok} of {len(frame)} trajectories classified"
        + (f", written to {args.output}" if args.output else ""),
        file=sys.stderr,
    )
    return 0 if n_ok else 1
