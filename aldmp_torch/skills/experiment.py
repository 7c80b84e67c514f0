"""The skill-learning experiments of Sec. 5 as one plain function.

:func:`run` takes a plain (already resolved) configuration dict and a
:class:`~aldmp_torch.runlog.RunLogger` and returns the final metrics; it knows nothing about Hydra
or MLflow (:mod:`aldmp_torch.cli` composes the configuration and opens the run).

Protocol
--------
1. Load each data set: ``cfg["skill"]["datasets"]`` (name -> data set config with a ``loader``
   spec) when given, else ``cfg["dataset"]``. Every trajectory needs a query (``ts.queries``).
2. Split it into *subsets*: ``"pooled"`` (all trajectories), ``"groups"`` (one subset per
   ``ts.groups`` value, e.g. per ROAG participant) or ``"groups_and_pooled"``.
3. On each subset run the leave-one-out protocol of Sec. 5.2
   (:func:`aldmp_torch.skills.generalize.leave_one_out`): each internal demonstration is left out,
   AL-DMP and DMP are generalized at its query with the same kernel weights, integrated, and
   compared with it by the MSE along arc length (eq. 46). As a floor, the demonstrations are also
   reproduced from their own fits (``repro_mse``).
4. Log metrics, the per-query table and the figures of the subset as soon as they exist:
   Fig. 3 analogue (generalized paths in the plane by forward kinematics, with the via point;
   simulated set), Fig. 4 / 7 analogue (MSE over the query plane), Fig. 6 analogue (generalized
   and held-out joint trajectories along arc length).

Metric names
------------
``<metric>/<primitive>/<dataset>/<subset>`` with ``primitive`` one of ``aldmp``, ``dmp``,
``demo`` (the held-out demonstration itself) or ``data`` (counts), e.g.
``mse_median/aldmp/sim_skill/all``, ``mse_p90/dmp/roag/p03``, ``n_internal/data/kuka/all``,
``via_distance_median/aldmp/sim_skill/all``. :func:`parse_result_key` reads them back. The
pooled subset is called ``all``.
"""

from __future__ import annotations

import copy
import logging
import math
import re
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from aldmp_torch._specs import build, import_target
from aldmp_torch.errors import ConfigError, DataError
from aldmp_torch.runlog import NullLogger, RunLogger

log = logging.getLogger(__name__)

__all__ = [
    "run",
    "check_config",
    "skill_settings",
    "result_key",
    "parse_result_key",
    "subset_metrics",
    "format_table",
    "via_distances",
    "example_indices",
    "POOLED",
    "DEFAULTS",
]

#: Name of the subset holding every trajectory of a data set.
POOLED = "all"
SUBSET_MODES = ("pooled", "groups", "groups_and_pooled")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_KEY = re.compile(r"^(?P<metric>[^/]+)/(?P<primitive>[^/]+)/(?P<dataset>[^/]+)/(?P<subset>[^/]+)$")

#: Defaults of the ``skill`` config block (``configs/skill/default.yaml`` repeats them).
DEFAULTS: dict[str, Any] = {
    "n_basis": 20,
    "n_speed_basis": 20,
    "aldmp": {},
    "dmp": {},
    "bandwidth": "auto",
    "bandwidth_k": None,
    "bandwidth_factor": 1.5,
    "method": "constant",
    "on_empty": "raise",
    "rank_tol": 0.1,
    "steps": 1000,
    "min_speed": 0.05,
    "max_speed": 10.0,
    "n_eval": 200,
    "chunk_size": 256,
    "subsets": "pooled",
    "datasets": None,
    "on_error": "skip",
    "figures": True,
    "n_examples": 2,
    "dtype": "float64",
}


# --------------------------------------------------------------------------------------------
# configuration (pure)
# --------------------------------------------------------------------------------------------


