"""Peer methods a user would choose instead of AL-DMP features, on the same raw trajectories.

:class:`DTW1NNClassifier` (1-nearest neighbour under dynamic time warping, aeon or tslearn) and
:class:`MiniRocketClassifier` (random convolutional kernels + ridge classifier, aeon) take what
the feature transformers take: a list of ``(T_i, d)`` arrays of differing lengths (or one
``(n, T, d)`` array, or a ``TrajectorySet``), and follow the scikit-learn classifier contract
(``fit(X, y)``, ``predict(X)``, ``score``, ``classes_``), so the experiment runs them on the same
splits as the feature pipelines. aeon and tslearn are optional dependencies, imported inside
``fit`` (each costs a few seconds); without them ``fit`` raises :class:`ConfigError` naming the
package to install.

Ragged input
------------
DTW aligns sequences of different lengths by itself: trajectories are compared as they are (or
resampled to ``resample`` samples if given). MiniRocket needs one length: each trajectory is
resampled linearly in time to a common length (``ragged="resample"``, which also removes global
speed differences between trajectories) or padded with its last sample (``ragged="pad"``,
which keeps them).

Both record ``fit_time_`` and ``predict_time_`` (seconds of the last ``predict``).
"""

from __future__ import annotations

import importlib.util
import time
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted
from tqdm.auto import tqdm

from aldmp_torch.errors import (
    ConfigError,
    DataError,
    InvalidTrajectoryError,
    TrajectoryProblem,
    check_on_error,
)

__all__ = [
    "DTW1NNClassifier",
    "MiniRocketClassifier",
    "as_trajectory_list",
    "check_trajectories",
    "normalize_trajectories",
    "to_fixed_length",
]

_NORMALIZE = ("none", "start", "zscore")


# --------------------------------------------------------------------------------------------
# pure helpers on lists of (T_i, d) arrays
# --------------------------------------------------------------------------------------------


def as_trajectory_list(X: Any) -> list[np.ndarray]:
    """Convert the accepted inputs to a list of float64 arrays ``(T_i, d)``.

    Parameters
    ----------
    X : list of array-like (T_i, d) or (T_i,), array (n, T, d), or an object with ``positions``
        (a ``TrajectorySet``). Torch tensors are moved to the CPU.

    Returns
    -------
    list of ndarray, each (T_i, d); 1-D trajectories become (T_i, 1)
    """
    if hasattr(X, "positions") and not isinstance(X, np.ndarray):
        X = X.positions
    if hasattr(X, "detach") and hasattr(X, "cpu"):
        X = X.detach().cpu().numpy()
    if isinstance(X, np.ndarray):
        if X.ndim != 3:
            raise DataError(
                f"a trajectory array must be 3-D (n, T, d), got shape {X.shape}; pass a list of "
                "(T_i, d) arrays for trajectories of different lengths"
            )
        return [np.asarray(x, dtype=np.float64) for x in X]
    if isinstance(X, str) or not isinstance(X, Sequence | list | tuple):
        raise DataError(
            f"expected a list of (T_i, d) trajectories, an (n, T, d) array or a TrajectorySet, "
            f"got {type(X).__name__}"
        )
    out = []
    for x in X:
        if hasattr(x, "detach") and hasattr(x, "cpu"):
            x = x.detach().cpu().numpy()
        arr = np.asarray(x, dtype=np.float64)
        out.append(arr[:, None] if arr.ndim == 1 else arr)
    return out


