"""The light console-script front doors: help and argument errors before any heavy import."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from aldmp_torch import commands

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "sklearn", "mlflow", "pandas", "numpy", "onnxruntime", "hydra")

_PROBE = """
import sys
from aldmp_torch.commands import {name}_main
try:
    {name}_main({argv!r})
except SystemExit as exc:
    code = exc.code
else:
    code = None
heavy = [m for m in {heavy!r} if m in sys.modules]
print("HEAVY=" + ",".join(heavy))
sys.exit(code)
"""


def _probe(name: str, argv: list[str]) -> subprocess.CompletedProcess:
    code = _PROBE.format(name=name, argv=argv, heavy=HEAVY)
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        timeout=120,
    )


@pytest.mark.parametrize("name", ["predict", "register", "export"])
def test_help_imports_nothing_heavy(name):
    proc = _probe(name, ["--help"])
    assert proc.returncode == 0, proc.stderr
    assert f"aldmp-{name}" in proc.stdout and "examples:" in proc.stdout
    assert "HEAVY=\n" in proc.stdout, proc.stdout


@pytest.mark.parametrize(
    "name, argv",
    [("predict", ["data.csv"]), ("register", ["run"]), ("export", ["only-one-arg"])],
)
def test_argument_errors_exit_2_before_heavy_imports(name, argv):
    proc = _probe(name, argv)
    assert proc.returncode == 2
    assert "error:" in proc.stderr
    assert "HEAVY=\n" in proc.stdout, proc.stdout


def test_the_console_scripts_point_to_the_light_module():
    text = (ROOT / "pyproject.toml").read_text()
    for name in ("predict", "register", "export"):
        assert f'aldmp-{name} = "aldmp_torch.commands:{name}_main"' in text


def test_the_commands_build_their_parsers_here():
    # one definition of each command line: the export modules use these parsers
    from aldmp_torch.export import predict, registry, standalone

    for module, parser in (
        (predict, "predict_parser"),
        (registry, "register_parser"),
        (standalone, "export_parser"),
    ):
        assert parser in Path(module.__file__).read_text()
    args = commands.predict_parser().parse_args(["x.csv", "--model", "m", "-q"])
    assert args.quiet and not args.verbose and args.model_name == "model"


def test_configure_logging_levels():
    import logging

    commands.configure_logging(quiet=True)
    logger = logging.getLogger("aldmp_torch")
    assert logger.level == logging.WARNING
    commands.configure_logging(verbose=True)
    assert logger.level == logging.DEBUG
    commands.configure_logging()
    assert logger.level == logging.INFO
    assert sum(getattr(h, "_aldmp_console", False) for h in logger.handlers) == 1
