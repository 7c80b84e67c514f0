"""Shared fixtures of the primitives tests: smooth demonstrations, time warps, comparisons.

Everything a test needs to build data is reached through the session fixture ``kit`` (a namespace
of plain functions), so that test modules never import this file. The demonstrations are
analytic: a path ``y(u)``, ``u in [0, 1]``, traversed with a timing law ``u(t / T)``.

Time warps follow one convention throughout: a warp is a monotone map ``sigma`` from the NEW time
``t'`` to the OLD time ``t``; the warped trajectory is ``y_new(t') = y_old(sigma(t'))`` and its
speed is the old speed multiplied by ``sigma'(t')``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from scipy.integrate import cumulative_trapezoid
from scipy.interpolate import CubicSpline

DTYPES = (torch.float32, torch.float64)


# --- timing laws u(tau), tau = t / T in [0, 1] --------------------------------------------------


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk timing ``10 tau^3 - 15 tau^4 + 6 tau^5``: speed zero at both ends."""
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def bounded_speed(tau: np.ndarray) -> np.ndarray:
    """Timing whose speed ``1 + 0.5 cos(2 pi tau)`` stays in [0.5, 1.5] (never stops)."""
    return tau + 0.25 / math.pi * np.sin(2 * math.pi * tau)


# --- paths y(u), u in [0, 1] ---------------------------------------------------------------------


def curved_path_2d(u: np.ndarray) -> np.ndarray:
    """A smooth planar reaching curve (max curvature x length about 11), shape (..., 2)."""
    return np.stack([u + 0.2 * np.sin(np.pi * u), 0.5 * np.sin(np.pi * u) + 0.3 * u], -1)


def helix_path_3d(u: np.ndarray) -> np.ndarray:
    """Three quarters of a rising helix (max curvature x length about 5), shape (..., 3)."""
    a = 1.5 * np.pi * u
    return np.stack([0.5 * np.cos(a), 0.5 * np.sin(a), 0.3 * u + 0.2 * u**2], -1)


def sharp_path_2d(u: np.ndarray) -> np.ndarray:
    """A planar curve with a tight turn near u = 0.8 (max curvature x length about 37)."""
    s1, s2 = np.sin(np.pi * u), np.sin(2 * np.pi * u)
    return np.stack([u + 0.3 * s1, 0.5 * s1 + 0.2 * u**2 - 0.1 * s2], -1)


def bump_path_2d(u: np.ndarray) -> np.ndarray:
    """An arch that ends at the height it started: start == goal in dimension 1."""
    return np.stack([u, 0.5 * np.sin(np.pi * u)], -1)


def circle_path_2d(u: np.ndarray) -> np.ndarray:
    """A full unit circle: start == goal in every dimension (a closed path)."""
    a = 2 * np.pi * u
    return np.stack([np.cos(a), np.sin(a)], -1)


PATHS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "curved_2d": curved_path_2d,
    "helix_3d": helix_path_3d,
    "sharp_2d": sharp_path_2d,
    "bump_2d": bump_path_2d,
    "circle_2d": circle_path_2d,
}
TIMINGS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "minimum_jerk": minimum_jerk,
    "bounded_speed": bounded_speed,
}


@dataclass(frozen=True)
class Demo:
    """One sampled demonstration: ``times (K,)`` and ``positions (K, d)`` (float64 numpy)."""

    times: np.ndarray
    positions: np.ndarray

    @property
    def dt(self) -> float:
        return float(self.times[1] - self.times[0])

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])

    @property
    def length(self) -> float:
        """Chord length of the samples (close to the arc length for dense data)."""
        return float(np.linalg.norm(np.diff(self.positions, axis=0), axis=1).sum())

    def batch(self, dtype: torch.dtype = torch.float64) -> tuple[torch.Tensor, torch.Tensor]:
        """``positions (1, K, d)`` and ``timestamps (1, K)`` tensors."""
        pos = torch.as_tensor(self.positions, dtype=dtype)[None]
        t = torch.as_tensor(self.times, dtype=dtype)[None]
        return pos, t


