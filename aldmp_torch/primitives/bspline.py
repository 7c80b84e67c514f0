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
from ._params import TensorParams, nan_invalid, run_chunked, scatter_deferred
from .basis import ridge_projection

__all__ = ["BSplineConfig", "BSplineParams", "fit_bspline", "evaluate_bspline", "bspline_basis"]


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
        return self.n_resample or max(100, 5 * self.n_basis)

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


def bspline_basis(u: Tensor, n_basis: int, degree: int = 3) -> Tensor:
    """Clamped uniform B-spline basis functions at ``u`` in [0, 1] (Cox-de Boor recursion).

    Parameters
    ----------
    u : Tensor, shape (J,)

    Returns
    -------
    Tensor, shape (J, n_basis); rows sum to one.
    """
    p = degree
    n_inner = n_basis - p - 1
    inner = torch.linspace(0.0, 1.0, n_inner + 2, dtype=u.dtype, device=u.device)[1:-1]
    knots = torch.cat([u.new_zeros(p + 1), inner, u.new_ones(p + 1)])
    uu = u.clamp(0.0, 1.0).unsqueeze(-1)
    # Degree 0: indicator of the knot span (the last span is closed at u = 1).
    left, right = knots[:-1], knots[1:]
    basis = ((uu >= left) & (uu < right)).to(u.dtype)
    last_span = int(torch.nonzero(right > left).flatten()[-1])
    basis[:, last_span] = torch.where(u >= 1.0, torch.ones_like(u), basis[:, last_span])
    for q in range(1, p + 1):
        n_fun = basis.shape[1] - 1
        k0, kq = knots[:n_fun], knots[q : q + n_fun]
        k1, kq1 = knots[1 : 1 + n_fun], knots[q + 1 : q + 1 + n_fun]
        d1, d2 = kq - k0, kq1 - k1
        a = torch.where(d1 > 0, (uu - k0) / torch.where(d1 > 0, d1, 1.0), 0.0)
        c = torch.where(d2 > 0, (kq1 - uu) / torch.where(d2 > 0, d2, 1.0), 0.0)
        basis = a * basis[:, :-1] + c * basis[:, 1:]
    return basis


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
    pos, t, n = batch.positions, batch.timestamps, batch.lengths
    b, k, d = pos.shape
    t0 = t[:, 0]
    duration = _gather_last(t, n) - t0
    n_out = cfg.resample_size
    u = torch.linspace(0.0, 1.0, n_out, dtype=pos.dtype, device=pos.device)
    y, _, _ = hermite_resample(pos, t, n, t0.unsqueeze(1) + u.unsqueeze(0) * duration.unsqueeze(1))
    proj = ridge_projection(bspline_basis(u, cfg.n_basis, cfg.degree), cfg.regularization)
    cp = torch.einsum("bjd,jn->bdn", y, proj)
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
    u = torch.linspace(0.0, 1.0, n_out, dtype=dtype)
    proj = ridge_projection(bspline_basis(u, cfg.n_basis, cfg.degree), cfg.regularization)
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
    basis = bspline_basis(u, params.config.n_basis, params.config.degree)
    return torch.einsum("jn,bdn->bjd", basis, cp)
