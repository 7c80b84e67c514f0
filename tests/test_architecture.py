"""The import graph keeps the documented layering (docs/architecture.md, issue 10).

Read from the source with :mod:`ast` (every import counts, also those inside functions): no
subpackage imports another subpackage's private (underscore) modules or names, the standalone
runtime imports nothing of the package but its exception, and there are no import cycles
(:data:`KNOWN_CYCLES` would list an accepted one with its owner; it is empty).
"""

from __future__ import annotations

import ast
from pathlib import Path

import aldmp_torch

ROOT = Path(aldmp_torch.__file__).parent

#: Cycles still present, each owned by another area (remove an entry when it is fixed). None
#: today: a new cycle fails the test, and an entry here needs the lead's consent.
KNOWN_CYCLES: set[frozenset[str]] = set()


def _modules() -> dict[str, Path]:
    out = {}
    for f in ROOT.rglob("*.py"):
        parts = list(f.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


MODULES = _modules()


def _imports(mod: str) -> list[tuple[str, str | None]]:
    """(imported module, imported name or None) of every import in ``mod``."""
    f = MODULES[mod]
    found = []
    for node in ast.walk(ast.parse(f.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = mod.split(".") if f.name == "__init__.py" else mod.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                src = ".".join(base + ([node.module] if node.module else []))
            else:
                src = node.module or ""
            if src.startswith("aldmp_torch"):
                for alias in node.names:
                    full = f"{src}.{alias.name}"
                    found.append((full, None) if full in MODULES else (src, alias.name))
        elif isinstance(node, ast.Import):
            found += [(a.name, None) for a in node.names if a.name.startswith("aldmp_torch")]
    return found


def _subpackage(mod: str) -> str:
    parts = mod.split(".")
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and mod in _packages()) else ""


def _packages() -> set[str]:
    return {m for m, f in MODULES.items() if f.name == "__init__.py"}


def test_no_subpackage_imports_another_ones_private_names():
    bad = []
    for mod in MODULES:
        here = _subpackage(mod)
        for target, name in _imports(mod):
            there = _subpackage(target)
            if not there or there == here:  # same subpackage, or the package root's helpers
                continue
            private_module = any(p.startswith("_") for p in target.split(".")[2:])
            if private_module or (name is not None and name.startswith("_")):
                bad.append(f"{mod} imports {target}{'.' + name if name else ''}")
    assert not bad, "\n".join(bad)


def test_the_runtime_is_a_leaf():
    imported = {t for t, _ in _imports("aldmp_torch.export.runtime")}
    assert imported <= {"aldmp_torch.errors"}, imported


def test_no_import_cycles():
    edges = {m: {t for t, _ in _imports(m) if t in MODULES} for m in MODULES}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.add(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(frozenset(component))

    for v in sorted(MODULES):
        if v not in index:
            visit(v)
    unexpected = [sorted(c) for c in cycles if c not in KNOWN_CYCLES]
    assert not unexpected, unexpected


def test_layers_point_one_way():
    """primitives import nothing above them; features not recognition/export/cli/tracking;
    recognition not export.mlflow_model/cli/tracking (the experiment returns models)."""
    above = {
        "primitives": (
            "features",
            "datasets",
            "recognition",
            "skills",
            "export",
            "tracking",
            "cli",
        ),
        "features": ("recognition", "skills", "export", "tracking", "cli"),
        "recognition": ("export.mlflow_model", "export.registry", "tracking", "cli"),
    }
    bad = []
    for mod in MODULES:
        here = _subpackage(mod)
        for target, _ in _imports(mod):
            for forbidden in above.get(here, ()):
                if target == f"aldmp_torch.{forbidden}" or target.startswith(
                    f"aldmp_torch.{forbidden}."
                ):
                    bad.append(f"{mod} imports {target}")
    assert not bad, "\n".join(bad)
