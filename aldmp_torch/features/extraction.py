"""The feature types' computation, without scikit-learn: trajectories -> AL-DMP, DMP or B-spline
feature vectors.

:class:`ALDMPExtraction`, :class:`DMPExtraction` and :class:`BSplineExtraction` are what the
transformers of :mod:`aldmp_torch.features.transformers` compute: the same parameters (stored
unchanged by ``__init__``), ``fit``, ``transform``, :meth:`FeatureExtraction.extract` and
``get_feature_names_out``. The transformers derive from them and add scikit-learn's estimator
API; a process that only extracts features (a worker of ``aldmp-features``) builds these and
imports no scikit-learn (about 60 MB and 1 s less; :func:`extraction_for`). See the transformers
for the parameters and the accepted inputs.
"""

from __future__ import annotations

import dataclasses
import inspect
import warnings
from typing import Any

import numpy as np
import torch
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

__all__ = [
    "FeatureExtraction",
    "ALDMPExtraction",
    "DMPExtraction",
    "BSplineExtraction",
    "NORMALIZATIONS",
    "LENIENT",
    "config_parameters",
    "extraction_for",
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


class FeatureExtraction:
    """Shared machinery of the feature types: input conversion, chunking, progress, error
    policy, feature names. ``fit`` records the dimension and returns ``self``; ``transform`` and
    :meth:`extract` give the features. The scikit-learn transformers add the estimator API
    (``get_params``, ``clone``, tags) to these classes and nothing to their numbers."""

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

    def _check_fitted(self) -> None:
        if not hasattr(self, "n_dims_"):
            raise ConfigError(
                f"this {type(self).__name__} is not fitted yet: call fit first (it records the "
                "trajectories' dimension)"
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
        self._check_fitted()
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
        self._check_fitted()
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


@config_parameters(ALDMPConfig, backend="auto")
class ALDMPExtraction(FeatureExtraction):
    """The computation of :class:`~aldmp_torch.features.ALDMPFeatures` without scikit-learn
    (its parameters, its numbers; see :class:`FeatureExtraction`)."""

    transformer_name = "ALDMPFeatures"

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


@config_parameters(DMPConfig)
class DMPExtraction(FeatureExtraction):
    """The computation of :class:`~aldmp_torch.features.DMPFeatures` without scikit-learn
    (its parameters, its numbers; see :class:`FeatureExtraction`)."""

    transformer_name = "DMPFeatures"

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


@config_parameters(BSplineConfig)
class BSplineExtraction(FeatureExtraction):
    """The computation of :class:`~aldmp_torch.features.BSplineFeatures` without scikit-learn
    (its parameters, its numbers; see :class:`FeatureExtraction`)."""

    transformer_name = "BSplineFeatures"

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


_EXTRACTIONS = {
    cls.transformer_name: cls for cls in (ALDMPExtraction, DMPExtraction, BSplineExtraction)
}
_TRANSFORMER_MODULES = ("aldmp_torch.features", "aldmp_torch.features.transformers")


def extraction_for(target: str) -> type[FeatureExtraction] | None:
    """The extraction class of a transformer's dotted path (a spec's ``_target_``, e.g.
    ``"aldmp_torch.features.ALDMPFeatures"``), or None for any other target."""
    module, _, name = str(target).rpartition(".")
    return _EXTRACTIONS.get(name) if module in _TRANSFORMER_MODULES else None
