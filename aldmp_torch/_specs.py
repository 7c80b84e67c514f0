"""Build objects from plain config specs (``{"_target_": "module.attr", ...}``) without Hydra.

The experiment functions take plain dicts; this is their small, Hydra-free counterpart of
``hydra.utils.instantiate``, shared by :mod:`aldmp_torch.recognition.experiment` and
:mod:`aldmp_torch.skills.experiment`.
"""

from __future__ import annotations

import functools
import importlib
import inspect
from collections.abc import Mapping
from typing import Any

from aldmp_torch.errors import ConfigError

__all__ = ["build", "import_target", "is_spec"]


def import_target(path: str, where: str) -> Any:
    module_name, _, attr = str(path).rpartition(".")
    if not module_name:
        raise ConfigError(f"{where}._target_={path!r} must be a dotted path such as 'pkg.mod.Name'")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(
            f"{where}._target_={path!r}: cannot import {module_name!r} ({exc})"
        ) from exc
    try:
        return getattr(module, attr)
    except AttributeError:
        raise ConfigError(
            f"{where}._target_={path!r}: module {module_name!r} has no attribute {attr!r}"
        ) from None


def is_spec(value: Any) -> bool:
    return isinstance(value, Mapping) and "_target_" in value


def build(spec: Mapping[str, Any], *args: Any, where: str = "config", **extra: Any) -> Any:
    """Call the ``_target_`` of a config spec with its keys as keyword arguments.

    A small, Hydra-free counterpart of ``hydra.utils.instantiate`` for plain dicts: nested specs
    are built first, ``_partial_: true`` returns a :func:`functools.partial`, ``_args_`` gives
    positional arguments, other keys wrapped in underscores (``_convert_``, ``_recursive_``)
    are ignored. ``args`` come before ``_args_``; ``extra`` keywords override the spec's.

    Raises
    ------
    ConfigError
        Missing or unimportable ``_target_``, or keywords the target does not accept (the
        message lists the accepted ones).
    """
    if not is_spec(spec):
        raise ConfigError(f"{where} must be a mapping with a '_target_' key, got {spec!r}")
    target = import_target(spec["_target_"], where)
    kwargs: dict[str, Any] = {}
    for key, value in spec.items():
        if key.startswith("_") and key.endswith("_"):
            continue
        kwargs[key] = _build_value(value, f"{where}.{key}")
    kwargs.update(extra)
    positional = [*args, *[_build_value(v, f"{where}._args_") for v in spec.get("_args_", [])]]
    try:
        signature = inspect.signature(target)
    except (TypeError, ValueError):
        signature = None
    if signature is not None:
        try:
            signature.bind_partial(*positional, **kwargs)
        except TypeError as exc:
            accepted = [
                p.name
                for p in signature.parameters.values()
                if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
            ]
            raise ConfigError(
                f"{where}: {spec['_target_']} does not accept these arguments ({exc}); "
                f"accepted: {', '.join(accepted)}"
            ) from None
    if spec.get("_partial_", False):
        return functools.partial(target, *positional, **kwargs)
    return target(*positional, **kwargs)


def _build_value(value: Any, where: str) -> Any:
    if is_spec(value):
        return build(value, where=where)
    if isinstance(value, list):
        return [_build_value(v, where) for v in value]
    return value
