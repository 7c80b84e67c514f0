"""scikit-learn transformers: trajectories -> AL-DMP, DMP or B-spline feature vectors.

Each transformer is a thin shell over the batched torch fits of :mod:`aldmp_torch.primitives`.
``transform(X)`` accepts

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

import dataclasses
import inspect
import warnings
from typing import Any

import numpy as np
import torch
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted
from tqdm.auto import tqdm

from ..errors import ConfigError, InvalidTrajectoryError, ShapeError, TrajectoryProblem
from ..primitives import (
    ALDMPConfig,
    BSplineConfig,
    DMPConfig,
    chord_arc_length,
    default_chunk_size,
    fit_aldmp,
    fit_bspline,
    fit_dmp,
    gaussian_smooth,
)
from ..primitives.aldmp import aldmp_chunk_size
from ..problems import Problem
from ._convert import as_trajectories, to_padded_batch
from .registry import register_feature

__all__ = [
    "ALDMPFeatures",
    "DMPFeatures",
    "BSplineFeatures",
    "NORMALIZATIONS",
    "LENIENT",
    "config_parameters",
]

NORMALIZATIONS = ("none", "translation", "length", "translation+length")
_DTYPES = {"float32": torch.float32, "float64": torch.float64}


def _as_batch(X, dtype, device, time_dtype=None):
    return to_padded_batch(X, dtype=dtype, device=device, time_dtype=time_dtype)


#: Name of the lenient mode (a bad trajectory gives a NaN row and is reported), and its old name.
LENIENT = "skip"
_DEPRECATED_LENIENT = "nan"


def _policy(on_error: str) -> str:
    """``"raise"`` or ``"skip"``; the old name ``"nan"`` of the lenient mode still works."""
    if on_error == _DEPRECATED_LENIENT:
        warnings.warn(
            "on_error='nan' is deprecated; use on_error='skip' (same behaviour: a trajectory that "
            "cannot be fitted gives a NaN row and is reported)",
            FutureWarning,
            stacklevel=4,
        )
        return LENIENT
    if on_error not in ("raise", LENIENT):
        raise ConfigError(f"on_error must be 'raise' or 'skip', got {on_error!r}")
    return on_error


def _extra_names(extra: Any) -> tuple[str, ...]:
    """``extra`` as a tuple of names: one name (``"speed"``) or a sequence of names."""
    if extra is None:
        return ()
    if isinstance(extra, str):
        return (extra,)
    return tuple(str(e) for e in extra)


#: Parameters every transformer has besides those of its fit's config dataclass.
_COMMON_PARAMS: dict[str, Any] = {
    "normalize": "none",
    "extra": (),
    "smoothing": 0.0,
    "dt": 1.0,
    "dtype": "float32",
    "device": "cpu",
    "chunk_size": None,
    "on_error": "raise",
    "progress": False,
}


def config_parameters(config_class: type, **own: Any):
    """Class decorator: the transformer's ``__init__`` takes every field of ``config_class``.

    The parameters are the config dataclass's fields (same names, defaults and order), then
    :data:`_COMMON_PARAMS`, then ``own`` (name -> default). ``__init__`` stores them unchanged
    (scikit-learn's convention) and ``_config()`` builds the dataclass from the same fields, so a
    field added to the config is a transformer parameter (and a Hydra key) without another edit.
    """

    def decorate(cls):
        names = [f.name for f in dataclasses.fields(config_class)]
        defaults = {f.name: f.default for f in dataclasses.fields(config_class)}
        defaults.update(_COMMON_PARAMS)
        defaults.update(own)
        hints = {f.name: f.type for f in dataclasses.fields(config_class)}
        kind = inspect.Parameter.POSITIONAL_OR_KEYWORD
        signature = inspect.Signature(
            [inspect.Parameter("self", kind)]
            + [
                inspect.Parameter(name, kind, default=default, annotation=hints.get(name, "Any"))
                for name, default in defaults.items()
            ]
        )

        def __init__(self, *args, **kwargs):
            bound = signature.bind(self, *args, **kwargs)
            bound.apply_defaults()
            for name, value in list(bound.arguments.items())[1:]:
                setattr(self, name, value)

        __init__.__signature__ = signature
        __init__.__qualname__ = f"{cls.__name__}.__init__"
        __init__.__doc__ = f"Store the parameters unchanged (see :class:`{cls.__name__}`)."
        cls.__init__ = __init__
        cls._config_class = config_class
        cls._config_fields = tuple(names)
        return cls

    return decorate


class _TrajectoryFeatures(TransformerMixin, BaseEstimator):
    """Shared machinery: input conversion, chunking, progress, error policy, feature names."""

    _extras: tuple[str, ...] = ()

    def _check_common(self) -> None:
        if self.dtype not in _DTYPES:
            raise ConfigError(f"dtype must be one of {tuple(_DTYPES)}, got {self.dtype!r}")
        _policy(self.on_error)
        if self.normalize not in NORMALIZATIONS:
            raise ConfigError(f"normalize must be one of {NORMALIZATIONS}, got {self.normalize!r}")
        extra = _extra_names(self.extra)
        unknown = sorted(set(extra) - set(self._extras))
        if unknown:
            raise ConfigError(
                f"unknown extra descriptor(s) {unknown} for {type(self).__name__}; "
                f"allowed: {self._extras}"
            )
        if self.smoothing < 0:
            raise ConfigError(
                "smoothing (Gaussian sigma in percent of the path length) must be >= 0"
            )

    def fit(self, X, y=None):
        """Validate the parameters and record the input dimension; returns ``self``."""
        self._check_common()
        self._config()
        pos, _, _ = _as_batch(as_trajectories(X), _DTYPES[self.dtype], "cpu")
        if pos.shape[0] == 0:
            raise ShapeError("X contains no trajectories")
        if pos.shape[1] == 0:
            raise ShapeError(
                f"X has 0 feature(s) (shape=({pos.shape[0]}, 0)) while a minimum of 1 is "
                "required: every trajectory needs samples"
            )
        if self.on_error == "raise" and not bool(torch.isfinite(pos).all()):
            bad = torch.nonzero(~torch.isfinite(pos).all(-1).all(-1)).flatten().tolist()
            raise InvalidTrajectoryError([Problem.NON_FINITE.at(i, where="positions") for i in bad])
        self.n_dims_ = int(pos.shape[-1])
        return self

    def transform(self, X) -> np.ndarray:
        """Feature vectors of the trajectories in ``X``, shape (n, n_features)."""
        check_is_fitted(self, "n_dims_")
        features, valid, problems = self.extract(X)
        if problems and self.on_error == "raise":
            raise InvalidTrajectoryError(problems)
        if problems:
            warnings.warn(
                f"{len(problems)} trajectories could not be fitted; their feature rows are NaN:\n  "
                + "\n  ".join(p.describe() for p in problems[:10]),
                stacklevel=2,
            )
        return features

    def extract(self, X) -> tuple[np.ndarray, np.ndarray, list[TrajectoryProblem]]:
        """Features, validity mask and problems, never raising on bad trajectories.

        Returns
        -------
        features : ndarray, shape (n, n_features)
            NaN rows for the invalid trajectories.
        valid : ndarray of bool, shape (n,)
        problems : list of TrajectoryProblem
        """
        self._check_common()
        dtype = _DTYPES[self.dtype]
        X = as_trajectories(X)
        # Timestamps stay float64: the fits make them relative to each trajectory's start before
        # the positions' dtype applies (float32 clock times of 1e4-1e9 s lose their steps). The
        # positions go straight to the fit's dtype (no float64 copy of the whole set on the way).
        pos, t, lengths = _as_batch(
            X, self._input_dtype(dtype), self.device, time_dtype=torch.float64
        )
        if hasattr(self, "n_dims_") and pos.shape[-1] != self.n_dims_:
            raise ShapeError(
                f"{type(self).__name__} was fitted on {self.n_dims_}-dimensional trajectories, "
                f"got {pos.shape[-1]} dimensions"
            )
        ids = getattr(X, "ids", None)
        b = pos.shape[0]
        chunk = self._chunk_size(pos)
        rows, valids, problems = [], [], []
        starts = range(0, b, chunk)
        for start in tqdm(
            starts, disable=not self.progress or len(starts) < 2, desc=type(self).__name__
        ):
            sl = slice(start, start + chunk)
            p = pos[sl]
            ln = None if lengths is None else lengths[sl]
            if self.smoothing > 0:
                p = gaussian_smooth(p, self.smoothing, ln)
            feats, ok, probs = self._features(p, None if t is None else t[sl], ln)
            rows.append(feats.to(torch.float64).cpu().numpy())
            valids.append(ok.cpu().numpy())
            for pr in probs:
                index = pr.index + start
                tid = None if ids is None else str(ids[index])
                problems.append(
                    TrajectoryProblem(
                        index, pr.reason, pr.sample, tid, pr.source, pr.row, code=pr.code
                    )
                )
        return np.concatenate(rows), np.concatenate(valids), problems

    def _input_dtype(self, dtype: torch.dtype) -> torch.dtype:
        """The dtype the positions are handed to the fit in (``dtype`` unless overridden)."""
        return dtype

    def input_dtype(self) -> np.dtype:
        """The dtype in which :meth:`extract` hands the positions to the fit.

        Positions in another dtype are cast to it first (rounding to nearest), so a reader that
        delivers them in it (``ParquetTrajectorySource(positions_dtype=...)``) saves that cast
        and gives the same features.
        """
        if self.dtype not in _DTYPES:
            raise ConfigError(f"dtype must be one of {tuple(_DTYPES)}, got {self.dtype!r}")
        return np.dtype(str(self._input_dtype(_DTYPES[self.dtype])).removeprefix("torch."))

    def _chunk_size(self, pos: torch.Tensor) -> int:
        return self.chunk_size or default_chunk_size(pos.device)

    def _config(self):
        """The fit's config dataclass, built from the parameters of the same names."""
        return self._config_class(**{f: getattr(self, f) for f in self._config_fields}).check()

    def _normalized(self, weights, start, length):
        """Apply ``normalize`` to (B, d, N) weights or control points."""
        if self.normalize in ("translation", "translation+length") and self._translates:
            weights = weights - start.unsqueeze(-1)
        if self.normalize in ("length", "translation+length"):
            weights = weights / length.view(-1, 1, 1)
        return weights

    def _assemble(self, weights, blocks: dict) -> torch.Tensor:
        cols = [weights.reshape(weights.shape[0], -1)]
        for name in _extra_names(self.extra):
            block = blocks[name]
            cols.append(block.reshape(block.shape[0], -1))
        return torch.cat(cols, dim=1)

    def get_feature_names_out(self, input_features=None) -> np.ndarray:
        """Names of the output columns, e.g. ``w_d0_00`` ... then the extra descriptors."""
        check_is_fitted(self, "n_dims_")
        d, n = self.n_dims_, self.n_basis
        prefix = self._weight_prefix
        names = [f"{prefix}_d{j}_{i:02d}" for j in range(d) for i in range(n)]
        for name in _extra_names(self.extra):
            if name == "speed":
                names += [f"v_{i:02d}" for i in range(self.n_speed_basis)]
            elif name in ("length", "duration"):
                names.append({"length": "L", "duration": "T"}[name])
            else:
                names += [f"{name}_d{j}" for j in range(d)]
        return np.asarray(names, dtype=object)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.three_d_array = True
        tags.input_tags.allow_nan = False
        tags.requires_fit = True
        return tags


@register_feature
@config_parameters(ALDMPConfig, backend="auto")
class ALDMPFeatures(_TrajectoryFeatures):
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

    _extras = ("speed", "length", "duration", "start", "goal", "displacement")
    _weight_prefix = "w"
    _translates = False

    def _chunk_size(self, pos: torch.Tensor) -> int:
        return self.chunk_size or aldmp_chunk_size(pos, self._config(), self.backend)

    def _graph_core(self):
        """The traceable fit of the feature graph (:class:`~aldmp_torch.features.graph.FeatureGraph`)."""
        from ..primitives.traceable import TraceableALDMP

        want_speed = "speed" in tuple(self.extra or ())
        return TraceableALDMP(self._config(), _DTYPES[self.dtype], want_speed=want_speed)

    def _features(self, pos, t, lengths):
        params = fit_aldmp(
            pos,
            t,
            lengths,
            self._config(),
            dt=self.dt,
            on_error="skip",
            chunk_size=pos.shape[0],
            fit_speed="speed" in _extra_names(self.extra),
            backend=self.backend,
        )
        w = self._normalized(params.weights, params.start, params.length)
        blocks = {
            "speed": params.speed_weights,
            "length": params.length,
            "duration": params.duration,
            "start": params.start,
            "goal": params.goal,
            "displacement": params.goal - params.start,
        }
        return self._assemble(w, blocks), params.valid, params.problems


@register_feature
@config_parameters(DMPConfig)
class DMPFeatures(_TrajectoryFeatures):
    """Standard DMP forcing-term weights (eqs. 1-4, ``tau`` = duration) as features.

    Parameters are those of :class:`ALDMPFeatures` that apply to a time-parametrised DMP:
    the fields of :class:`~aldmp_torch.primitives.DMPConfig` (``n_basis``, ``alpha_z``,
    ``beta_z``, ``alpha_x``, ``scaling``, ``n_resample``, ``regularization``, ``min_samples``),
    ``normalize``, ``extra`` (``"length"``, ``"duration"``, ``"start"``,
    ``"goal"``, ``"displacement"``), ``smoothing``, ``dt``, ``dtype``, ``device``, ``chunk_size``,
    ``on_error``, ``progress``.
    """

    _extras = ("length", "duration", "start", "goal", "displacement")
    _weight_prefix = "w"
    _translates = False

    def _graph_core(self):
        """The traceable fit of the feature graph (:class:`~aldmp_torch.features.graph.FeatureGraph`)."""
        from ..primitives.traceable import TraceableDMP

        return TraceableDMP(self._config(), _DTYPES[self.dtype])

    def _input_dtype(self, dtype: torch.dtype) -> torch.dtype:
        # fit_dmp computes in float64 whatever the input: handing it the float64 data avoids the
        # float32 rounding of the positions, which its second derivatives amplify by 1 / h^2
        # (float32 DMP features of 2e4 samples were 37 % off)
        return torch.float64

    def _features(self, pos, t, lengths):
        params = fit_dmp(
            pos, t, lengths, self._config(), dt=self.dt, on_error="skip", chunk_size=pos.shape[0]
        )
        w = self._normalized(params.weights, params.start, params.length)
        blocks = {
            "length": params.length,
            "duration": params.tau,
            "start": params.start,
            "goal": params.goal,
            "displacement": params.goal - params.start,
        }
        feats = self._assemble(w, blocks).to(_DTYPES[self.dtype])
        return feats, params.valid, params.problems


@register_feature
@config_parameters(BSplineConfig)
class BSplineFeatures(_TrajectoryFeatures):
    """Cubic B-spline control points over normalised time as features.

    Parameters: the fields of :class:`~aldmp_torch.primitives.BSplineConfig` (``n_basis``
    control points per dimension, ``degree``, ``n_resample``, ``regularization``,
    ``min_samples``), ``normalize`` (``"translation"`` subtracts the start point, ``"length"``
    divides by the path length), ``extra`` (``"duration"``, ``"length"``), ``smoothing``, ``dt``,
    ``dtype``, ``device``, ``chunk_size``, ``on_error``, ``progress``.
    """

    _extras = ("duration", "length")
    _weight_prefix = "c"
    _translates = True

    def _graph_core(self):
        """The traceable fit of the feature graph (:class:`~aldmp_torch.features.graph.FeatureGraph`)."""
        from ..primitives.traceable import TraceableBSpline

        return TraceableBSpline(self._config(), _DTYPES[self.dtype])

    def _features(self, pos, t, lengths):
        params = fit_bspline(
            pos, t, lengths, self._config(), dt=self.dt, on_error="skip", chunk_size=pos.shape[0]
        )
        n = (
            lengths
            if lengths is not None
            else torch.full((pos.shape[0],), pos.shape[1], device=pos.device)
        )
        if pos.shape[1] >= 2:
            _, length = chord_arc_length(pos, n)
        else:  # only 0- or 1-sample trajectories: all reported by the fit, no path to measure
            length = torch.full((pos.shape[0],), float("nan"), dtype=pos.dtype, device=pos.device)
        cp = self._normalized(params.control_points, pos[:, 0], length)
        blocks = {"duration": params.duration, "length": length}
        return self._assemble(cp, blocks), params.valid, params.problems