def check_trajectories(
    trajectories: Sequence[np.ndarray], n_dims: int | None = None, min_samples: int = 2
) -> list[TrajectoryProblem]:
    """Problems of each trajectory: wrong shape, fewer than ``min_samples`` samples, NaN or inf.

    Parameters
    ----------
    trajectories : sequence of ndarray
    n_dims : int, optional
        Required number of dimensions (default: that of the first well-shaped trajectory).
    min_samples : int

    Returns
    -------
    list of TrajectoryProblem (empty when all are fine)
    """
    problems = []
    for i, x in enumerate(trajectories):
        if x.ndim != 2:
            problems.append(TrajectoryProblem(i, f"has shape {x.shape}, expected (T, d)"))
            continue
        if n_dims is None:
            n_dims = x.shape[1]
        if x.shape[1] != n_dims:
            problems.append(TrajectoryProblem(i, f"has {x.shape[1]} dimensions, expected {n_dims}"))
        elif x.shape[0] < min_samples:
            problems.append(
                TrajectoryProblem(i, f"has {x.shape[0]} samples, needs at least {min_samples}")
            )
        else:
            bad = np.flatnonzero(~np.isfinite(x).all(axis=1))
            if bad.size:
                problems.append(
                    TrajectoryProblem(
                        i,
                        f"has NaN or infinite values in {bad.size} samples; interpolate or drop "
                        "them",
                        sample=int(bad[0]),
                    )
                )
    return problems


def normalize_trajectories(trajectories: Sequence[np.ndarray], mode: str) -> list[np.ndarray]:
    """Per-trajectory normalisation.

    Parameters
    ----------
    trajectories : sequence of ndarray (T_i, d)
    mode : {"none", "start", "zscore"}
        ``"start"`` subtracts the first sample (translation invariance, as the AL-DMP weights
        have); ``"zscore"`` standardises every dimension of every trajectory over time (usual in
        time-series classification; constant dimensions become 0).

    Returns
    -------
    list of ndarray (T_i, d)
    """
    if mode == "none":
        return list(trajectories)
    if mode == "start":
        return [x - x[:1] for x in trajectories]
    if mode == "zscore":
        out = []
        for x in trajectories:
            std = x.std(axis=0, keepdims=True)
            out.append((x - x.mean(axis=0, keepdims=True)) / np.where(std > 1e-12, std, 1.0))
        return out
    raise ConfigError(f"normalize must be one of {', '.join(_NORMALIZE)}, got {mode!r}")


def to_fixed_length(
    trajectories: Sequence[np.ndarray], length: int, mode: str = "resample"
) -> np.ndarray:
    """Stack trajectories into ``(n, length, d)``.

    Parameters
    ----------
    trajectories : sequence of ndarray (T_i, d), T_i >= 2
    length : int
    mode : {"resample", "pad"}
        ``"resample"``: linear interpolation at ``length`` equally spaced points of each
        trajectory's own duration. ``"pad"``: repeat the last sample up to ``length`` (longer
        trajectories are resampled down to ``length``).

    Returns
    -------
    ndarray, shape (n, length, d)
    """
    if mode not in ("resample", "pad"):
        raise ConfigError(f"ragged must be 'resample' or 'pad', got {mode!r}")
    out = np.empty((len(trajectories), length, trajectories[0].shape[1]))
    for i, x in enumerate(trajectories):
        n = x.shape[0]
        if n == length:  # already that long (e.g. arc-length views): the samples themselves
            out[i] = x
            continue
        if mode == "pad" and n <= length:
            out[i, :n] = x
            out[i, n:] = x[-1]
            continue
        src = np.linspace(0.0, 1.0, n)
        dst = np.linspace(0.0, 1.0, length)
        for j in range(x.shape[1]):
            out[i, :, j] = np.interp(dst, src, x[:, j])
    return out


def _is_int(value: Any) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def _check_optional_int(value: Any, name: str, minimum: int) -> None:
    if value is not None and not (_is_int(value) and value >= minimum):
        raise ConfigError(f"{name} must be an integer >= {minimum} or None, got {value!r}")


def _import_optional(module: str, package: str, purpose: str):
    try:
        with warnings.catch_warnings():
            # tslearn warns at import time when the unrelated h5py is missing.
            warnings.filterwarnings("ignore", message=".*h5py.*")
            return __import__(module, fromlist=["_"])
    except ImportError as exc:
        raise ConfigError(
            f"{purpose} needs the optional dependency {package!r}, which is not installed: "
            f"pip install {package}"
        ) from exc


# --------------------------------------------------------------------------------------------
# estimators
# --------------------------------------------------------------------------------------------


