r"""Estimation of standard (time-parametrised) DMPs, eqs. (1)-(4).

.. math::

    \tau \dot z = \alpha_z(\beta_z(g - y) - z) + F(x), \quad \tau \dot y = z,
    \quad \tau \dot x = -\alpha_x x,

with ``tau`` the duration of the demonstration. The forcing-term targets
``F = tau^2 y_ddot - alpha_z (beta_z (g - y) - tau y_dot)`` are computed on the C2 cubic spline
through the samples over normalised time ``u = (t - t_0) / tau``, resampled at ``n_resample``
points uniform in ``u`` so that the whole batch shares one phase grid and one design matrix. In
``u`` the targets read ``F = y_uu - alpha_z (beta_z (g - y) - y_u)``: ``tau`` cancels.

The result is continuous in the data: the spline's second derivative is continuous at the samples,
so a resampling point that falls on a sample gives the same target whichever side rounding puts it
on (the C1 Hermite interpolant used before jumped there: scaling the timestamps of an MSR
recording by ``1 + 1e-12`` moved its weights by up to 29 %). Time is made relative to the first
sample in the precision the timestamps were given in, and the whole fit runs in float64 whatever
the input dtype: float32 cannot hold the second differences of densely sampled recordings (a
trajectory of 5e4 samples lost 26 % of its weights to rounding), nor squared chords of
coordinates of 1e30. Results are cast back to the input dtype; a row that dtype cannot represent
is reported, never returned as valid.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field

import torch
from torch import Tensor

from ..errors import ConfigError, TrajectoryProblem
from ._batch import (
    _gather_last,
    cast_results,
    chord_arc_length,
    coerce_inputs,
    hermite_resample,
    mark_bad,
    prepare_batch,
    raise_or_keep,
)
from ._linalg import EAGER, Solvers
from ._params import TensorParams, nan_invalid, resample_size, run_chunked
from ._scaling import SCALINGS, amplitude_of, scaling_problems, warn_ill_conditioned
from ._spline import spline_tangents
from .basis import basis_projection

__all__ = ["DMPConfig", "DMPParams", "fit_dmp", "dmp_core", "dmp_path", "dmp_projection"]


@dataclass(frozen=True)
class DMPConfig:
    """Constants and estimation options of a standard DMP (see :class:`ALDMPConfig`)."""

    n_basis: int = 20
    alpha_z: float = 48.0
    beta_z: float | None = None
    alpha_x: float = 2.0
    scaling: str = "length"
    n_resample: int | None = None
    regularization: float = 1e-8
    min_samples: int = 3

    @property
    def beta(self) -> float:
        return self.alpha_z / 4.0 if self.beta_z is None else float(self.beta_z)

    @property
    def resample_size(self) -> int:
        """Resampled points of the fit, ``n_resample or max(100, 5 n_basis)``."""
        return resample_size(self.n_resample, self.n_basis)

    @property
    def basis(self) -> str:
        """The basis family (:data:`~aldmp_torch.primitives.basis.BASES`) of the forcing term."""
        return "gaussian"

    @property
    def basis_options(self) -> dict:
        return {"alpha_x": self.alpha_x}

    def check(self) -> DMPConfig:
        if self.n_basis < 1:
            raise ConfigError("n_basis must be >= 1")
        if not self.alpha_x > 0 or not self.alpha_z > 0:
            raise ConfigError("alpha_x and alpha_z must be > 0")
        if self.scaling not in SCALINGS:
            raise ConfigError(f"scaling must be one of {SCALINGS}, got {self.scaling!r}")
        if self.n_resample is not None and self.n_resample < 4:
            raise ConfigError("n_resample must be >= 4")
        if self.min_samples < 3:
            raise ConfigError("min_samples must be >= 3")
        return self


@dataclass
class DMPParams(TensorParams):
    """Fitted DMPs of a batch.

    Attributes
    ----------
    weights : Tensor, shape (B, d, N)
    goal, start : Tensor, shape (B, d)
    z0 : Tensor, shape (B, d)
        Initial ``z = tau y_dot(0)``.
    tau : Tensor, shape (B,)
        Duration of the demonstration.
    amplitude : Tensor, shape (B, d)
        Diagonal scaling of eq. (4) actually used.
    length : Tensor, shape (B,)
        Path length (used by ``scaling="length"``).
    valid : Tensor, shape (B,) bool
    problems : list of TrajectoryProblem
    config : DMPConfig
    """

    weights: Tensor
    goal: Tensor
    start: Tensor
    z0: Tensor
    tau: Tensor
    amplitude: Tensor
    length: Tensor
    valid: Tensor
    problems: list[TrajectoryProblem] = field(default_factory=list)
    config: DMPConfig = field(default_factory=DMPConfig)

    @property
    def dim(self) -> int:
        return int(self.weights.shape[1])


def fit_dmp(
    positions: Tensor,
    timestamps: Tensor | None = None,
    lengths: Tensor | None = None,
    config: DMPConfig | None = None,
    *,
    dt: float = 1.0,
    on_error: str = "raise",
    chunk_size: int | None = None,
    backend: str = "auto",
) -> DMPParams:
    """Estimate standard DMPs for a batch of trajectories (eqs. 1-4, ``tau`` = duration).

    Parameters
    ----------
    positions : Tensor, shape (B, K, d)
    timestamps : Tensor, shape (B, K), optional
    lengths : Tensor, shape (B,), optional
    config : DMPConfig, optional
    dt : float
        Time step when ``timestamps`` is None.
    on_error : {"raise", "skip"}
        As in :func:`fit_aldmp`.
    chunk_size : int, optional
        Trajectories processed at once (default 8192 on CPU, where large temporaries are slow
        to allocate, also on the fused kernels, and 131072 on GPUs); results do not depend on
        it.
    backend : {"auto", "torch", "numba"}
        ``"torch"``: batched tensor operations (any device, differentiable). ``"numba"``: the
        fused CPU kernel of ``_time_kernel.py`` (validation, the spline over normalised time and
        the forcing targets in one pass per trajectory, float64 as here; the projection stays in
        torch; same results to rounding, trajectories it cannot fit with certainty are left to
        the torch code). On the kernel, trajectories sampled uniformly in time (``dt``, or
        timestamps equally spaced to float64 rounding) of a length that at least as many
        trajectories of the batch share take a linear fast path: the same fit as one matrix
        product per length (:func:`uniform_operator`). ``"auto"``: the kernel for CPU tensors
        that need no gradient when numba is installed.

    Returns
    -------
    DMPParams
    """
    from ._time_kernel import KERNEL_CHUNK_SIZE, use_time_kernel

    if not torch.is_tensor(positions):
        positions = torch.as_tensor(positions)
    fast_lengths = None
    if positions.dim() == 3 and use_time_kernel(backend, positions):
        chunk_size = KERNEL_CHUNK_SIZE if chunk_size is None else chunk_size
        fast_lengths = _fast_lengths(positions, lengths, (config or DMPConfig()).check())
    params = run_chunked(
        _fit_dmp_chunk,
        positions,
        timestamps,
        lengths,
        chunk_size,
        on_error=on_error,
        dt=dt,
        config=config,
        backend=backend,
        fast_lengths=fast_lengths,
    )
    warn_ill_conditioned(
        params.config.scaling, params.valid, params.start, params.goal, params.length
    )
    return params


def _fit_dmp_chunk(
    positions: Tensor,
    timestamps: Tensor | None = None,
    lengths: Tensor | None = None,
    config: DMPConfig | None = None,
    *,
    dt: float = 1.0,
    on_error: str = "raise",
    backend: str = "torch",
    fast_lengths: Tensor | None = None,
) -> DMPParams:
    """One chunk of :func:`fit_dmp` (computed in float64, returned in the input dtype)."""
    cfg = (config or DMPConfig()).check()
    if backend != "torch":
        from ._time_kernel import use_time_kernel

        # Shapes and dtypes checked; the timestamps stay in their own precision (the fit makes
        # them relative before any cast, as the reference does).
        positions, _, lengths = coerce_inputs(positions, timestamps, lengths, dt=dt)
        if timestamps is not None and not torch.is_tensor(timestamps):
            timestamps = torch.as_tensor(timestamps)
        if use_time_kernel(backend, positions):
            return _fit_dmp_kernel(positions, timestamps, lengths, cfg, dt, on_error, fast_lengths)
    positions = coerce_inputs(positions, None, lengths, dt=dt)[0]  # dtype and shape checks
    out_dtype = positions.dtype
    f64 = torch.float64
    batch = prepare_batch(
        positions.to(f64),
        timestamps,
        lengths,
        dt=dt,
        min_samples=cfg.min_samples,
        relative_time=True,
    )
    L, start, goal = dmp_path(batch.positions, batch.lengths)
    bad, problems = scaling_problems(
        batch.valid,
        L,
        start,
        goal,
        cfg.scaling,
        require_motion=cfg.scaling == "length",
        dtype=out_dtype,
    )
    if bad.any():
        batch = mark_bad(batch, bad, problems)
        L, start, goal = dmp_path(batch.positions, batch.lengths)
    raise_or_keep(batch.problems, on_error)
    u, x, proj = dmp_projection(cfg, batch.positions.device)
    w, z0, tau, amp = dmp_core(
        batch.positions, batch.timestamps, batch.lengths, L, start, goal, cfg, u, x, proj
    )
    w, goal, start, z0, tau, amp, L = nan_invalid(batch.valid, w, goal, start, z0, tau, amp, L)
    names = ("weights", "goal", "start", "z0", "tau", "amplitude", "length")
    out, valid, problems = cast_results(
        batch.valid,
        batch.problems,
        out_dtype,
        dict(zip(names, (w, goal, start, z0, tau, amp, L), strict=True)),
    )
    raise_or_keep(problems, on_error)
    return DMPParams(**out, valid=valid, problems=problems, config=cfg)


def dmp_projection(cfg: DMPConfig, device=None) -> tuple[Tensor, Tensor, Tensor]:
    """The shared grid of the DMP fit, float64: ``u`` (J,) uniform in normalised time, its
    phase ``x = exp(-alpha_x u)`` (eq. 3) and the ridge projection ``P`` (J, N), ``w = P^T f``."""
    u = torch.linspace(0.0, 1.0, cfg.resample_size, dtype=torch.float64, device=device)
    x = torch.exp(-cfg.alpha_x * u)
    proj = basis_projection(cfg.basis, x, cfg.n_basis, cfg.regularization, **cfg.basis_options)
    return u, x, proj


def dmp_path(pos: Tensor, n: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Chord length ``L`` (B,), start ``y0`` and goal ``g`` (B, d) of a prepared batch."""
    _, L = chord_arc_length(pos, n)
    return L, pos[:, 0], _gather_last(pos, n)