def skill_settings(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The ``skill`` block of a configuration with the :data:`DEFAULTS` filled in."""
    block = cfg.get("skill") or {}
    if not isinstance(block, Mapping):
        raise ConfigError(f"skill must be a mapping of options, got {block!r}")
    unknown = sorted(set(block) - set(DEFAULTS))
    if unknown:
        raise ConfigError(
            f"unknown skill option(s) {unknown}; allowed: {', '.join(sorted(DEFAULTS))}"
        )
    out = copy.deepcopy(DEFAULTS)
    out.update(copy.deepcopy(dict(block)))
    return out


def _dataset_configs(cfg: Mapping[str, Any], skill: Mapping[str, Any]) -> dict[str, dict]:
    datasets = skill.get("datasets")
    if datasets:
        if not isinstance(datasets, Mapping):
            raise ConfigError(
                f"skill.datasets must map names to data set configs, got {datasets!r}"
            )
        return {str(k): dict(v or {}) for k, v in datasets.items()}
    ds = cfg.get("dataset")
    if not isinstance(ds, Mapping):
        raise ConfigError("no data set: set dataset=<name> or skill.datasets")
    return {str(ds.get("name") or "dataset"): dict(ds)}


def check_config(cfg: Mapping[str, Any]) -> None:
    """Check a skill configuration before any data is loaded.

    Raises
    ------
    ConfigError
        Naming the key at fault and the allowed values.
    """
    skill = skill_settings(cfg)
    for key in ("n_basis", "n_speed_basis", "steps", "n_eval", "chunk_size"):
        value = skill[key]
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise ConfigError(f"skill.{key} must be a positive integer, got {value!r}")
    if skill["steps"] < 2 or skill["n_eval"] < 2:
        raise ConfigError("skill.steps and skill.n_eval must be >= 2")
    bw = skill["bandwidth"]
    if isinstance(bw, str):
        if bw != "auto":
            raise ConfigError(f"skill.bandwidth must be 'auto' or a positive number, got {bw!r}")
    elif not (isinstance(bw, int | float) and math.isfinite(bw) and bw > 0):
        raise ConfigError(f"skill.bandwidth must be 'auto' or a positive number, got {bw!r}")
    if skill["bandwidth_k"] is not None and (
        not isinstance(skill["bandwidth_k"], int) or skill["bandwidth_k"] < 1
    ):
        raise ConfigError(f"skill.bandwidth_k must be null or >= 1, got {skill['bandwidth_k']!r}")
    for key in ("bandwidth_factor", "rank_tol", "min_speed", "max_speed"):
        value = skill[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"skill.{key}={value!r} is not a number")
    if not float(skill["bandwidth_factor"]) > 1:
        raise ConfigError(f"skill.bandwidth_factor must be > 1, got {skill['bandwidth_factor']}")
    choices = {
        "method": ("constant", "linear"),
        "on_empty": ("raise", "widen"),
        "on_error": ("raise", "skip"),
        "dtype": ("float32", "float64"),
    }
    for key, allowed in choices.items():
        if skill[key] not in allowed:
            raise ConfigError(f"skill.{key} must be one of {allowed}, got {skill[key]!r}")
    if not 0 <= float(skill["rank_tol"]) < 1:
        raise ConfigError(f"skill.rank_tol must lie in [0, 1), got {skill['rank_tol']}")
    if not 0 < float(skill["min_speed"]) <= 1:
        raise ConfigError(f"skill.min_speed must lie in (0, 1], got {skill['min_speed']}")
    if not float(skill["max_speed"]) >= 1:
        raise ConfigError(f"skill.max_speed must be >= 1, got {skill['max_speed']}")
    if not isinstance(skill["n_examples"], int) or skill["n_examples"] < 0:
        raise ConfigError(f"skill.n_examples must be >= 0, got {skill['n_examples']!r}")
    for which in ("aldmp", "dmp"):
        if not isinstance(skill[which], Mapping):
            raise ConfigError(f"skill.{which} must be a mapping of fit options")
    _primitive_configs(skill)
    for name, ds in _dataset_configs(cfg, skill).items():
        if not _NAME.match(name):
            raise ConfigError(
                f"data set name {name!r} must contain only letters, digits, '_', '-', '.'; it "
                "becomes part of metric names"
            )
        loader = ds.get("loader")
        if not isinstance(loader, Mapping) or "_target_" not in loader:
            raise ConfigError(f"data set {name!r} needs a loader with a '_target_'")
        mode = ds.get("subsets", skill["subsets"])
        if mode not in SUBSET_MODES:
            raise ConfigError(
                f"subsets of data set {name!r} must be one of {SUBSET_MODES}, got {mode!r}"
            )


def _primitive_configs(skill: Mapping[str, Any]) -> tuple[Any, Any]:
    from aldmp_torch.primitives import ALDMPConfig, DMPConfig

    a_opts = {"n_basis": skill["n_basis"], "n_speed_basis": skill["n_speed_basis"]}
    a_opts.update(dict(skill["aldmp"]))
    d_opts = {"n_basis": skill["n_basis"], **dict(skill["dmp"])}
    try:
        a_cfg = ALDMPConfig(**a_opts).check()
    except TypeError as exc:
        raise ConfigError(f"skill.aldmp: {exc}") from None
    try:
        d_cfg = DMPConfig(**d_opts).check()
    except TypeError as exc:
        raise ConfigError(f"skill.dmp: {exc}") from None
    return a_cfg, d_cfg


def result_key(metric: str, primitive: str, dataset: str, subset: str) -> str:
    """Metric name ``<metric>/<primitive>/<dataset>/<subset>``."""
    return f"{metric}/{primitive}/{dataset}/{subset}"


def parse_result_key(key: str) -> dict[str, str] | None:
    """Parts of a :func:`result_key` name (None for other names)."""
    m = _KEY.match(key)
    return m.groupdict() if m else None


# --------------------------------------------------------------------------------------------
# data
# --------------------------------------------------------------------------------------------


def _load(name: str, ds: Mapping[str, Any], progress: bool = False) -> Any:
    loader = dict(ds["loader"])
    extra = {}
    if progress and "progress" not in loader and _takes_progress(loader.get("_target_")):
        extra["progress"] = True  # e.g. the IK bar of the simulated sets (tens of seconds)
    ts = build(loader, where=f"skill.datasets.{name}.loader", **extra)
    if not hasattr(ts, "positions") or not hasattr(ts, "subset"):
        raise ConfigError(f"the loader of data set {name!r} returned {type(ts).__name__}")
    if ts.queries is None:
        raise DataError(
            f"data set {name!r} has no queries; skill learning needs one query point per "
            "trajectory (TrajectorySet.queries, e.g. the goal position)"
        )
    if len(ts) < 3:
        raise DataError(f"data set {name!r} has {len(ts)} trajectories; need at least 3")
    return ts


def _takes_progress(target: Any) -> bool:
    import inspect

    try:
        return "progress" in inspect.signature(import_target(str(target), "loader")).parameters
    except (ConfigError, TypeError, ValueError):
        return False


def _subsets(ts: Any, mode: str) -> list[tuple[str, np.ndarray]]:
    n = len(ts)
    everything = [(POOLED, np.arange(n))]
    if mode == "pooled":
        return everything
    if ts.groups is None:
        raise DataError(
            f"subsets={mode!r} needs groups (e.g. participants) but data set {ts.name!r} has "
            "none; use subsets='pooled'"
        )
    groups = np.asarray(ts.groups)
    out = []
    for g in sorted(set(groups.tolist()), key=str):
        name = re.sub(r"[^A-Za-z0-9_.-]", "_", str(g))
        out.append((name, np.flatnonzero(groups == g)))
    return out + everything if mode == "groups_and_pooled" else out


# --------------------------------------------------------------------------------------------
# metrics (pure)
# --------------------------------------------------------------------------------------------


def _stats(values: np.ndarray, prefix: str) -> dict[str, float]:
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return {}
    return {
        f"{prefix}_median": float(np.median(v)),
        f"{prefix}_mean": float(np.mean(v)),
        f"{prefix}_p90": float(np.percentile(v, 90)),
    }


def subset_metrics(result: Any, dataset: str, subset: str) -> dict[str, float]:
    """Median, mean and 90th percentile of the leave-one-out MSE of both primitives, the share
    of queries where AL-DMP is better and the number of internal queries."""
    out: dict[str, float] = {}
    for prim, mse in (("aldmp", result.mse_aldmp), ("dmp", result.mse_dmp)):
        for k, v in _stats(mse, "mse").items():
            out[result_key(k, prim, dataset, subset)] = v
    if len(result):
        better = float(np.mean(result.mse_aldmp < result.mse_dmp))
        out[result_key("win_rate", "aldmp", dataset, subset)] = better
    out[result_key("n_internal", "data", dataset, subset)] = float(len(result))
    out[result_key("n_skipped", "data", dataset, subset)] = float(len(result.problems))
    return out


_TABLE_COLUMNS = (
    ("n_internal", "data"),
    ("mse_median", "aldmp"),
    ("mse_median", "dmp"),
    ("mse_p90", "aldmp"),
    ("mse_p90", "dmp"),
    ("win_rate", "aldmp"),
    ("repro_mse_median", "aldmp"),
    ("repro_mse_median", "dmp"),
    ("via_distance_median", "aldmp"),
    ("via_distance_median", "dmp"),
)


def format_table(metrics: Mapping[str, float]) -> str:
    """Short text table of the main results, one row per data set and subset."""
    rows: dict[tuple[str, str], dict[str, float]] = {}
    for key, value in metrics.items():
        parts = parse_result_key(key)
        if parts is None:
            continue
        column = (parts["metric"], parts["primitive"])
        if column in _TABLE_COLUMNS:
            rows.setdefault((parts["dataset"], parts["subset"]), {})[column] = value
    if not rows:
        return "(no results)"
    used = [c for c in _TABLE_COLUMNS if any(c in r for r in rows.values())]
    header = ["dataset/subset"] + [f"{m}/{p}" for m, p in used]
    lines = [header]
    for (dataset, subset), values in rows.items():
        cells = [f"{dataset}/{subset}"]
        for c in used:
            v = values.get(c)
            cells.append(
                "-" if v is None else (f"{int(v)}" if c[0] == "n_internal" else f"{v:.3g}")
            )
        lines.append(cells)
    widths = [max(len(row[i]) for row in lines) for i in range(len(header))]
    return "\n".join(
        "  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)) for row in lines
    )


def _point_polyline_distance(paths: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Smallest distance from ``point`` (D,) to each polyline of ``paths`` (Q, T, D)."""
    a, b = paths[:, :-1], paths[:, 1:]
    ab = b - a
    t = np.einsum("qtd,qtd->qt", point - a, ab) / np.maximum(
        np.einsum("qtd,qtd->qt", ab, ab), 1e-300
    )
    closest = a + np.clip(t, 0.0, 1.0)[..., None] * ab
    return np.linalg.norm(closest - point, axis=-1).min(axis=1)


def via_distances(paths: Any, arm: Any, via: Any, plane_z: float | None) -> np.ndarray:
    """Cartesian distance of each joint-space path from the via point, by forward kinematics.

    Parameters
    ----------
    paths : Tensor or array, shape (Q, T, n_joints)
    arm : aldmp_torch.kinematics.Arm
    via : array-like, shape (2,) or (3,)
        Via point; a 2-D one lies on the plane ``z = plane_z``.
    plane_z : float or None

    Returns
    -------
    array, shape (Q,)
        Distance (metres) from the via point to the closest point of each hand path.
    """
    hand = arm.fk(paths).detach().cpu().numpy()
    v = np.asarray(via, dtype=np.float64)
    if v.shape[0] == 2:
        v = np.append(v, 0.0 if plane_z is None else float(plane_z))
    return _point_polyline_distance(hand, v)


def example_indices(mse_reference: np.ndarray, n_examples: int) -> list[int]:
    """Positions of the examples shown in Figs. 3 and 6: evenly spaced ranks of the DMP error
    from the median up (e.g. the median and the 90th percentile for two examples)."""
    n = len(mse_reference)
    if n == 0 or n_examples <= 0:
        return []
    order = np.argsort(mse_reference, kind="stable")
    quantiles = np.linspace(0.5, 0.9, n_examples) if n_examples > 1 else np.array([0.5])
    picks: list[int] = []
    for qv in quantiles:
        i = int(order[min(n - 1, int(round(qv * (n - 1))))])
        if i not in picks:
            picks.append(i)
    return picks


# --------------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------------

_COLORS = {"aldmp": "black", "dmp": "tab:green", "true": "magenta", "demo": "tab:blue"}


def _plane_coords(queries: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """2-D coordinates for plotting queries: themselves if 2-D, else principal axes."""
    if queries.shape[1] == 2:
        return queries, ["q0", "q1"]
    if queries.shape[1] == 1:
        return np.concatenate([queries, np.zeros_like(queries)], 1), ["q0", ""]
    c = queries - queries.mean(0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    return c @ vt[:2].T, ["principal axis 1", "principal axis 2"]


def _figure_mse_contours(result: Any, queries_all: np.ndarray, title: str) -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    coords_all, labels = _plane_coords(queries_all)
    pts = coords_all[result.index]
    logs = {
        "aldmp": np.log10(np.maximum(result.mse_aldmp, 1e-300)),
        "dmp": np.log10(np.maximum(result.mse_dmp, 1e-300)),
    }
    lo = min(v.min() for v in logs.values())
    hi = max(v.max() for v in logs.values())
    levels = np.linspace(lo, hi if hi > lo else lo + 1.0, 15)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharex=True, sharey=True)
    mappable = None
    for ax, (prim, label) in zip(axes, (("aldmp", "AL-DMP"), ("dmp", "DMP")), strict=True):
        try:
            tri = Triangulation(pts[:, 0], pts[:, 1])
            mappable = ax.tricontourf(tri, logs[prim], levels=levels, cmap="viridis")
        except (ValueError, RuntimeError):
            mappable = ax.scatter(pts[:, 0], pts[:, 1], c=logs[prim], vmin=lo, vmax=hi)
        ax.plot(coords_all[:, 0], coords_all[:, 1], ".", color="0.6", ms=3, label="all queries")
        ax.plot(pts[:, 0], pts[:, 1], "k.", ms=4, label="held-out (internal)")
        med = np.median(result.mse_aldmp if prim == "aldmp" else result.mse_dmp)
        ax.set_title(f"{label}: median MSE {med:.3g}")
        ax.set_xlabel(labels[0])
        ax.set_aspect("equal", adjustable="box")
    axes[0].set_ylabel(labels[1])
    axes[0].legend(loc="best", fontsize=7)
    if mappable is not None:
        fig.colorbar(mappable, ax=list(axes), label="log10 MSE along arc length (eq. 46)")
    fig.suptitle(title)
    return fig


def _figure_joint_paths(result: Any, picks: list[int], coord_names: list[str], title: str) -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    d = result.paths_true.shape[-1]
    u = np.linspace(0.0, 1.0, result.paths_true.shape[1])
    fig, axes = plt.subplots(
        d,
        max(1, len(picks)),
        figsize=(4.5 * max(1, len(picks)), 1.8 * d),
        squeeze=False,
        sharex=True,
    )
    for col, i in enumerate(picks):
        for j in range(d):
            ax = axes[j, col]
            ax.plot(
                u,
                result.paths_true[i, :, j].cpu().numpy(),
                color=_COLORS["true"],
                lw=2,
                label="held-out demo",
            )
            ax.plot(
                u, result.paths_aldmp[i, :, j].cpu().numpy(), color=_COLORS["aldmp"], label="AL-DMP"
            )
            ax.plot(u, result.paths_dmp[i, :, j].cpu().numpy(), color=_COLORS["dmp"], label="DMP")
            ax.set_ylabel(coord_names[j] if j < len(coord_names) else f"y{j}")
        axes[0, col].set_title(
            f"query {np.round(result.queries[i], 3).tolist()}\nMSE AL-DMP {result.mse_aldmp[i]:.3g}"
            f", DMP {result.mse_dmp[i]:.3g}",
            fontsize=8,
        )
        axes[-1, col].set_xlabel("normalised arc length s / L")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _figure_plane_paths(
    result: Any, picks: list[int], arm: Any, demos: Any, via: Any, title: str
) -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        1, max(1, len(picks)), figsize=(5 * max(1, len(picks)), 4.5), squeeze=False
    )
    for col, i in enumerate(picks):
        ax = axes[0, col]
        used = torch.nonzero(result.weights[i] > 0).flatten().tolist()
        for n_, j in enumerate(used):
            hand = arm.fk(demos[j]).detach().cpu().numpy()
            ax.plot(
                hand[:, 0],
                hand[:, 1],
                "--",
                color=_COLORS["demo"],
                lw=0.8,
                label="demos used" if n_ == 0 else None,
            )
        for key, label, style in (
            ("paths_true", "held-out demo", dict(color=_COLORS["true"], lw=2)),
            ("paths_aldmp", "AL-DMP", dict(color=_COLORS["aldmp"], lw=1.5)),
            ("paths_dmp", "DMP", dict(color=_COLORS["dmp"], lw=1.5)),
        ):
            hand = arm.fk(getattr(result, key)[i]).detach().cpu().numpy()
            ax.plot(hand[:, 0], hand[:, 1], label=label, **style)
        ax.plot(via[0], via[1], "o", color="red", ms=8, mfc="none", mew=2, label="via point")
        ax.plot(result.queries[i][0], result.queries[i][1], "x", color="red", label="query")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"query {np.round(result.queries[i], 3).tolist()}", fontsize=9)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _close(fig: Any) -> None:
    import matplotlib.pyplot as plt

    plt.close(fig)


