"""scikit-learn transformers from raw trajectories to AL-DMP, DMP and B-spline features."""

from ._convert import to_padded_batch
from .transformers import NORMALIZATIONS, ALDMPFeatures, BSplineFeatures, DMPFeatures

__all__ = ["ALDMPFeatures", "DMPFeatures", "BSplineFeatures", "NORMALIZATIONS", "to_padded_batch"]