def make_demo(
    path: str | Callable = "curved_2d",
    timing: str | Callable = "minimum_jerk",
    n_samples: int = 200,
    duration: float = 1.0,
) -> Demo:
    """Sample ``path(timing(t / duration))`` at ``n_samples`` uniform times in [0, duration]."""
    path_fn = PATHS[path] if isinstance(path, str) else path
    timing_fn = TIMINGS[timing] if isinstance(timing, str) else timing
    t = np.linspace(0.0, duration, n_samples)
    return Demo(t, path_fn(timing_fn(t / duration)))


def analytic_length(path: str | Callable, n: int = 200_001) -> float:
    """Arc length of a path over u in [0, 1] by a very fine polyline."""
    path_fn = PATHS[path] if isinstance(path, str) else path
    y = path_fn(np.linspace(0.0, 1.0, n))
    return float(np.linalg.norm(np.diff(y, axis=0), axis=1).sum())


# --- time warps ---------------------------------------------------------------------------------


def retime(
    times: np.ndarray, positions: np.ndarray, sigma: Callable, new_times: np.ndarray
) -> np.ndarray:
    """Positions of the warped trajectory ``y(sigma(t'))`` at ``new_times``.

    ``y`` is the cubic spline (not-a-knot) through the samples; ``sigma`` maps new times to old
    times and is clipped to the sampled interval.

    Returns
    -------
    ndarray, shape (len(new_times), d)
    """
    old = np.clip(sigma(np.asarray(new_times)), times[0], times[-1])
    return CubicSpline(times, positions, axis=0)(old)


def paper_warp(t_new: np.ndarray) -> np.ndarray:
    """Sec. 6.1 warp, new -> old time: ``sigma(t') = exp((t' + 1)^2 - 2) - exp(-1)``.

    ``sigma'(t') = 2 (t' + 1) exp((t' + 1)^2 - 2)`` is the factor the speed is multiplied by.
    """
    return np.exp((np.asarray(t_new) + 1.0) ** 2 - 2.0) - math.exp(-1.0)


def paper_warp_duration(old_duration: float) -> float:
    """New duration ``T`` of the paper's warp: the root of ``sigma(T) = old_duration``."""
    return math.sqrt(2.0 + math.log(old_duration + math.exp(-1.0))) - 1.0


def random_speed_warp(
    amplitudes, phases, scale: float, old_duration: float, n_grid: int = 4001
) -> tuple[Callable, float]:
    """A smooth random warp whose speed factor at old time ``t`` is ``r(t) > 0``.

    ``r(t) = scale * exp(sum_j a_j sin(j pi t / T + b_j))``; the new time is
    ``t'(t) = int_0^t dt / r``, inverted on a fine grid by a cubic spline.

    Returns
    -------
    sigma : callable, new time -> old time
    new_duration : float
    """
    tg = np.linspace(0.0, old_duration, n_grid)
    u = tg / old_duration
    log_r = sum(
        a * np.sin((j + 1) * np.pi * u + b)
        for j, (a, b) in enumerate(zip(amplitudes, phases, strict=True))
    )
    r = scale * np.exp(log_r)
    t_new = cumulative_trapezoid(1.0 / r, tg, initial=0.0)
    return CubicSpline(t_new, tg), float(t_new[-1])


def warp_demo(demo: Demo, sigma: Callable, new_duration: float, dt: float | None = None) -> Demo:
    """Sample the warped demonstration at (at most) the original time step.

    The new samples are uniform on ``[0, new_duration]`` with ``ceil(new_duration / dt) + 1``
    points, so the step is ``<= dt`` and the last sample is the goal.
    """
    dt = demo.dt if dt is None else dt
    n = int(math.ceil(new_duration / dt - 1e-9)) + 1
    t_new = np.linspace(0.0, new_duration, n)
    return Demo(t_new, retime(demo.times, demo.positions, sigma, t_new))


def insert_pause(demo: Demo, index: int, pause: float) -> Demo:
    """Hold the position of sample ``index`` for ``pause`` seconds (extra samples at ``dt``)."""
    n = int(round(pause / demo.dt))
    pos = np.concatenate(
        [
            demo.positions[: index + 1],
            np.repeat(demo.positions[index : index + 1], n, 0),
            demo.positions[index + 1 :],
        ]
    )
    return Demo(np.arange(len(pos)) * demo.dt, pos)