# --------------------------------------------------------------------------------------------
# the experiment
# --------------------------------------------------------------------------------------------


def _arm_of(ts: Any) -> Any | None:
    """The arm of a simulated joint-space set (metadata ``arm``), else None."""
    meta = ts.metadata or {}
    name = meta.get("arm")
    if not name or meta.get("space", "joint") != "joint":
        return None
    from aldmp_torch.kinematics import load_arm

    return load_arm(str(name), dtype=torch.float64)


def _reproduction_mse(pos, t, lengths, a_cfg, d_cfg, skill) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 46 between each demonstration and the reproduction of its own fit (the floor)."""
    from aldmp_torch.primitives import fit_aldmp, fit_dmp
    from aldmp_torch.skills.generalize import arc_length_mse, reproduce_aldmp, reproduce_dmp

    a = fit_aldmp(pos, t, lengths, a_cfg, on_error="skip")
    d = fit_dmp(pos, t, lengths, d_cfg, on_error="skip")
    ok = torch.nonzero(a.valid & d.valid).flatten()
    if len(ok) == 0:
        return np.zeros(0), np.zeros(0)
    ra = reproduce_aldmp(a.subset(ok), skill["steps"], skill["min_speed"], skill["max_speed"])
    rd = reproduce_dmp(d.subset(ok), skill["steps"])
    n = skill["n_eval"]
    ma = arc_length_mse(ra.positions, pos[ok], ra.lengths, lengths[ok], n)
    md = arc_length_mse(rd.positions, pos[ok], rd.lengths, lengths[ok], n)
    return ma.cpu().numpy(), md.cpu().numpy()


def _table(result: Any, sub: Any, via_d: dict[str, np.ndarray]) -> Any:
    import pandas as pd

    rows: dict[str, Any] = {"trajectory_id": np.asarray(sub.ids)[result.index]}
    for j in range(result.queries.shape[1]):
        rows[f"q{j}"] = result.queries[:, j]
    rows["mse_aldmp"] = result.mse_aldmp
    rows["mse_dmp"] = result.mse_dmp
    rows["bandwidth"] = result.bandwidth.cpu().numpy()
    rows["n_neighbours"] = (result.weights > 0).sum(1).cpu().numpy()
    for prim, values in via_d.items():
        rows[f"via_distance_{prim}"] = values
    return pd.DataFrame(rows)


def run(cfg: Mapping[str, Any], logger: RunLogger | None = None) -> dict[str, float]:
    """Run the skill-learning experiment of a configuration and log every result.

    Parameters
    ----------
    cfg : mapping
        Plain, resolved configuration: ``dataset`` (``name``, ``loader``) or
        ``skill.datasets`` (name -> data set config, each optionally with ``subsets``), and the
        ``skill`` block (:data:`DEFAULTS`): ``n_basis`` (N), ``n_speed_basis`` (M), ``aldmp`` /
        ``dmp`` (further fit options), ``bandwidth`` (``"auto"`` or a number), ``bandwidth_k``,
        ``bandwidth_factor``, ``method`` (``"constant"`` | ``"linear"``), ``on_empty``,
        ``rank_tol``, ``steps``, ``min_speed``, ``max_speed``, ``n_eval``, ``chunk_size``,
        ``subsets``, ``on_error``, ``figures``, ``n_examples``, ``dtype``; ``progress`` (bool),
        ``print_table`` (bool).
    logger : RunLogger, optional
        Where results go (default: a :class:`~aldmp_torch.runlog.NullLogger`).

    Returns
    -------
    dict of str -> float
        Every metric of every data set and subset (:func:`result_key` names).

    Raises
    ------
    ConfigError
        Invalid configuration (checked before any data is loaded).
    DataError
        Missing or unusable data.
    """
    from aldmp_torch.skills.generalize import leave_one_out

    cfg = copy.deepcopy(dict(cfg))
    check_config(cfg)
    logger = logger if logger is not None else NullLogger()
    skill = skill_settings(cfg)
    show = bool(cfg.get("progress", True))
    a_cfg, d_cfg = _primitive_configs(skill)
    dtype = torch.float64 if skill["dtype"] == "float64" else torch.float32
    bandwidth = skill["bandwidth"] if skill["bandwidth"] == "auto" else float(skill["bandwidth"])
    final: dict[str, float] = {}

    for ds_name, ds_cfg in _dataset_configs(cfg, skill).items():
        t0 = time.perf_counter()
        log.info("loading the data set %s ...", ds_name)
        ts = _load(ds_name, ds_cfg, progress=show)
        log.info("loaded %d demonstrations in %.1f s", len(ts), time.perf_counter() - t0)
        logger.set_tags({f"aldmp.fingerprint.{ds_name}": ts.fingerprint()})
        logger.log_dataset(
            ds_name,
            ts.fingerprint(),
            source={"loader": ds_cfg.get("loader")},
            profile={"n_trajectories": len(ts), "dim": ts.dim},
        )
        logger.log_params(
            {
                f"data.{ds_name}.n_trajectories": len(ts),
                f"data.{ds_name}.dim": ts.dim,
                f"data.{ds_name}.query_dim": int(np.asarray(ts.queries).shape[1]),
            }
        )
        final[f"time/load/{ds_name}"] = time.perf_counter() - t0
        arm = _arm_of(ts)
        via = (ts.metadata or {}).get("via") if arm is not None else None
        plane_z = (ts.metadata or {}).get("plane_z")
        mode = ds_cfg.get("subsets", skill["subsets"])
        for subset, idx in _subsets(ts, mode):
            t1 = time.perf_counter()
            sub = ts.subset(idx)
            log.info(
                "%s/%s: leave-one-out over %d demonstrations (AL-DMP and DMP fits, LWR, "
                "reproduction) ...",
                ds_name,
                subset,
                len(sub),
            )
            pos, t, lengths = sub.to_padded(dtype=dtype)
            queries = np.asarray(sub.queries, dtype=np.float64)
            result = leave_one_out(
                pos,
                queries,
                t,
                lengths,
                aldmp_config=a_cfg,
                dmp_config=d_cfg,
                bandwidth=bandwidth,
                k=skill["bandwidth_k"],
                factor=float(skill["bandwidth_factor"]),
                method=skill["method"],
                on_empty=skill["on_empty"],
                rank_tol=float(skill["rank_tol"]),
                steps=int(skill["steps"]),
                min_speed=float(skill["min_speed"]),
                max_speed=float(skill["max_speed"]),
                n_eval=int(skill["n_eval"]),
                chunk_size=int(skill["chunk_size"]),
                on_error=skill["on_error"],
                ids=list(np.asarray(sub.ids)),
                progress=show,
            )
            metrics = subset_metrics(result, ds_name, subset)
            repro_a, repro_d = _reproduction_mse(pos, t, lengths, a_cfg, d_cfg, skill)
            for prim, values in (("aldmp", repro_a), ("dmp", repro_d)):
                for k, v in _stats(values, "repro_mse").items():
                    metrics[result_key(k, prim, ds_name, subset)] = v
            via_d: dict[str, np.ndarray] = {}
            if arm is not None and via is not None and len(result):
                for prim, paths in (
                    ("aldmp", result.paths_aldmp),
                    ("dmp", result.paths_dmp),
                    ("demo", result.paths_true),
                ):
                    via_d[prim] = via_distances(paths.to(torch.float64), arm, via, plane_z)
                    for k, v in _stats(via_d[prim], "via_distance").items():
                        metrics[result_key(k, prim, ds_name, subset)] = v
                    metrics[result_key("via_distance_max", prim, ds_name, subset)] = float(
                        via_d[prim].max()
                    )
            metrics[f"time/loo/{ds_name}/{subset}"] = time.perf_counter() - t1
            log.info("%s/%s done in %.1f s", ds_name, subset, time.perf_counter() - t1)
            logger.log_metrics(metrics)
            final.update(metrics)
            if len(result):
                logger.log_table(_table(result, sub, via_d), f"tables/loo_{ds_name}_{subset}.csv")
            if result.problems:
                import pandas as pd

                logger.log_table(
                    pd.DataFrame(
                        {
                            "trajectory_id": [p.trajectory_id for p in result.problems],
                            "reason": [p.reason for p in result.problems],
                        }
                    ),
                    f"tables/skipped_{ds_name}_{subset}.csv",
                )
            if skill["figures"] and len(result) >= 1:
                log.info("%s/%s: drawing and logging the figures ...", ds_name, subset)
                _log_figures(logger, result, sub, queries, skill, arm, via, ds_name, subset)
    if cfg.get("print_table", True):
        print(format_table(final))
    return final


def _log_figures(logger, result, sub, queries, skill, arm, via, ds_name, subset) -> None:
    title = f"{ds_name} / {subset}: leave-one-out generalization ({len(result)} internal queries)"
    if len(result) >= 3:
        fig = _figure_mse_contours(result, queries, title)
        logger.log_figure(fig, f"figures/fig4_mse_{ds_name}_{subset}.png")
        _close(fig)
    picks = example_indices(result.mse_dmp, int(skill["n_examples"]))
    if not picks:
        return
    names = list(sub.coord_names) if sub.coord_names is not None else []
    fig = _figure_joint_paths(result, picks, names, title)
    logger.log_figure(fig, f"figures/fig6_paths_{ds_name}_{subset}.png")
    _close(fig)
    if arm is not None and via is not None:
        demos = [torch.as_tensor(p, dtype=torch.float64) for p in sub.positions]
        fig = _figure_plane_paths(result, picks, arm, demos, via, title)
        logger.log_figure(fig, f"figures/fig3_plane_{ds_name}_{subset}.png")
        _close(fig)
