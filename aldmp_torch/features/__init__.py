"""scikit-learn transformers from raw trajectories to AL-DMP, DMP and B-spline features, and
arc-length-resampled views of (multi-joint) trajectories.

The names below are imported on first use: :mod:`aldmp_torch.features.extraction` (the same
computation without scikit-learn) loads without scikit-learn.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "ALDMPFeatures",
    "ArcLengthResampler",
    "BSplineFeatures",
    "DMPFeatures",
    "NORMALIZATIONS",
    "arc_length_resample",
    "body_centred",
    "to_padded_batch",
]

# public name -> module (relative to this package) that defines it
_LAZY = {
    "ALDMPFeatures": "transformers",
    "BSplineFeatures": "transformers",
    "DMPFeatures": "transformers",
    "NORMALIZATIONS": "transformers",
    "ArcLengthResampler": "views",
    "arc_length_resample": "views",
    "body_centred": "views",
    "to_padded_batch": "_convert",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
