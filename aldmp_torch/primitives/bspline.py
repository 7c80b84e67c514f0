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
from ._batch import _gather_last, hermite_resample, prepare_batch, raise_or_keep
from ._params import TensorParams, nan_invalid, run_chunked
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
        to allocate, and 131072 on GPUs); results do not depend on it.

    Returns
    -------
    BSplineParams
    """
    return run_chunked(
        _fit_bspline_chunk,
        positions,
        timestamps,
        lengths,
        chunk_size,
        on_error=on_error,
        dt=dt,
        config=config,
    )


def _fit_bspline_chunk(
    positions: Tensor,
    timestamps: Tensor | None = None,
    lengths: Tensor | None = None,
    config: BSplineConfig | None = None,
    *,
    dt: float = 1.0,
    on_error: str = "raise",
) -> BSplineParams:
    """One chunk of :func:`fit_bspline`."""
    cfg = (config or BSplineConfig()).check()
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