class _TrajectoryClassifier(ClassifierMixin, BaseEstimator):
    """Input handling shared by the peers: conversion, validation, normalisation, labels."""

    def _prepare_fit(self, X, y) -> tuple[list[np.ndarray], np.ndarray]:
        check_on_error(self.on_error)
        if self.normalize not in _NORMALIZE:
            raise ConfigError(
                f"normalize must be one of {', '.join(_NORMALIZE)}, got {self.normalize!r}"
            )
        trajectories = as_trajectory_list(X)
        y = np.asarray(y)
        if y.ndim != 1 or y.shape[0] != len(trajectories):
            raise DataError(
                f"y must hold one label a trajectory: {len(trajectories)} trajectories, "
                f"y of shape {y.shape}"
            )
        check_classification_targets(y)
        problems = check_trajectories(trajectories, min_samples=self._min_samples)
        if problems and self.on_error == "raise":
            raise InvalidTrajectoryError(problems)
        bad = {p.index for p in problems}
        keep = [i for i in range(len(trajectories)) if i not in bad]
        if not keep:
            raise InvalidTrajectoryError(problems)
        self.skipped_ = problems
        trajectories = [trajectories[i] for i in keep]
        y = y[keep]
        self.classes_, y_index = np.unique(y, return_inverse=True)
        if self.classes_.shape[0] < 2:
            raise DataError(
                f"{type(self).__name__} needs trajectories of at least 2 classes, got only "
                f"{self.classes_.tolist()!r}"
            )
        self.n_dims_ = trajectories[0].shape[1]
        self.n_features_in_ = self.n_dims_
        return normalize_trajectories(trajectories, self.normalize), y_index

    def _prepare_predict(self, X) -> list[np.ndarray]:
        check_is_fitted(self, "classes_")
        trajectories = as_trajectory_list(X)
        problems = check_trajectories(trajectories, self.n_dims_, min_samples=self._min_samples)
        if problems:
            raise InvalidTrajectoryError(problems)
        return normalize_trajectories(trajectories, self.normalize)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.two_d_array = False
        tags.input_tags.three_d_array = True
        tags.target_tags.required = True
        return tags