def dmp_core(
    pos: Tensor,
    t: Tensor,
    n: Tensor,
    L: Tensor,
    start: Tensor,
    goal: Tensor,
    cfg: DMPConfig,
    u: Tensor,
    x: Tensor,
    proj: Tensor,
    solvers: Solvers = EAGER,
):
    """The DMP fit of a prepared float64 batch (shapes only, no branches: it traces).

    The C2 cubic spline of each trajectory over normalised time ``u = (t - t0) / tau`` (the
    padding keeps increasing past u = 1), resampled at the grid ``u``; the forcing targets
    ``F = y_uu - alpha_z (beta_z (g - y) - y_u)`` divided by ``amp x`` (eqs. 1-4) projected
    onto the basis.

    Parameters
    ----------
    pos : Tensor of float64, shape (B, K, d)
        Positions, padding filled with the last sample (``_batch.prepare_batch``).
    t : Tensor of float64, shape (B, K)
        Timestamps, strictly increasing over the whole padded length.
    n : Tensor, shape (B,)
    L, start, goal : Tensor
        From :func:`dmp_path`.
    u, x, proj : Tensor
        From :func:`dmp_projection`.
    solvers : Solvers
        :data:`~._linalg.EAGER` or :data:`~._linalg.TRACEABLE`.

    Returns
    -------
    weights : Tensor, shape (B, d, N)
    z0 : Tensor, shape (B, d)
        ``y_u(0) = tau y_dot(0)``.
    tau : Tensor, shape (B,)
    amplitude : Tensor, shape (B, d)
    """
    f64 = torch.float64
    t0 = t[:, :1]
    tau = _gather_last(t, n) - t0.squeeze(1)
    u_s = (t - t0) / tau.unsqueeze(1)
    h = (u_s[:, 1:] - u_s[:, :-1]).clamp_min(torch.finfo(f64).tiny)
    pt = pos.transpose(1, 2)
    tangents = spline_tangents(pt[:, :, 1:] - pt[:, :, :-1], h, n, solvers.tridiagonal)
    y, yu, yuu = hermite_resample(pos, u_s, n, u.expand(pos.shape[0], -1), tangents.transpose(1, 2))
    amp = amplitude_of(cfg.scaling, start, goal, L)
    f = yuu - cfg.alpha_z * (cfg.beta * (goal.unsqueeze(1) - y) - yu)
    f = f / (amp.unsqueeze(1) * x.view(1, -1, 1))
    w = torch.einsum("bjd,jn->bdn", f, proj)
    return w, yu[:, 0], tau, amp


