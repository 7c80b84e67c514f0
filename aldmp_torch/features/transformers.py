"""scikit-learn transformers: trajectories -> AL-DMP, DMP or B-spline feature vectors.

Each transformer is a thin shell over the batched torch fits of :mod:`aldmp_torch.primitives`:
its computation is the class of :mod:`aldmp_torch.features.extraction` it derives from, to which
it adds scikit-learn's estimator API. ``transform(X)`` accepts

- a list of ``(T_i, d)`` arrays or tensors (ragged, uniformly sampled with step ``dt``),
- one ``(n, T, d)`` array of equal-length trajectories (no Python loop over trajectories),
- a ``(n, T)`` array, read as ``n`` one-dimensional trajectories,
- a :class:`~aldmp_torch.datasets.TrajectorySet` (its timestamps are used; a set without
  timestamps is uniformly sampled with the set's ``dt``, else the transformer's ``dt``),
- a long-format pandas DataFrame (``trajectory_id``, optional ``t``, numeric coordinate columns;
  one feature row per id, in order of first appearance),

and returns an ``(n, n_features)`` float64 array: the forcing-term weights flattened per dimension
(``d * N`` columns: all N weights of dimension 0, then dimension 1, ...), followed by the optional
``extra`` descriptors.
"""

from __future__ import annotations

from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted

from .extraction import (
    LENIENT,
    NORMALIZATIONS,
    ALDMPExtraction,
    BSplineExtraction,
    DMPExtraction,
    config_parameters,
)
from .registry import register_feature

__all__ = [
    "ALDMPFeatures",
    "DMPFeatures",
    "BSplineFeatures",
    "NORMALIZATIONS",
    "LENIENT",
    "config_parameters",
]


class _Estimator(TransformerMixin, BaseEstimator):
    """scikit-learn's side of a feature transformer: its fitted check and its tags."""

    def _check_fitted(self) -> None:
        check_is_fitted(self, "n_dims_")

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.three_d_array = True
        tags.input_tags.allow_nan = False
        tags.requires_fit = True
        return tags


@register_feature
class ALDMPFeatures(_Estimator, ALDMPExtraction):
    """AL-DMP forcing-term weights (eqs. 20-24) as features: invariant to the speed of execution.

    Parameters
    ----------
    n_basis : int
        N, basis functions of the forcing term (weights per dimension).
    n_speed_basis : int
        M, basis functions of the speed profile (used by ``extra=("speed",)``).
    alpha_z, beta_z, alpha_x : float
        AL-DMP constants (``beta_z=None`` means ``alpha_z / 4``).
    scaling : {"length", "goal", "none"}
        Forcing-term amplitude (see :class:`~aldmp_torch.primitives.ALDMPConfig`); ``"goal"`` is the
        paper's ``g - y0`` and fails on trajectories that end where they start in a coordinate.
    method : {"uniform", "adaptive"}
        Arc-length derivatives by uniform resampling (fast) or by the paper's eq. (20).
    delta : float
        Arc-length step of eq. (20) as a fraction of L (adaptive method).
    n_resample : int or None
        Resampling size of the uniform method.
    interpolation : {"spline", "hermite", "penalized"}
        Curve over arc length of the uniform method: C2 cubic spline or C1 Hermite through the
        thinned samples, or the penalised least-squares spline through all of them, which
        averages the noise (see :class:`~aldmp_torch.primitives.ALDMPConfig`).
    spline_intervals, spline_bandwidth : int or None, float
        Knot intervals and smoothing bandwidth (fraction of L) of ``interpolation="penalized"``.
    min_step : float or None
        Thinning step of the uniform method, a fraction of L (None: half the resampling step;
        0: no thinning).
    regularization : float
        Relative ridge term of the least-squares fits.
    stationary_threshold : float
        Chords shorter than this fraction of the mean chord are stationary (skipped).
    min_samples : int
        Trajectories with fewer (moving) samples are reported as invalid.
    normalize : {"none", "translation", "length", "translation+length"}
        ``"length"`` divides the weights by L. AL-DMP weights are translation invariant by
        construction, so ``"translation"`` changes nothing for them.
    extra : str or sequence of str
        Descriptors appended after the weights (one name or several): ``"speed"`` (v, M values), ``"length"`` (L),
        ``"duration"`` (T), ``"start"`` (y0), ``"goal"`` (g), ``"displacement"`` (g - y0).
    smoothing : float
        Gaussian smoothing of the input along arc length, sigma in percent of the path length
        (0: none); speed invariant (see :func:`~aldmp_torch.primitives.gaussian_smooth`).
    dt : float
        Sampling step of inputs without timestamps.
    dtype : {"float32", "float64"}
        Precision of the computation.
    device : str
        Torch device of the computation ("cpu", "cuda", ...).
    chunk_size : int or None
        Trajectories per batch (bounds memory; default 2048 for the torch code on CPU, 65536
        with the fused CPU kernel; :func:`~aldmp_torch.primitives.aldmp.aldmp_chunk_size`).
    backend : {"auto", "torch", "numba"}
        Implementation of the uniform method (see :func:`~aldmp_torch.primitives.fit_aldmp`):
        ``"auto"`` runs the fused numba kernel on CPUs and torch elsewhere.
    on_error : {"raise", "skip"}
        Bad trajectories raise :class:`InvalidTrajectoryError`, or (``"skip"``) give NaN rows
        and a warning naming them; ``fit`` then accepts data with bad trajectories too. The old
        name ``"nan"`` of ``"skip"`` is deprecated.
    progress : bool
        Show a progress bar over chunks.

    The parameters of the fit (``n_basis`` ... ``min_samples``) are the fields of
    :class:`~aldmp_torch.primitives.ALDMPConfig`, derived from it (:func:`config_parameters`).
    """


@register_feature
class DMPFeatures(_Estimator, DMPExtraction):
    """Standard DMP forcing-term weights (eqs. 1-4, ``tau`` = duration) as features.

    Parameters are those of :class:`ALDMPFeatures` that apply to a time-parametrised DMP:
    the fields of :class:`~aldmp_torch.primitives.DMPConfig` (``n_basis``, ``alpha_z``,
    ``beta_z``, ``alpha_x``, ``scaling``, ``n_resample``, ``regularization``, ``min_samples``),
    ``normalize``, ``extra`` (``"length"``, ``"duration"``, ``"start"``,
    ``"goal"``, ``"displacement"``), ``smoothing``, ``dt``, ``dtype``, ``device``, ``chunk_size``,
    ``on_error``, ``progress``.
    """


@register_feature
class BSplineFeatures(_Estimator, BSplineExtraction):
    """Cubic B-spline control points over normalised time as features.

    Parameters: the fields of :class:`~aldmp_torch.primitives.BSplineConfig` (``n_basis``
    control points per dimension, ``degree``, ``n_resample``, ``regularization``,
    ``min_samples``), ``normalize`` (``"translation"`` subtracts the start point, ``"length"``
    divides by the path length), ``extra`` (``"duration"``, ``"length"``), ``smoothing``, ``dt``,
    ``dtype``, ``device``, ``chunk_size``, ``on_error``, ``progress``.
    """
