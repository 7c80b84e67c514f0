"""The warping protocol of the recognition experiment: the ``warp`` section of a configuration
(named test sets, the ``resampled`` reference, a strength sweep) and the time-warped copies of
the data set that every split's test indices are taken from.

Public names are re-exported by :mod:`aldmp_torch.recognition.experiment`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from aldmp_torch._specs import build, is_spec
from aldmp_torch.errors import ConfigError, DataError
from aldmp_torch.recognition.experiment_data import _DATA_CACHE, _remember, _spec_key
from aldmp_torch.recognition.experiment_results import ORIGINAL, RESAMPLED, _check_name

log = logging.getLogger(__name__)

__all__ = [
    "make_test_sets",
]


@dataclass
class _WarpSpec:
    name: str
    spec: dict[str, Any]
    strength: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def _warp_specs(cfg: Mapping[str, Any]) -> list[_WarpSpec]:
    warp = cfg.get("warp") or {}
    if not isinstance(warp, Mapping):
        raise ConfigError(f"warp must be a mapping (see configs/warp/), got {warp!r}")
    out: list[_WarpSpec] = []
    for name, spec in dict(warp.get("tests") or {}).items():
        if not str(name).startswith("warped"):
            raise ConfigError(f"warp.tests.{name}: test set names must start with 'warped'")
        _check_name(name, "warp test set")
        if not is_spec(spec):
            raise ConfigError(f"warp.tests.{name} must have a '_target_' (a warp function)")
        out.append(_WarpSpec(str(name), dict(spec)))
    reference = warp.get("reference")
    if reference:
        if not is_spec(reference):
            raise ConfigError(
                "warp.reference must have a '_target_' (a warp function, e.g. "
                "aldmp_torch.datasets.warps.warp_set with warp: resample)"
            )
        out.append(_WarpSpec(RESAMPLED, dict(reference)))
    sweep = warp.get("sweep")
    if sweep:
        if not is_spec(sweep):
            raise ConfigError("warp.sweep must have a '_target_' (a warp function)")
        sweep = dict(sweep)
        strengths = sweep.pop("strengths", None)
        param = sweep.pop("strength_param", "strength")
        if not isinstance(strengths, Sequence) or isinstance(strengths, str) or not strengths:
            raise ConfigError(f"warp.sweep.strengths must be a non-empty list, got {strengths!r}")
        for s in strengths:
            if isinstance(s, bool) or not isinstance(s, int | float) or s < 0:
                raise ConfigError(f"warp.sweep.strengths: {s!r} is not a strength >= 0")
            out.append(_WarpSpec(f"warped{float(s):g}", sweep, float(s), {param: s}))
    names = [w.name for w in out]
    if len(set(names)) != len(names):
        raise ConfigError(f"warp: duplicate test set names {names}")
    return out


def make_test_sets(ts: Any, cfg: Mapping[str, Any]) -> dict[str, tuple[Any, np.ndarray]]:
    """The original set and each configured time-warped copy of it, by test-set name.

    Every warp function takes the TrajectorySet first and returns one with the same
    trajectories (ids, labels) at a different timing; the whole set is warped once and the
    test indices of every split are taken from it. A warp may leave out trajectories it cannot
    warp (``on_error="skip"``); they are matched back by id.

    Returns
    -------
    dict of str -> (TrajectorySet, rows)
        ``rows[j]`` is the index in ``ts`` of trajectory ``j`` of the warped set.
    """
    sets: dict[str, tuple[Any, np.ndarray]] = {ORIGINAL: (ts, np.arange(len(ts)))}
    position = {str(tid): i for i, tid in enumerate(ts.ids)}
    for warp in _warp_specs(cfg):
        key = _spec_key(ts.fingerprint(), warp.spec, warp.extra)
        if key in _DATA_CACHE:
            sets[warp.name] = _DATA_CACHE[key]
            continue
        start = time.perf_counter()
        log.info("warping the test set %r (%d trajectories) ...", warp.name, len(ts))
        warped = build(warp.spec, ts, where=f"warp.{warp.name}", **warp.extra)
        log.info("warped %r in %.1f s", warp.name, time.perf_counter() - start)
        try:
            rows = np.array([position[str(tid)] for tid in warped.ids], dtype=np.int64)
        except KeyError as exc:
            raise DataError(
                f"warp {warp.name}: returned trajectory id {exc.args[0]!r}, which is not in the "
                "data set; a warp must keep the ids"
            ) from None
        sets[warp.name] = _remember(_DATA_CACHE, key, (warped, rows))
    return sets