def _fit_dmp_kernel(
    positions, timestamps, lengths, cfg: DMPConfig, dt: float, on_error: str, fast_lengths=None
):
    """One chunk by the fused CPU kernel (``_time_kernel.dmp_targets``); the trajectories it
    defers are fitted by the torch code of :func:`_fit_dmp_chunk`.

    ``positions``, ``timestamps``, ``lengths`` come from ``coerce_inputs`` (timestamps in their
    own precision). Rows whose results the output dtype cannot represent are deferred as well,
    so that the torch code words their problem. ``fast_lengths`` (bool, (K + 1,)), from
    :func:`_fast_lengths`: the lengths whose trajectories take the linear fast path
    (:func:`uniform_operator`) when their samples are uniform in time.
    """
    from ._aldmp_core import project_uniform_targets
    from ._params import scatter_deferred
    from ._time_kernel import STATUS_OK, STATUS_UNIFORM

    def reference(pos, t, n, on_error):
        return _fit_dmp_chunk(pos, t, n, cfg, dt=dt, on_error=on_error)

    raise_or_keep([], on_error)  # validates on_error before any work
    b, k, d = positions.shape
    if b == 0 or k < max(cfg.min_samples, 3):  # nothing the kernel could fit
        return reference(positions, timestamps, lengths, on_error=on_error)
    out_dtype, f64 = positions.dtype, torch.float64
    pos = positions.detach().contiguous()
    t = None
    if timestamps is not None:
        t = timestamps.detach()
        t = (t if t.dtype in (torch.float32, torch.float64) else t.to(f64)).contiguous()
    f, L, tau, z0, status, raw = _dmp_kernel_targets(pos, t, lengths, cfg, dt, fast_lengths)
    spline, uniform = status == STATUS_OK, status == STATUS_UNIFORM
    ok = spline | uniform
    start = pos[:, 0].to(f64, copy=True)  # a view of the input otherwise: rows are scattered in
    goal = _gather_last(pos, lengths).to(f64)
    amp = amplitude_of(cfg.scaling, start, goal, L)
    if raw is None or not bool(uniform.any()):
        w = project_uniform_targets(f, goal, amp, cfg)
    elif bool(uniform.all()):
        w = raw[..., :-1] / amp.unsqueeze(-1)
        z0 = raw[..., -1].contiguous()
    else:  # rows of neither kind are deferred: the reference overwrites them
        w = torch.empty(b, d, cfg.n_basis, dtype=f64)
        if bool(spline.any()):
            idx = torch.nonzero(spline).flatten()
            w[idx] = project_uniform_targets(f[idx], goal[idx], amp[idx], cfg)
        idx = torch.nonzero(uniform).flatten()
        w[idx] = raw[idx, :, :-1] / amp[idx].unsqueeze(-1)
        z0[idx] = raw[idx, :, -1]
    results = {
        "weights": w,
        "goal": goal,
        "start": start,
        "z0": z0,
        "tau": tau,
        "amplitude": amp,
        "length": L,
    }
    results = {name: v.to(out_dtype) for name, v in results.items()}
    for v in results.values():  # not representable in the output dtype: the reference says so
        ok &= torch.isfinite(v.reshape(b, -1).sum(1))  # an overflowing sum only defers a row
    results["valid"] = torch.ones(b, dtype=torch.bool)
    problems = scatter_deferred(
        results,
        ok,
        lambda idx: reference(
            positions[idx],
            None if timestamps is None else timestamps[idx],
            lengths[idx],
            on_error="skip",
        ),
    )
    raise_or_keep(problems, on_error)
    return DMPParams(**results, problems=problems, config=cfg)