class DTW1NNClassifier(_TrajectoryClassifier):
    """1-nearest-neighbour classification under dynamic time warping (aeon or tslearn).

    The distance is the multivariate DTW of the trajectories (squared Euclidean local cost,
    all dimensions at once); both backends give the same neighbours without a window. aeon's
    numba pairwise distances handle ragged lists in one call and are about ten times faster
    than tslearn's :class:`~tslearn.neighbors.KNeighborsTimeSeriesClassifier` on ragged input.

    Parameters
    ----------
    window : float in (0, 1] or None, default=None
        Sakoe-Chiba band width as a fraction of the series length; None: unconstrained. The
        backends define it slightly differently on unequal lengths: aeon as a band of
        ``int(window * T_short)`` cells around the diagonal of each pair's cost matrix
        (``T_short`` the shorter of the two), tslearn as the radius ``ceil(window * T_max)``
        with ``T_max`` the longest training trajectory.
    resample : int or None, default=None
        Resample every trajectory to this many samples first (faster; None keeps them ragged).
    normalize : {"none", "start", "zscore"}, default="none"
        Per-trajectory normalisation (see :func:`normalize_trajectories`).
    backend : {"auto", "aeon", "tslearn"}, default="auto"
        "auto" uses aeon when it is installed, else tslearn.
    n_jobs : int or None
        Parallel distance computation.
    verbose : bool, default=False
        Progress bar over blocks of test trajectories (aeon backend).
    on_error : {"raise", "skip"}, default="raise"
        Bad training trajectories (NaN, empty, wrong dimension): raise, or leave them out of the
        fit (listed in ``skipped_``). Bad trajectories given to ``predict`` always raise.

    Attributes
    ----------
    classes_ : ndarray
    backend_ : str
    model_ : tslearn KNeighborsTimeSeriesClassifier or None (aeon backend)
    train_series_ : list of ndarray (d, T_i)
        Normalised training trajectories, channels first (aeon backend).
    train_label_index_ : ndarray of int, shape (n_train,)
        Index into ``classes_`` of each training trajectory.
    fit_time_, predict_time_ : float
        Seconds.
    skipped_ : list of TrajectoryProblem
    """

    _min_samples = 1
    _block = 128

    def __init__(
        self,
        window: float | None = None,
        resample: int | None = None,
        normalize: str = "none",
        backend: str = "auto",
        n_jobs: int | None = None,
        verbose: bool = False,
        on_error: str = "raise",
    ):
        self.window = window
        self.resample = resample
        self.normalize = normalize
        self.backend = backend
        self.n_jobs = n_jobs
        self.verbose = verbose
        self.on_error = on_error

    def _resolve_backend(self) -> str:
        if self.backend not in ("auto", "aeon", "tslearn"):
            raise ConfigError(f"backend must be 'auto', 'aeon' or 'tslearn', got {self.backend!r}")
        if self.backend != "auto":
            return self.backend
        for name in ("aeon", "tslearn"):
            if importlib.util.find_spec(name) is not None:
                return name
        raise ConfigError(
            "DTW1NNClassifier needs the optional dependency 'aeon' or 'tslearn', neither is "
            "installed: pip install aeon"
        )

    def _resampled(self, trajectories: list[np.ndarray]) -> list[np.ndarray]:
        if self.resample is None:
            return trajectories
        return list(to_fixed_length(trajectories, int(self.resample), "resample"))

    def fit(self, X, y) -> DTW1NNClassifier:
        """Store the training trajectories (list of (T_i, d)) and their labels."""
        _check_optional_int(self.resample, "resample", 2)
        window = self.window
        if window is not None:
            window = float(window)
            if not 0.0 < window <= 1.0:
                raise ConfigError(f"window must be None or a fraction in (0, 1], got {window!r}")
        self.backend_ = self._resolve_backend()
        if self.backend_ == "aeon":
            _import_optional("aeon.distances", "aeon", "DTW1NNClassifier(backend='aeon')")
        else:
            neighbors = _import_optional("tslearn.neighbors", "tslearn", "DTW1NNClassifier")
            ts_utils = _import_optional("tslearn.utils", "tslearn", "DTW1NNClassifier")
        start = time.perf_counter()
        trajectories, y_index = self._prepare_fit(X, y)
        trajectories = self._resampled(trajectories)
        self.train_label_index_ = y_index
        self.model_ = None
        if self.backend_ == "aeon":
            self.train_series_ = [np.ascontiguousarray(x.T) for x in trajectories]
        else:
            params = None
            if window is not None:
                radius = int(np.ceil(window * max(x.shape[0] for x in trajectories)))
                params = {"global_constraint": "sakoe_chiba", "sakoe_chiba_radius": radius}
            self.model_ = neighbors.KNeighborsTimeSeriesClassifier(
                n_neighbors=1, metric="dtw", metric_params=params, n_jobs=self.n_jobs
            )
            self.model_.fit(ts_utils.to_time_series_dataset(trajectories), y_index)
        self.fit_time_ = time.perf_counter() - start
        return self

    def _distances(self, trajectories: list[np.ndarray]) -> np.ndarray:
        """DTW distances to every training trajectory, shape (n, n_train) (aeon backend)."""
        distances = _import_optional("aeon.distances", "aeon", "DTW1NNClassifier")
        series = [np.ascontiguousarray(x.T) for x in trajectories]
        out = np.empty((len(series), len(self.train_series_)))
        blocks = range(0, len(series), self._block)
        for lo in tqdm(blocks, desc="DTW 1-NN", disable=not self.verbose):
            with warnings.catch_warnings():
                # numba's type-safety note from aeon's compiled code, not about our data.
                warnings.filterwarnings("ignore", message=".*unsafe cast.*")
                out[lo : lo + self._block] = distances.dtw_pairwise_distance(
                    series[lo : lo + self._block],
                    self.train_series_,
                    window=self.window,
                    n_jobs=self.n_jobs or 1,
                )
        return out

    def predict(self, X) -> np.ndarray:
        """Label of the DTW-nearest training trajectory, shape (n,)."""
        trajectories = self._resampled(self._prepare_predict(X))
        start = time.perf_counter()
        if self.backend_ == "aeon":
            nearest = np.argmin(self._distances(trajectories), axis=1)
            index = self.train_label_index_[nearest]
        else:
            ts_utils = _import_optional("tslearn.utils", "tslearn", "DTW1NNClassifier")
            index = self.model_.predict(ts_utils.to_time_series_dataset(trajectories))
        self.predict_time_ = time.perf_counter() - start
        return self.classes_[np.asarray(index, dtype=np.intp)]

    def decision_function(self, X) -> np.ndarray:
        """Minus the DTW distance to the nearest training trajectory of each class, shape
        (n, n_classes) (the largest score is the predicted class, up to exact ties; aeon
        backend)."""
        check_is_fitted(self, "classes_")
        if self.backend_ != "aeon":
            raise ConfigError(
                "DTW1NNClassifier.decision_function needs backend='aeon' (the tslearn backend "
                "gives labels only)"
            )
        trajectories = self._resampled(self._prepare_predict(X))
        start = time.perf_counter()
        d = self._distances(trajectories)
        scores = np.full((d.shape[0], self.classes_.shape[0]), -np.inf)
        for k in range(self.classes_.shape[0]):
            mine = self.train_label_index_ == k
            if mine.any():
                scores[:, k] = -d[:, mine].min(axis=1)
        self.predict_time_ = time.perf_counter() - start
        return scores


