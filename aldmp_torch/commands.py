"""Argument parsers and console-script entry points of ``aldmp-predict``, ``aldmp-register`` and
``aldmp-export``, importing nothing heavy.

torch, scikit-learn and MLflow take seconds to import. The console scripts point here: the
arguments are parsed first (so ``--help`` and argument errors return at once), and only then is
the command's module imported (:mod:`aldmp_torch.export.predict`, :mod:`aldmp_torch.export.registry`,
:mod:`aldmp_torch.export.standalone`), whose ``main`` builds its parser from the functions below
(one definition of each command line).

This module may import only the standard library and :mod:`aldmp_torch.errors`.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence
from typing import Any

__all__ = [
    "predict_parser",
    "register_parser",
    "export_parser",
    "predict_main",
    "register_main",
    "export_main",
    "configure_logging",
    "StderrHandler",
]

_TRACKING_HELP = "MLflow store (default $MLFLOW_TRACKING_URI, else sqlite:///mlflow.db)"


def _add_verbosity(parser: argparse.ArgumentParser) -> None:
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "-q", "--quiet", action="store_true", help="only warnings and errors on stderr"
    )
    group.add_argument("-v", "--verbose", action="store_true", help="debug messages on stderr")


def predict_parser() -> argparse.ArgumentParser:
    """The command line of ``aldmp-predict``."""
    parser = argparse.ArgumentParser(
        prog="aldmp-predict",
        description="Classify the trajectories of a CSV / Parquet / C3D file with a trained "
        "model (export folder, model folder, models:/name@alias, runs:/<run>/model or run id). "
        "Prints one CSV row per trajectory id (label, valid, problem, one score per class) or "
        "writes them to --output; trajectories that cannot be classified are named on stderr.",
        epilog="examples:\n"
        "  aldmp-predict new.csv --model <run id> --model-name aldmp-linear_svm\n"
        "  aldmp-predict new.csv --model models:/reaching@champion --output labels.csv\n"
        "  aldmp-predict new.csv --model exported/\n"
        "exit status: 0 something was classified, 1 nothing could be, 2 error",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("data", help="CSV / Parquet (long format) or C3D file or folder")
    parser.add_argument("--model", required=True, help="export folder, model folder, URI, run id")
    parser.add_argument("--format", choices=["csv", "parquet", "c3d"], help="default: suffix")
    parser.add_argument("--output", help="write to .csv / .parquet / .json instead of stdout")
    parser.add_argument("--coords", nargs="+", help="file columns for the model's coordinates")
    parser.add_argument("--markers", nargs="+", help="C3D markers (default from the model)")
    parser.add_argument("--units", help="C3D unit (m, cm, mm; default the model's)")
    parser.add_argument("--tracking-uri", help=_TRACKING_HELP)
    parser.add_argument(
        "--model-name",
        default="model",
        help="model name within a run (aldmp-run prints them, e.g. aldmp-linear_svm)",
    )
    _add_verbosity(parser)
    return parser


def register_parser() -> argparse.ArgumentParser:
    """The command line of ``aldmp-register``."""
    parser = argparse.ArgumentParser(
        prog="aldmp-register",
        description="Register a run's trajectory classifier in the MLflow model registry and "
        "set aliases (load it with models:/NAME@ALIAS).",
        epilog="examples:\n"
        "  aldmp-register <run id> --name reaching --model-name aldmp-linear_svm "
        "--alias champion\n"
        "  aldmp-register --name reaching --alias champion --version 2\n"
        "  aldmp-register --name reaching --list",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "source", nargs="?", help="run id, runs:/<run id>/model or models:/<model id>"
    )
    parser.add_argument("--name", required=True, help="registered model name")
    parser.add_argument("--alias", help="alias to set, e.g. champion")
    parser.add_argument("--version", help="with --alias and no source: move the alias here")
    parser.add_argument("--delete-alias", action="store_true", help="remove --alias")
    parser.add_argument("--list", action="store_true", help="list the versions and aliases")
    parser.add_argument(
        "--model-name",
        default="model",
        help="model name within the run (aldmp-run prints them, e.g. aldmp-linear_svm)",
    )
    parser.add_argument("--tracking-uri", help=_TRACKING_HELP)
    _add_verbosity(parser)
    return parser


def export_parser() -> argparse.ArgumentParser:
    """The command line of ``aldmp-export``."""
    parser = argparse.ArgumentParser(
        prog="aldmp-export",
        description="Export a trained trajectory classifier to a folder that needs only numpy "
        "and onnxruntime (ONNX feature extractor + classifier, manifest, aldmp_runtime.py).",
        epilog="examples:\n"
        "  aldmp-export models:/reaching@champion exported/\n"
        "  aldmp-export <run id> exported/ --model-name aldmp-linear_svm --archive\n"
        "  python exported/aldmp_runtime.py exported new.csv",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "model",
        help="model folder, MLflow URI (models:/name@alias, models:/<id>, runs:/<run>/model) "
        "or run id",
    )
    parser.add_argument("output", help="new folder to write")
    parser.add_argument("--archive", action="store_true", help="also write <output>.zip")
    parser.add_argument("--tracking-uri", help=_TRACKING_HELP)
    parser.add_argument("--model-name", default="model", help="model name within a run")
    parser.add_argument(
        "--example", help="CSV/Parquet trajectories for the parity check (default synthetic)"
    )
    _add_verbosity(parser)
    return parser


class StderrHandler(logging.StreamHandler):
    """A stream handler writing to whatever ``sys.stderr`` is when a record is emitted.

    ``logging.StreamHandler()`` keeps the stream it was created with; when a command runs
    several times in one process (tests, notebooks) with ``sys.stderr`` replaced in between,
    that stream may be closed. Used by the console handlers of ``configs/hydra/job_logging``
    and :func:`configure_logging`.
    """

    def __init__(self, stream: Any = None) -> None:  # noqa: ARG002 - dictConfig passes it
        logging.Handler.__init__(self)

    @property
    def stream(self) -> Any:  # type: ignore[override]
        return sys.stderr

    @stream.setter
    def stream(self, value: Any) -> None:
        pass


def configure_logging(quiet: bool = False, verbose: bool = False) -> None:
    """Send the library's log records (logger ``aldmp_torch``) to stderr: INFO and up by
    default, WARNING and up with ``quiet``, DEBUG with ``verbose``.

    Only the package logger is configured (a handler is added once); the root logger and
    other libraries' loggers are left alone (their warnings reach stderr through Python's
    last-resort handler).
    """
    level = logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO
    logger = logging.getLogger("aldmp_torch")
    logger.setLevel(level)
    if not any(getattr(h, "_aldmp_console", False) for h in logger.handlers):
        handler = StderrHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        handler._aldmp_console = True  # type: ignore[attr-defined]
        logger.addHandler(handler)


def _dispatch(parser: argparse.ArgumentParser, module: str, argv: Sequence[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)  # --help and argument errors: before any heavy import
    configure_logging(quiet=args.quiet, verbose=args.verbose)
    logging.getLogger("aldmp_torch.commands").info(
        "%s: loading torch, scikit-learn and MLflow ...", parser.prog
    )
    return int(importlib.import_module(module).main(argv) or 0)


def predict_main(argv: Sequence[str] | None = None) -> int:
    """Console script ``aldmp-predict`` (:func:`aldmp_torch.export.predict.main`)."""
    return _dispatch(predict_parser(), "aldmp_torch.export.predict", argv)


def register_main(argv: Sequence[str] | None = None) -> int:
    """Console script ``aldmp-register`` (:func:`aldmp_torch.export.registry.main`)."""
    return _dispatch(register_parser(), "aldmp_torch.export.registry", argv)


def export_main(argv: Sequence[str] | None = None) -> int:
    """Console script ``aldmp-export`` (:func:`aldmp_torch.export.standalone.main`)."""
    return _dispatch(export_parser(), "aldmp_torch.export.standalone", argv)
