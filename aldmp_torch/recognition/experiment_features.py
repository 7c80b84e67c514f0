"""Features of the recognition experiment: one transformer spec on one trajectory set, cached
in memory and timed after a warm-up (the per-trajectory cost columns come from this time).

Public names are re-exported by :mod:`aldmp_torch.recognition.experiment`.
"""

from __future__ import annotations

import logging
import time
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from aldmp_torch._specs import build
from aldmp_torch.errors import DataError
from aldmp_torch.recognition.experiment_data import _FEATURE_CACHE, _remember, _spec_key

log = logging.getLogger(__name__)

__all__ = [
    "compute_features",
]


def compute_features(spec: Mapping[str, Any], ts: Any, *, where: str = "features") -> tuple:
    """Features of every trajectory of ``ts`` for one transformer spec (cached in memory).

    Returns
    -------
    X : ndarray, shape (n, n_features)
        Rows of trajectories the transformer could not encode are NaN.
    seconds : float
        Extraction time (of the first computation when cached).
    cached : bool
    """
    key = _spec_key(ts.fingerprint(), spec)
    if key in _FEATURE_CACHE:
        _FEATURE_CACHE.move_to_end(key)
        X, seconds = _FEATURE_CACHE[key]
        return X, seconds, True
    transformer = build(spec, where=where)
    _warm_up(transformer, ts)
    start = time.perf_counter()
    X = np.asarray(transformer.fit_transform(ts), dtype=np.float64)
    seconds = time.perf_counter() - start
    if X.ndim != 2 or X.shape[0] != len(ts):
        raise DataError(
            f"{where}: transformer returned shape {X.shape} for {len(ts)} trajectories; expected "
            "(n, n_features)"
        )
    _remember(_FEATURE_CACHE, key, (X, seconds))
    return X, seconds, False


def _warm_up(transformer: Any, ts: Any) -> None:
    """Run a copy of ``transformer`` on two trajectories of ``ts``, so that one-off costs
    (numba compiling or loading its cached kernels, lazy imports) stay out of the timed
    extraction. Whatever goes wrong here is left to the timed call, which reports it."""
    from sklearn.base import clone

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            clone(transformer).fit_transform(ts.subset(np.arange(min(2, len(ts)))))
    except Exception:  # the real extraction right after raises it properly
        log.debug("warm-up of %s failed; timing includes one-off costs", type(transformer))
