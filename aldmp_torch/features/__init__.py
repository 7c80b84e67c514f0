"""scikit-learn transformers from raw trajectories to AL-DMP, DMP and B-spline features, and
arc-length-resampled views of (multi-joint) trajectories."""

from ._convert import to_padded_batch
from .transformers import NORMALIZATIONS, ALDMPFeatures, BSplineFeatures, DMPFeatures
from .views import ArcLengthResampler, arc_length_resample, body_centred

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