# --- comparisons ---------------------------------------------------------------------------------


def rel_change(new, ref) -> float:
    """``||new - ref|| / ||ref||`` (Frobenius norms over all entries)."""
    new = torch.as_tensor(new, dtype=torch.float64)
    ref = torch.as_tensor(ref, dtype=torch.float64)
    return float(torch.linalg.vector_norm(new - ref) / torch.linalg.vector_norm(ref))


def at_arc_fractions(positions, fractions: np.ndarray) -> np.ndarray:
    """Points of a polyline ``(K, d)`` at normalised arc lengths ``fractions`` (linear interp)."""
    y = np.asarray(positions, dtype=np.float64)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(y, axis=0), axis=1))])
    return np.stack([np.interp(fractions * s[-1], s, y[:, i]) for i in range(y.shape[1])], -1)


def at_times(times, positions, query: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``positions (K, d)`` over ``times (K,)`` at ``query`` times."""
    t = np.asarray(times, dtype=np.float64)
    y = np.asarray(positions, dtype=np.float64)
    return np.stack([np.interp(query, t, y[:, i]) for i in range(y.shape[1])], -1)


def rollout_piece(rollout, b: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Valid ``times (n,)`` and ``positions (n, d)`` of trajectory ``b`` of a Rollout."""
    n = int(rollout.lengths[b])
    return (
        rollout.times[b, :n].detach().cpu().double().numpy(),
        rollout.positions[b, :n].detach().cpu().double().numpy(),
    )


def pad_batch(
    demos: list[Demo], k_max: int | None = None, dtype: torch.dtype = torch.float64, fill=np.nan
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Ragged batch of demos: padding holds garbage (``fill`` positions, timestamps -7)."""
    k_max = k_max or max(len(d.times) for d in demos)
    dim = max(d.positions.shape[1] for d in demos)
    pos = torch.full((len(demos), k_max, dim), fill, dtype=dtype)
    t = torch.full((len(demos), k_max), -7.0, dtype=dtype)
    for i, d in enumerate(demos):
        pos[i, : len(d.times)] = 0.0  # missing dimensions of lower-dimensional demos are zero
        pos[i, : len(d.times), : d.positions.shape[1]] = torch.as_tensor(d.positions, dtype=dtype)
        t[i, : len(d.times)] = torch.as_tensor(d.times, dtype=dtype)
    return pos, t, torch.tensor([len(d.times) for d in demos])


# --- fixtures ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def single_thread():
    """Run a module's tiny-tensor math on one intra-op thread (restored afterwards).

    The primitives tests work on a few trajectories at a time; on a shared 2-core machine
    torch's thread pool makes such loops (Algorithm 1 has ~1000 small steps) many times slower.
    """
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(params=DTYPES, ids=["float32", "float64"])
def dtype(request) -> torch.dtype:
    """Both floating dtypes the library supports."""
    return request.param


@pytest.fixture(scope="session")
def kit() -> SimpleNamespace:
    """The helpers above as one namespace (``kit.make_demo(...)``, ``kit.paper_warp``, ...)."""
    return SimpleNamespace(
        Demo=Demo,
        PATHS=PATHS,
        TIMINGS=TIMINGS,
        make_demo=make_demo,
        analytic_length=analytic_length,
        minimum_jerk=minimum_jerk,
        bounded_speed=bounded_speed,
        retime=retime,
        paper_warp=paper_warp,
        paper_warp_duration=paper_warp_duration,
        random_speed_warp=random_speed_warp,
        warp_demo=warp_demo,
        insert_pause=insert_pause,
        rel_change=rel_change,
        at_arc_fractions=at_arc_fractions,
        at_times=at_times,
        rollout_piece=rollout_piece,
        pad_batch=pad_batch,
    )


@pytest.fixture(scope="session")
def demo_2d() -> Demo:
    """Curved planar path, minimum-jerk timing, 200 samples over 1 s."""
    return make_demo("curved_2d", "minimum_jerk")


@pytest.fixture(scope="session")
def demo_3d() -> Demo:
    """Helix in 3-D, minimum-jerk timing, 200 samples over 1 s."""
    return make_demo("helix_3d", "minimum_jerk")


@pytest.fixture(scope="session")
def demo_bounded_2d() -> Demo:
    """Curved planar path whose speed stays in [0.5, 1.5] x its mean, 200 samples over 1 s."""
    return make_demo("curved_2d", "bounded_speed")


@pytest.fixture(autouse=True)
def _isolated_logging():
    """Every test starts with the logging configuration of a fresh process.

    The command-line tools configure logging when they run (Hydra's job logging, console
    handlers on stderr); a test that runs one in this process must not leave its handlers and
    levels to the next test, whose messages would then appear on its captured stderr.
    """
    root, package = logging.getLogger(), logging.getLogger("aldmp_torch")
    saved = (root.level, list(root.handlers), package.level, list(package.handlers))
    yield
    for handler in list(root.handlers):
        if handler not in saved[1] and not type(handler).__module__.startswith("_pytest"):
            root.removeHandler(handler)
            handler.close()
    root.setLevel(saved[0])
    package.setLevel(saved[2])
    for handler in list(package.handlers):
        if handler not in saved[3]:
            package.removeHandler(handler)


# --- one ONNX feature export per configuration and session --------------------------------------


@pytest.fixture(scope="session", autouse=True)
def _one_feature_export_per_configuration():
    """Export each feature configuration's ONNX graph once per test session.

    The torch exporter (``torch.export`` + onnxscript) takes tens of seconds for the AL-DMP and
    DMP graphs, and the export tests build many models that share a feature configuration. The
    graph is a function of the transformer's class, parameters and ``n_dims_`` only
    (:class:`~aldmp_torch.features.graph.FeatureGraph` reads nothing else), so the first real
    export of a configuration is reused by the later models of the session: written to their
    folders byte for byte, with its manifest entry.
    """
    import copy
    import json
    from pathlib import Path

    from aldmp_torch.export import standalone

    real = standalone.export_features_onnx
    done: dict[str, tuple[bytes, dict]] = {}

    def export_once(transformer, path):
        key = json.dumps(
            [
                type(transformer).__module__,
                type(transformer).__qualname__,
                transformer.get_params(deep=False),
                int(transformer.n_dims_),
            ],
            sort_keys=True,
            default=str,
        )
        path = Path(path)
        if key not in done:
            entry = real(transformer, path)
            done[key] = (path.read_bytes(), entry)
        data, entry = done[key]
        path.write_bytes(data)
        return {**copy.deepcopy(entry), "file": path.name}

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(standalone, "export_features_onnx", export_once)
        yield


# --- MLflow stores --------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def _store_template(tmp_path_factory):
    """One SQLite MLflow store with its tables, made once a session: MLflow creates a new
    store's tables by running every schema migration (1.2-2.3 s a store on this machine,
    against 0.05 s to copy the file and open it)."""
    from mlflow.tracking import MlflowClient

    path = tmp_path_factory.mktemp("store_template") / "mlflow.db"
    MlflowClient(tracking_uri=f"sqlite:///{path}").search_experiments()
    return path


@pytest.fixture(scope="session")
def new_store(_store_template) -> Callable:
    """``new_store(path)``: a new, empty SQLite MLflow store at ``path`` (a ``.db`` file, or a
    folder for ``folder/mlflow.db``), as a ``sqlite:///`` URI: a copy of the session's template,
    what MLflow itself creates there (the schema and the Default experiment, no runs). MLflow
    puts the Default experiment's artifacts in ``./mlruns/0`` of the working folder at the
    store's creation, so the copy's Default experiment is pointed there too. Tests of the
    creation of a store (the default store of ``aldmp-run``, two runs creating one) let MLflow
    create it."""
    import shutil
    import sqlite3
    from pathlib import Path

    def make(path) -> str:
        path = Path(path)
        if path.suffix != ".db":
            path = path / "mlflow.db"
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(_store_template, path)
        with sqlite3.connect(path) as db:
            db.execute(
                "UPDATE experiments SET artifact_location = ? WHERE experiment_id = 0",
                (str(Path.cwd() / "mlruns" / "0"),),
            )
        return f"sqlite:///{path}"

    return make