#: Longest trajectory of the linear fast path (its operator is built from n impulse responses).
UNIFORM_MAX_SAMPLES = 2048
#: Trajectories of one length, per sample, a batch needs for the fast path to take that length:
#: building the operator costs about the fit of n trajectories (once; it is cached).
UNIFORM_MIN_ROWS_PER_SAMPLE = 1.0
#: Normalised times ``u_k = (t_k - t_0) / tau`` count as uniform within this of ``k / (n - 1)``:
#: a few units of float64 rounding of ``u``, the reference's own rounding of it (samples ``dt``
#: apart give at most about 1.5 units). Timestamps further from uniform, float32 clocks of a
#: non-integer step included, take the spline path, so that nothing nearly uniform is fitted as
#: if it were uniform. A change of u by 1e-15 moves the weights by about 2e-11 of
#: ``a_z b_z |g| / amp`` at n = 200 (measured against the reference).
UNIFORM_TOL = 8 * 2.0**-52
#: Bytes of the fast path's float64 copy of the positions, (block, d, K): the kernel writes a
#: block on the calling thread and the block's matrix products (torch's threads) read it back
#: while it is in cache. 50,000 x 200 x 3 float32 on 2 cores (``scripts/bench_features.py``'s
#: "DMP weights"): with blocks of 24 MB and the kernel on 2 threads, 0.127-0.140 s on 2 threads
#: against 0.111-0.126 s on 1; with blocks of 1 MB, 0.093-0.114 s on 2 threads against
#: 0.104-0.122 s on 1 (ad hoc runs), the same weights to the bit. The kernel stays on one thread:
#: with 2.5-5 MB blocks and the kernel on 2 threads between torch's products the fit took
#: 0.21-0.37 s (calls of 0.3 ms of work took 1-4 ms; probably the kernel's threads waiting for
#: cores that torch's OpenMP threads still spun on after a product, not proven).
UNIFORM_BLOCK_BYTES = 1 << 20
#: The same where rows may take the spline path (timestamps, where the kernel decides row by row
#: whether the samples are uniform, or lengths without the fast path): blocks of this size on
#: the kernel threads, which the spline rows need, so that the copy stays under glibc's mmap
#: threshold and is reused.
TIMED_BLOCK_BYTES = 24 << 20