class MiniRocketClassifier(_TrajectoryClassifier):
    """MiniRocket features with a cross-validated ridge classifier, seeded.

    aeon draws and fits the kernels (:func:`~aldmp_torch.recognition.minirocket.
    fit_minirocket_kernels`); the project's own transform applies them
    (:func:`~aldmp_torch.recognition.minirocket.minirocket_transform`, checked against aeon's);
    the head is aeon's MiniRocketClassifier's: features divided by their standard deviation
    (no centring) and a :class:`~sklearn.linear_model.RidgeClassifierCV` over 10 penalties
    ``logspace(-3, 3)``. The fitted model is arrays only (``kernels_``, ``scale_``, ``coef_``,
    ``intercept_``), so it is saved and logged without pickling, and a reloaded model gives the
    same scores to the last bit.

    Parameters
    ----------
    n_kernels : int, default=10000
    max_dilations_per_kernel : int, default=32
    length : int or None, default=None
        Common length the trajectories are brought to (default: the median length of the
        training trajectories, at least 9, MiniRocket's minimum; not the longest, so that one
        overlong, e.g. mislabelled, recording does not make every fit and prediction slower).
    ragged : {"resample", "pad"}, default="resample"
        How trajectories are brought to ``length`` (see :func:`to_fixed_length`).
    normalize : {"none", "start", "zscore"}, default="none"
    random_state : int or None, default=None
        Seeds the kernels (aeon); a given seed gives the same model.
    n_jobs : int, default=1
        Kept for configurations; the transform runs on one thread.
    on_error : {"raise", "skip"}, default="raise"
        As for :class:`DTW1NNClassifier`.

    Attributes
    ----------
    classes_ : ndarray
    length_ : int
    kernels_ : MiniRocketKernels
    scale_ : ndarray of float32, shape (n_features,)
        Standard deviation of each training feature (1 where it is 0).
    coef_ : ndarray, shape (n_classes, n_features) (one row for two classes)
    intercept_ : ndarray, shape (n_classes,) (one value for two classes)
    alpha_ : float
        The ridge penalty chosen by leave-one-out cross-validation.
    fit_time_, predict_time_ : float
        Seconds (the first fit in a process also compiles numba kernels).
    skipped_ : list of TrajectoryProblem
    """

    _min_samples = 2

    def __init__(
        self,
        n_kernels: int = 10000,
        max_dilations_per_kernel: int = 32,
        length: int | None = None,
        ragged: str = "resample",
        normalize: str = "none",
        random_state: int | None = None,
        n_jobs: int = 1,
        on_error: str = "raise",
    ):
        self.n_kernels = n_kernels
        self.max_dilations_per_kernel = max_dilations_per_kernel
        self.length = length
        self.ragged = ragged
        self.normalize = normalize
        self.random_state = random_state
        self.n_jobs = n_jobs
        self.on_error = on_error

    def _panel(self, trajectories: list[np.ndarray]) -> np.ndarray:
        # MiniRocket takes (n_cases, n_channels, n_timepoints).
        return np.ascontiguousarray(
            to_fixed_length(trajectories, self.length_, self.ragged).transpose(0, 2, 1)
        )

    def fit(self, X, y) -> MiniRocketClassifier:
        """Fit MiniRocket + ridge on trajectories (list of (T_i, d)) and labels."""
        from sklearn.linear_model import RidgeClassifierCV
        from sklearn.preprocessing import StandardScaler

        from aldmp_torch.recognition.minirocket import (
            fit_minirocket_kernels,
            minirocket_transform,
        )

        _import_optional(
            "aeon.transformations.collection.convolution_based", "aeon", "MiniRocketClassifier"
        )
        if self.ragged not in ("resample", "pad"):
            raise ConfigError(f"ragged must be 'resample' or 'pad', got {self.ragged!r}")
        _check_optional_int(self.length, "length", 9)
        start = time.perf_counter()
        trajectories, y_index = self._prepare_fit(X, y)
        median = int(round(float(np.median([x.shape[0] for x in trajectories]))))
        self.length_ = int(self.length) if self.length is not None else max(9, median)
        panel = self._panel(trajectories)
        self.kernels_ = fit_minirocket_kernels(
            panel, self.n_kernels, self.max_dilations_per_kernel, self.random_state
        )
        features = minirocket_transform(panel, self.kernels_)
        scaler = StandardScaler(with_mean=False).fit(features)
        ridge = RidgeClassifierCV(alphas=np.logspace(-3, 3, 10))
        ridge.fit(scaler.transform(features), y_index)
        self.scale_ = np.asarray(scaler.scale_, dtype=np.float32)
        self.coef_ = np.atleast_2d(np.asarray(ridge.coef_))
        self.intercept_ = np.atleast_1d(np.asarray(ridge.intercept_))
        self.alpha_ = float(ridge.alpha_)
        self.fit_time_ = time.perf_counter() - start
        return self

    def _scores(self, panel: np.ndarray, channels_last: bool = False) -> np.ndarray:
        from aldmp_torch.recognition.minirocket import minirocket_transform

        features = minirocket_transform(panel, self.kernels_, channels_last=channels_last)
        return (features / self.scale_) @ self.coef_.T + self.intercept_

    def _fixed_length_series(self, X) -> np.ndarray | None:
        """An ``(n, length_, d)`` array of finite values as the transform takes it (channels
        last, normalised; no list of trajectories, no transposed copy), else None (the general
        path, which also names any bad trajectory). The transform sees the same float32 values
        as from ``_panel(_prepare_predict(X))``."""
        if not (
            isinstance(X, np.ndarray)
            and X.ndim == 3
            and X.shape[0] > 0
            and X.shape[1] == self.length_
            and X.shape[2] == self.n_dims_
            and self.normalize in ("none", "start")
            and np.issubdtype(X.dtype, np.floating)
        ):
            return None
        x = np.asarray(X, dtype=np.float64)
        if not np.isfinite(x).all():
            return None
        return x - x[:, :1] if self.normalize == "start" else x

    def decision_function(self, X) -> np.ndarray:
        """Ridge scores of every class, shape (n, n_classes) (columns follow ``classes_``)."""
        check_is_fitted(self, "classes_")
        series = self._fixed_length_series(X)
        start = time.perf_counter()
        if series is not None:
            scores = self._scores(series, channels_last=True)
        else:
            scores = self._scores(self._panel(self._prepare_predict(X)))
        scores = np.asarray(scores, dtype=np.float64)
        self.predict_time_ = time.perf_counter() - start
        if scores.shape[1] == 1:  # two classes: one score for the second
            scores = np.concatenate([-scores, scores], axis=1)
        return scores

    def predict(self, X) -> np.ndarray:
        """Predicted labels, shape (n,)."""
        scores = self.decision_function(X)
        return self.classes_[np.argmax(scores, axis=1)]
