"""Cubic B-spline trajectory features: least-squares control points over normalised time.

The spline has ``n_basis`` control points per dimension on a clamped uniform knot vector over
``u = (t - t0) / T`` in [0, 1] (the B-spline representation the paper compares against, ref. 31).
Each trajectory is resampled at ``n_resample`` points uniform in ``u`` (cubic Hermite
interpolation), so the whole batch shares one design matrix and is solved by one matrix product.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor

from ..errors import ConfigError, TrajectoryProblem
from ._batch import _gather_last, coerce_inputs, hermite_resample, prepare_batch, raise_or_keep
from ._params import TensorParams, nan_invalid, resample_size, run_chunked, scatter_deferred
from .basis import basis_projection, bspline_basis, design_matrix

__all__ = [
    "BSplineConfig",
    "BSplineParams",
    "fit_bspline",
    "evaluate_bspline",
    "bspline_basis",
    "bspline_projection",
    "bspline_core",
]


@dataclass(frozen=True)
class BSplineConfig:
    """Options of the B-spline fit: ``n_basis`` control points, ``degree`` (3 = cubic)."""

    n_basis: int = 20
    degree: int = 3
    n_resample: int | None = None
    regularization: float = 1e-8
    min_samples: int = 3

    @property
    def resample_size(self) -> int:
        """Resampled points of the fit, ``n_resample or max(100, 5 n_basis)``."""
        return resample_size(self.n_resample, self.n_basis)

    @property
    def basis(self) -> str:
        """The basis family (:data:`~aldmp_torch.primitives.basis.BASES`) of the control points."""
        return "bspline"

    @property
    def basis_options(self) -> dict:
        return {"degree": self.degree}

    def check(self) -> BSplineConfig:
        if self.degree < 1:
            raise ConfigError("degree must be >= 1")
        if self.n_basis < self.degree + 1:
            raise ConfigError(f"n_basis must be >= degree + 1 = {self.degree + 1}")
        if self.n_resample is not None and self.n_resample < 4:
            raise ConfigError("n_resample must be >= 4")
        return self


@dataclass
class BSplineParams(TensorParams):
    """Fitted B-splines: ``control_points (B, d, N)``, start time ``t0 (B,)``, ``duration (B,)``."""

    control_points: Tensor
    t0: Tensor
    duration: Tensor
    valid: Tensor
    problems: list[TrajectoryProblem] = field(default_factory=list)
    config: BSplineConfig = field(default_factory=BSplineConfig)

    @property
    def dim(self) -> int:
        return int(self.control_points.shape[1])


def bspline_projection(
    cfg: BSplineConfig, dtype: torch.dtype, device=None
) -> tuple[Tensor, Tensor]:
    """The resampling grid ``u`` (J,) uniform in normalised time and the ridge projection
    ``P`` (J, N) of the control points, ``c = P^T y(u)`` (shared by every backend)."""
    u = torch.linspace(0.0, 1.0, cfg.resample_size, dtype=dtype, device=device)
    proj = basis_projection(cfg.basis, u, cfg.n_basis, cfg.regularization, **cfg.basis_options)
    return u, proj


def bspline_core(pos: Tensor, t: Tensor, n: Tensor, u: Tensor, proj: Tensor):
    """The B-spline fit of a prepared batch (shapes only, no branches: it traces).

    The C1 Hermite interpolant of each trajectory over its timestamps, resampled at
    ``t0 + u T``, projected onto the basis.

    Parameters
    ----------
    pos : Tensor, shape (B, K, d)
        Positions, padding filled with the last sample (``_batch.prepare_batch``).
    t : Tensor, shape (B, K)
        Timestamps, strictly increasing over the whole padded length.
    n : Tensor, shape (B,)
    u, proj : Tensor
        From :func:`bspline_projection`.

    Returns
    -------
    control_points : Tensor, shape (B, d, N)
    t0, duration : Tensor, shape (B,)
    """
    t0 = t[:, 0]
    duration = _gather_last(t, n) - t0
    y, _, _ = hermite_resample(pos, t, n, t0.unsqueeze(1) + u.unsqueeze(0) * duration.unsqueeze(1))
    return torch.einsum("bjd,jn->bdn", y, proj), t0, duration


def fit_bspline(
    positions: Tensor,
    timestamps: Tensor | None = None,
    lengths: Tensor | None = None,
    config: BSplineConfig | None = None,
    *,
    dt: float = 1.0,
    on_error: str = "raise",
    chunk_size: int | None = None,
    backend: str = "auto",
) -> BSplineParams:
    """Least-squares cubic B-spline control points over normalised time, batched.

    Parameters
    ----------
    positions : Tensor, shape (B, K, d)
    timestamps : Tensor, shape (B, K), optional
    lengths : Tensor, shape (B,), optional
    config : BSplineConfig, optional
    dt : float
    on_error : {"raise", "skip"}
    chunk_size : int, optional
        Trajectories processed at once (default 8192 on CPU, where large temporaries are slow
        to allocate, also on the fused kernels, and 131072 on GPUs); results do not depend on
        it.
    backend : {"auto", "torch", "numba"}
        ``"torch"``: batched tensor operations (any device, differentiable). ``"numba"``: the
        fused CPU kernel of ``_time_kernel.py`` (validation, Bessel tangents and the resampling
        in one pass per trajectory, float64 inside; the projection stays in torch; same results
        to rounding, trajectories it cannot fit with certainty are left to the torch code).
        ``"auto"``: the kernel for CPU tensors that need no gradient when numba is installed.

    Returns
    -------
    BSplineParams
    """
    from ._time_kernel import KERNEL_CHUNK_SIZE, use_time_kernel  # numba loads on first use

    if not torch.is_tensor(positions):
        positions = torch.as_tensor(positions)
    if chunk_size is None and positions.dim() == 3 and use_time_kernel(backend, positions):
        chunk_size = KERNEL_CHUNK_SIZE
    return run_chunked(
        _fit_bspline_chunk,
        positions,
        timestamps,
        lengths,
        chunk_size,
        on_error=on_error,
        dt=dt,
        config=config,
        backend=backend,
    )


def _fit_bspline_chunk(
    positions: Tensor,
    timestamps: Tensor | None = None,
    lengths: Tensor | None = None,
    config: BSplineConfig | None = None,
    *,
    dt: float = 1.0,
    on_error: str = "raise",
    backend: str = "torch",
) -> BSplineParams:
    """One chunk of :func:`fit_bspline`."""
    cfg = (config or BSplineConfig()).check()
    if backend != "torch":
        from ._time_kernel import use_time_kernel

        positions, timestamps, lengths = coerce_inputs(positions, timestamps, lengths, dt=dt)
        if use_time_kernel(backend, positions):
            return _fit_bspline_kernel(positions, timestamps, lengths, cfg, dt, on_error)
    batch = prepare_batch(positions, timestamps, lengths, dt=dt, min_samples=cfg.min_samples)
    raise_or_keep(batch.problems, on_error)
    pos = batch.positions
    u, proj = bspline_projection(cfg, pos.dtype, pos.device)
    cp, t0, duration = bspline_core(pos, batch.timestamps, batch.lengths, u, proj)
    cp, t0, duration = nan_invalid(batch.valid, cp, t0, duration)
    return BSplineParams(cp, t0, duration, batch.valid, batch.problems, cfg)


def _fit_bspline_kernel(positions, timestamps, lengths, cfg: BSplineConfig, dt, on_error):
    """One chunk by the fused CPU kernel; trajectories it defers are fitted by the torch code."""
    from ._time_kernel import VALUES, run_time_kernel

    raise_or_keep([], on_error)  # validates on_error before any work
    b, k, d = positions.shape
    if b == 0 or k < max(cfg.min_samples, 3):  # nothing the kernel could fit
        return _fit_bspline_chunk(positions, timestamps, lengths, cfg, dt=dt, on_error=on_error)
    dtype = positions.dtype
    n_out = cfg.resample_size
    y, _, ok = run_time_kernel(
        positions, timestamps, lengths, dt=dt, min_samples=cfg.min_samples, n_out=n_out, what=VALUES
    )
    _, proj = bspline_projection(cfg, dtype)
    cp = (y.reshape(b * d, n_out) @ proj).reshape(b, d, -1)
    if timestamps is None:
        t0 = torch.zeros(b, dtype=dtype)
        duration = (lengths - 1).clamp_min(0).to(dtype) * dt
    else:
        t0 = timestamps[:, 0].clone()
        duration = _gather_last(timestamps, lengths) - t0
    results = {
        "control_points": cp,
        "t0": t0,
        "duration": duration,
        "valid": torch.ones(b, dtype=torch.bool),
    }
    problems = scatter_deferred(
        results,
        ok,
        lambda idx: _fit_bspline_chunk(
            positions[idx],
            None if timestamps is None else timestamps[idx],
            lengths[idx],
            cfg,
            dt=dt,
            on_error="skip",
        ),
    )
    raise_or_keep(problems, on_error)
    return BSplineParams(**results, problems=problems, config=cfg)


def evaluate_bspline(params: BSplineParams, n_samples: int = 100) -> Tensor:
    """Evaluate fitted B-splines at ``n_samples`` points uniform in normalised time.

    Returns
    -------
    Tensor, shape (B, n_samples, d)
    """
    cp = params.control_points
    u = torch.linspace(0.0, 1.0, n_samples, dtype=cp.dtype, device=cp.device)
    cfg = params.config
    basis = design_matrix(cfg.basis, u, cfg.n_basis, **cfg.basis_options)
    return torch.einsum("jn,bdn->bjd", basis, cp)