def _fast_lengths(positions: Tensor, lengths, cfg: DMPConfig) -> Tensor | None:
    """The lengths (bool, (K + 1,)) of the linear fast path for this batch, or None.

    Decided once for the whole call, from the number of trajectories of each length, so that
    the results do not depend on ``chunk_size``, the threads or the operator cache.
    """
    b, k = positions.shape[0], positions.shape[1]
    if b == 0 or k < 4:
        return None
    try:
        n = torch.full((b,), k) if lengths is None else torch.as_tensor(lengths).reshape(-1)
        counts = torch.bincount(n.to(torch.long).clamp(0, k), minlength=k + 1)
    except (TypeError, ValueError, RuntimeError):
        return None  # coerce_inputs words it
    sizes = torch.arange(k + 1)
    fast = (counts >= UNIFORM_MIN_ROWS_PER_SAMPLE * sizes) & (counts > 0)
    fast &= (sizes >= max(4, cfg.min_samples)) & (sizes <= UNIFORM_MAX_SAMPLES)
    return fast if bool(fast.any()) else None


def _dmp_kernel_targets(pos, t, lengths, cfg: DMPConfig, dt: float, fast_lengths=None):
    """Run ``dmp_targets`` over a chunk (contiguous ``pos``, ``t``): on the kernel threads, or,
    when every row's length takes the fast path and there are no timestamps, block by block on
    the calling thread (:data:`UNIFORM_BLOCK_BYTES`; else :data:`TIMED_BLOCK_BYTES`).

    Returns ``f`` (B, d, J), ``L``, ``tau`` (B,), ``z0`` (B, d), ``status`` (B,) and, where
    ``fast_lengths`` lets any, ``raw`` (B, d, N + 1), float64: for the trajectories of status
    ``STATUS_UNIFORM`` ``raw[..., :N] = w * amp`` and ``raw[..., N] = z0`` (else None).
    """
    from ._threads import run_in_threads
    from ._time_kernel import STATUS_UNIFORM, _input_arrays, dmp_targets

    f64 = torch.float64
    b, k, d = pos.shape
    n_out = cfg.resample_size
    grid = torch.linspace(0.0, 1.0, n_out, dtype=f64)
    f = torch.empty(b, d, n_out, dtype=f64)
    L, tau = torch.empty(b, dtype=f64), torch.empty(b, dtype=f64)
    z0 = torch.empty(b, d, dtype=f64)
    status = torch.empty(b, dtype=torch.int8)
    args = _input_arrays(pos, t, dt, lengths)
    options = (
        int(cfg.min_samples),
        grid.numpy(),
        float(cfg.alpha_z),
        float(cfg.beta),
        cfg.scaling == "length",
        cfg.scaling == "goal",
        float(torch.finfo(pos.dtype).eps),
    )
    outputs = (f.numpy(), L.numpy(), tau.numpy(), z0.numpy(), status.numpy())
    n_all = lengths.to(torch.long)
    one_thread = False
    if fast_lengths is None:
        table, block = torch.zeros(k + 1, dtype=torch.bool), b
        x = torch.empty(1, 1, 1, dtype=f64)
        raw = None
    else:
        # Without timestamps and with every length in the table, every valid row takes the
        # fast path: small blocks on one thread. Else the kernel decides row by row and the
        # rows of the spline path need its threads.
        one_thread = t is None and bool(fast_lengths[n_all.clamp(0, k)].all())
        size = UNIFORM_BLOCK_BYTES if one_thread else TIMED_BLOCK_BYTES
        table, block = fast_lengths, max(256, size // (8 * d * k))
        x = torch.empty(min(b, block), d, k, dtype=f64)
        raw = torch.empty(b, d, cfg.n_basis + 1, dtype=f64)
    fast = (table.numpy(), UNIFORM_TOL, x.numpy())
    for lo in range(0, b, block):
        hi = min(b, lo + block)
        run_in_threads(
            lambda i, j, lo=lo: dmp_targets(*args, lo + i, lo + j, *options, *fast, lo, *outputs),
            hi - lo,
            1 if one_thread else None,  # UNIFORM_BLOCK_BYTES
        )
        if raw is None:
            continue
        uniform = status[lo:hi] == STATUS_UNIFORM
        if not bool(uniform.any()):
            continue
        n_block = n_all[lo:hi]
        if bool(uniform.all()) and bool((n_block == k).all()):
            raw[lo:hi] = (x[: hi - lo].view(-1, k) @ uniform_operator(k, cfg)).view(hi - lo, d, -1)
            continue
        for n in torch.unique(n_block[uniform]).tolist():
            rows = torch.nonzero(uniform & (n_block == n)).flatten()
            xs = x[rows, :, :n].reshape(-1, n)
            raw[lo + rows] = (xs @ uniform_operator(n, cfg)).view(rows.numel(), d, -1)
    return f, L, tau, z0, status, raw


def uniform_operator(n: int, cfg: DMPConfig) -> Tensor:
    """The DMP fit of a trajectory of ``n`` samples uniform in time, as a matrix, float64 (CPU).

    With equally spaced samples every step of the fit before the division by the amplitude of
    eq. (4) is linear in the positions with a matrix that depends only on ``n`` and the config:
    the C2 spline over ``u = k / (n - 1)``, its value and derivatives on the grid, the targets
    ``F = y_uu - alpha_z (beta_z (g - y) - y_u)`` and the projection onto the basis. So, per
    dimension, with ``A = uniform_operator(n, cfg)`` (n, N + 1),
    ``(y - g)^T A = [w * amp, z0]``. ``A`` is assembled from the fit itself, as its responses
    to the n unit impulses (the kernel's spline path, which tests check against the torch
    reference), and cached per ``(n, config)``.
    """
    key = dataclasses.replace(cfg, scaling="none", min_samples=3)
    return _uniform_operator(int(n), key)


@functools.lru_cache(maxsize=64)
def _uniform_operator(n: int, cfg: DMPConfig) -> Tensor:
    from ._aldmp_core import project_uniform_targets
    from ._time_kernel import STATUS_OK

    f64 = torch.float64
    rows = []
    for lo in range(0, n, 256):
        m = min(n, lo + 256) - lo
        pos = torch.zeros(m, n, 1, dtype=f64)
        pos[torch.arange(m), torch.arange(lo, lo + m), 0] = 1.0
        lengths = torch.full((m,), n, dtype=torch.long)
        f, _, _, z0, status, _ = _dmp_kernel_targets(pos, None, lengths, cfg, 1.0)
        if not bool((status == STATUS_OK).all()):  # cannot happen: impulses are valid paths
            raise RuntimeError(f"the DMP kernel deferred a unit impulse of {n} samples")
        w = project_uniform_targets(f, pos[:, -1], torch.ones(m, 1, dtype=f64), cfg)
        rows.append(torch.cat([w[:, 0], z0], 1))
    return torch.cat(rows).contiguous()
