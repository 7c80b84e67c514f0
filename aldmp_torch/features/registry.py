"""The one registry of feature types: a transformer class registers itself where it is defined.

A feature type is a scikit-learn transformer from raw trajectories to feature rows (or a
preprocessing step of such a pipeline). Registering it makes it known by its class name to
everything that stores or ships features: saved models (``TrajectoryClassifier`` specs), the
MLflow flavour and the ONNX export. There is no other list of feature types.

Adding a feature type
---------------------
Write one module in ``aldmp_torch/features/`` (any name not starting with ``_``) that defines
the transformer and decorates it::

    from aldmp_torch.features.registry import register_feature

    @register_feature
    class MyFeatures(TransformerMixin, BaseEstimator):
        ...

and add its config ``configs/features/my.yaml`` (``_target_: aldmp_torch.features.my.MyFeatures``).
The modules of the package are imported on the first lookup, so nothing else needs an edit. A
type that can be exported standalone also has a ``feature_graph()`` method returning a
traceable :class:`torch.nn.Module` ``(positions, timestamps, lengths) -> (features, status)``.
"""

from __future__ import annotations

import importlib
import pkgutil
from typing import TypeVar

from ..errors import ConfigError

__all__ = ["register_feature", "feature_types", "feature_type", "feature_type_name"]

T = TypeVar("T", bound=type)

_TYPES: dict[str, type] = {}
_discovered = False


def register_feature(cls: T) -> T:
    """Class decorator: make ``cls`` a feature type, known by its class name.

    Raises
    ------
    ConfigError
        When another class already holds the name.
    """
    name = cls.__name__
    held = _TYPES.get(name)
    same = held is not None and (held.__module__, held.__qualname__) == (
        cls.__module__,
        cls.__qualname__,
    )
    if held is not None and held is not cls and not same:
        raise ConfigError(
            f"feature type name {name!r} is taken by {held.__module__}.{held.__qualname__}; "
            "give the new transformer another class name"
        )
    _TYPES[name] = cls
    return cls


def _discover() -> None:
    """Import every public module of ``aldmp_torch.features`` once (their decorators run)."""
    global _discovered
    if _discovered:
        return
    package = importlib.import_module(__package__)  # aldmp_torch.features, by name
    for info in pkgutil.iter_modules(package.__path__):
        if not info.name.startswith("_"):
            importlib.import_module(f"{__package__}.{info.name}")
    _discovered = True


def feature_types() -> dict[str, type]:
    """Every registered feature type, ``{class name: class}`` (a copy)."""
    _discover()
    return dict(_TYPES)


def feature_type(name: str) -> type | None:
    """The feature type registered under ``name``, or None."""
    _discover()
    return _TYPES.get(name)


def feature_type_name(transformer: object) -> str | None:
    """The registered name of ``transformer``'s class, or None when it is not registered."""
    cls = type(transformer)
    return cls.__name__ if feature_type(cls.__name__) is cls else None
