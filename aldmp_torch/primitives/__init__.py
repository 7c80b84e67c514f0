"""Pure-torch mathematics of AL-DMPs, DMPs and B-splines (no scikit-learn, Hydra or MLflow).

Notation and equation numbers follow Gašpar et al., *Skill learning and action recognition by
arc-length dynamic movement primitives*. Shape contract: trajectories are ``positions (B, K, d)``
with optional ``timestamps (B, K)`` and ``lengths (B,)`` for ragged batches; outputs follow the
dtype and device of ``positions``.
"""

from ._batch import chord_arc_length
from ._params import default_chunk_size
from ._threads import intra_op_threads
from .aldmp import ALDMPConfig, ALDMPParams, IllConditionedWarning, amplitude_of, fit_aldmp
from .arclength import arc_length, sample_speed
from .basis import (
    basis_centers,
    basis_widths,
    forcing_term,
    normalized_basis,
    phase_of_fraction,
    speed_profile,
)
from .bspline import BSplineConfig, BSplineParams, bspline_basis, evaluate_bspline, fit_bspline
from .dmp import DMPConfig, DMPParams, fit_dmp
from .rollout import Rollout, aldmp_to_dmp, rollout_aldmp, rollout_dmp
from .smoothing import gaussian_smooth

__all__ = [
    "ALDMPConfig",
    "ALDMPParams",
    "BSplineConfig",
    "BSplineParams",
    "DMPConfig",
    "DMPParams",
    "IllConditionedWarning",
    "Rollout",
    "aldmp_to_dmp",
    "amplitude_of",
    "arc_length",
    "basis_centers",
    "basis_widths",
    "bspline_basis",
    "chord_arc_length",
    "default_chunk_size",
    "evaluate_bspline",
    "fit_aldmp",
    "fit_bspline",
    "fit_dmp",
    "forcing_term",
    "gaussian_smooth",
    "intra_op_threads",
    "kernel_jit",
    "normalized_basis",
    "phase_of_fraction",
    "rollout_aldmp",
    "rollout_dmp",
    "sample_speed",
    "speed_profile",
]


def __getattr__(name: str):
    """``kernel_jit`` on first use: it imports numba (about 1 s), which the primitives load only
    when something compiles a kernel."""
    if name == "kernel_jit":
        from ._spline_kernel import kernel_jit

        return kernel_jit
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
