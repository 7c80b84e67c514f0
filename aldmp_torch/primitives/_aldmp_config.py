"""Options and results of the AL-DMP fit: :class:`ALDMPConfig` and :class:`ALDMPParams`."""

from __future__ import annotations

from dataclasses import dataclass, field

from torch import Tensor

from ..errors import ConfigError, TrajectoryProblem
from ._params import TensorParams, resample_size
from ._scaling import SCALINGS

__all__ = ["ALDMPConfig", "ALDMPParams", "INTERPOLATIONS"]

INTERPOLATIONS = ("spline", "hermite", "penalized")


@dataclass(frozen=True)
class ALDMPConfig:
    """Constants and estimation options of an AL-DMP.

    Parameters
    ----------
    n_basis : int
        Number N of basis functions of the forcing term (eq. 4).
    n_speed_basis : int
        Number M of basis functions of the speed profile (eq. 27).
    alpha_z, beta_z : float
        Gains of eq. (9); ``beta_z=None`` means ``alpha_z / 4`` (critical damping).
    alpha_x : float
        Phase decay (eq. 11); the phase runs from 1 to ``exp(-alpha_x)``.
    scaling : {"length", "goal", "none"}
        Diagonal amplitude of the forcing term (eq. 4). ``"goal"`` is the paper's ``g - y0``; it
        divides by zero when a trajectory ends where it started in some coordinate, so the
        default ``"length"`` scales every dimension by the path length ``L`` instead (always
        positive, and it makes the weights invariant to a uniform scaling of the path).
        ``"none"`` uses 1.
    method : {"uniform", "adaptive"}
        How the arc-length derivatives are estimated (see the module docstring).
    delta : float
        Adaptive method only: minimal arc-length step of eq. (20), as a fraction of ``L``.
    n_resample : int or None
        Uniform method only: samples along ``s / L``; None means ``max(100, 5 N, 5 M)``. It does
        not depend on the input length, so weights of different batches are comparable.
    interpolation : {"spline", "hermite", "penalized"}
        Uniform method only: the curve over arc length whose derivatives are used, the C2
        cubic spline through the (thinned) samples (second derivatives second-order accurate;
        default), the C1 Hermite spline with Bessel tangents (local, slightly faster,
        first-order ``y''``), or ``"penalized"``: a least-squares cubic spline through every
        moving sample, weighted by the arc length around it, with a roughness penalty
        (:mod:`._smoothing_spline`). The interpolants pass through the samples, so their
        ``y''`` (which dominates eq. 23) carries the measurement noise amplified by the inverse
        square of the sample spacing, and which samples the thinning keeps moves the weights;
        the penalised spline averages the noise and has no such yes/no decision (no thinning).
        Torch only (``backend="auto"`` uses torch for it).
    spline_intervals : int or None
        ``"penalized"`` only: uniform knot intervals over ``s / L``; None means half the
        resampling size, ``resample_size // 2``.
    spline_bandwidth : float
        ``"penalized"`` only: smoothing bandwidth as a fraction of ``L``; the roughness penalty
        is ``lambda = spline_bandwidth ** 4`` (the equivalent kernel of a smoothing spline is
        about ``lambda ** 0.25`` wide). Features shorter than it are flattened.
    min_step : float or None
        Uniform method only: samples are thinned to about one per ``min_step * L`` of arc length
        before the interpolation, so that densely sampled slow stretches (the ends of
        point-to-point movements) do not amplify measurement noise; None means half the
        resampling step, ``0.5 / (n_resample - 1)``; 0 disables thinning.
    regularization : float
        Ridge term of the least-squares problems (21) and (28), relative to the mean diagonal of
        the normal matrix.
    stationary_threshold : float
        Segments shorter than this fraction of the mean chord ``L / (K - 1)`` are stationary
        (pauses, or the still ends of point-to-point movements) and their end samples are
        dropped from the spatial fit (no position is lost: the chord between the kept samples
        spans them). The test is spatial, so re-timing never changes which samples are dropped. Besides real pauses this removes near-duplicate samples at the still ends
        of point-to-point movements, whose tiny chords carry no reliable derivative information
        (in float32 they would dominate the error of the weights).
    min_samples : int
        Trajectories with fewer (moving) samples are reported as invalid.
    """

    n_basis: int = 20
    n_speed_basis: int = 20
    alpha_z: float = 48.0
    beta_z: float | None = None
    alpha_x: float = 2.0
    scaling: str = "length"
    method: str = "uniform"
    delta: float = 0.01
    n_resample: int | None = None
    interpolation: str = "spline"
    spline_intervals: int | None = None
    spline_bandwidth: float = 0.02
    min_step: float | None = None
    regularization: float = 1e-8
    stationary_threshold: float = 0.03
    min_samples: int = 3

    @property
    def beta(self) -> float:
        return self.alpha_z / 4.0 if self.beta_z is None else float(self.beta_z)

    @property
    def thinning_step(self) -> float:
        """Minimal arc-length step between kept samples (uniform method), a fraction of L."""
        if self.min_step is not None:
            return float(self.min_step)
        return 0.5 / (self.resample_size - 1)

    @property
    def intervals(self) -> int:
        """Knot intervals of ``interpolation="penalized"``."""
        return self.spline_intervals or max(1, self.resample_size // 2)

    @property
    def resample_size(self) -> int:
        """Samples along ``s / L`` of the uniform method (independent of the input length)."""
        return resample_size(self.n_resample, self.n_basis, self.n_speed_basis)

    @property
    def basis(self) -> str:
        """The basis family (:data:`~aldmp_torch.primitives.basis.BASES`) of the forcing term
        and the speed profile."""
        return "gaussian"

    @property
    def basis_options(self) -> dict:
        return {"alpha_x": self.alpha_x}

    def check(self) -> ALDMPConfig:
        """Raise :class:`ConfigError` naming the first invalid option."""
        if self.n_basis < 1 or self.n_speed_basis < 1:
            raise ConfigError("n_basis and n_speed_basis must be >= 1")
        if not self.alpha_x > 0 or not self.alpha_z > 0:
            raise ConfigError("alpha_x and alpha_z must be > 0")
        if self.scaling not in SCALINGS:
            raise ConfigError(f"scaling must be one of {SCALINGS}, got {self.scaling!r}")
        if self.method not in ("uniform", "adaptive"):
            raise ConfigError(f"method must be 'uniform' or 'adaptive', got {self.method!r}")
        if not 0 < self.delta < 1:
            raise ConfigError(f"delta is a fraction of the path length in (0, 1), got {self.delta}")
        if self.n_resample is not None and self.n_resample < 4:
            raise ConfigError("n_resample must be >= 4")
        if self.interpolation not in INTERPOLATIONS:
            raise ConfigError(
                f"interpolation must be one of {INTERPOLATIONS}, got {self.interpolation!r}"
            )
        if self.spline_intervals is not None and self.spline_intervals < 1:
            raise ConfigError(f"spline_intervals must be >= 1, got {self.spline_intervals}")
        if not 0 <= self.spline_bandwidth < 1:
            raise ConfigError(
                f"spline_bandwidth is a fraction of L in [0, 1), got {self.spline_bandwidth}"
            )
        if self.min_step is not None and not 0 <= self.min_step < 0.5:
            raise ConfigError(f"min_step is a fraction of L in [0, 0.5), got {self.min_step}")
        if self.regularization < 0 or self.stationary_threshold < 0:
            raise ConfigError("regularization and stationary_threshold must be >= 0")
        if self.min_samples < 3:
            raise ConfigError("min_samples must be >= 3")
        return self


@dataclass
class ALDMPParams(TensorParams):
    """Fitted AL-DMPs of a batch (all tensors have the batch first).

    Attributes
    ----------
    weights : Tensor, shape (B, d, N)
        Forcing-term weights ``w`` (eqs. 21-23).
    speed_weights : Tensor, shape (B, M)
        Speed-profile weights ``v`` (eqs. 27-28).
    length : Tensor, shape (B,)
        Path length ``L`` (eq. 18), pauses excluded.
    goal, start : Tensor, shape (B, d)
        ``g`` (last sample) and ``y0`` (first sample).
    z0 : Tensor, shape (B, d)
        Initial state ``z = L y'(0)`` needed to integrate eqs. (9)-(10).
    amplitude : Tensor, shape (B, d)
        Diagonal of the forcing-term scaling actually used (see ``ALDMPConfig.scaling``).
    duration : Tensor, shape (B,)
        Duration ``T`` of the demonstration.
    pause_duration : Tensor, shape (B,)
        Time spent in skipped stationary segments.
    valid : Tensor, shape (B,) bool
        False for trajectories that could not be fitted (their values are NaN).
    problems : list of TrajectoryProblem
    config : ALDMPConfig
    """

    weights: Tensor
    speed_weights: Tensor
    length: Tensor
    goal: Tensor
    start: Tensor
    z0: Tensor
    amplitude: Tensor
    duration: Tensor
    pause_duration: Tensor
    valid: Tensor
    problems: list[TrajectoryProblem] = field(default_factory=list)
    config: ALDMPConfig = field(default_factory=ALDMPConfig)

    @property
    def dim(self) -> int:
        return int(self.weights.shape[1])
