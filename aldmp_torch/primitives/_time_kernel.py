"""Fused CPU kernel of the fits over normalised time (B-spline control points, DMP weights).

The torch code of :func:`~aldmp_torch.primitives.fit_bspline` and
:func:`~aldmp_torch.primitives.fit_dmp` validates the batch, builds the C1 cubic Hermite
interpolant of each trajectory over its timestamps (Bessel tangents inside, three-point slopes
at the ends: ``_batch.hermite_resample``) and evaluates it at points uniform in ``t / T``, in
about thirty batched passes over (B, K, d) tensors. This kernel does that per trajectory in one
pass with scalar float64 arithmetic and writes the resampled values (or the forcing targets of
the DMP) time last, ``(B, d, J)``, ready for the projection onto the basis, which stays a matrix
product in torch.

The kernel is an accelerator checked against the torch reference (tests/test_time_kernel.py):
every trajectory it does not fit with certainty (too few samples, NaN/Inf, timestamps that do
not increase strictly, and for the DMP a path too short for ``scaling="length"`` or
start == goal under ``scaling="goal"``, with a margin) gets a non-zero status and is fitted by the
torch code, which also words the problem report; so both backends reject the same trajectories.
"""

from __future__ import annotations

import math

import numpy as np

from . import _spline_kernel
from ._spline_kernel import (
    HAVE_NUMBA,
    bessel_tangents,
    c2_tangents,
    copy_with_chords,
    end_slopes,
    grid_scratch,
    hermite_eval,
    kernel_jit,
    near_degenerate,
)
from ._threads import KERNEL_CHUNK_SIZE
from ._uniform_kernel import STATUS_DEFER, STATUS_OK

__all__ = [
    "HAVE_NUMBA",
    "KERNEL_CHUNK_SIZE",
    "STATUS_OK",
    "STATUS_UNIFORM",
    "dmp_targets",
    "time_targets",
]

#: ``dmp_targets``: fitted, on the linear fast path of samples uniform in time (internal; no
#: problem code of :class:`~aldmp_torch.problems.Problem` has a negative value).
STATUS_UNIFORM = -1

#: What the kernel writes per resampled point.
VALUES = 0  # y (B-spline)
DMP_TARGETS = 1  # T^2 y'' + a_z T y' + a_z b_z y (eq. 1 before - a_z b_z g and / (amp x))


@kernel_jit(depends=(_spline_kernel,))
def time_targets(
    pos,
    t,
    has_t,
    dt,
    lengths,
    lo,
    hi,
    min_samples,
    what,
    alpha_z,
    beta,
    check_length,
    check_goal,
    eps,
    out,
    arc_out,
    status,
):
    """Resample trajectories ``lo .. hi - 1`` at ``J`` points uniform in ``t / T``.

    Parameters
    ----------
    pos : ndarray, shape (B, K, d), float32 or float64
    t : ndarray, shape (B, K)
        Timestamps when ``has_t``; otherwise the samples are ``dt`` apart from 0.
    lengths : ndarray of int64, shape (B,)
    lo, hi : int
        Range of trajectories to process (threads split the batch by range).
    min_samples : int
    what : int
        ``VALUES`` (y) or ``DMP_TARGETS``.
    alpha_z, beta : float
        Gains of the DMP (``DMP_TARGETS`` only).
    check_length, check_goal : bool
        Defer paths too short to measure (``scaling="length"``) or with start == goal in a
        dimension (``scaling="goal"``) to the torch code, with a margin around its thresholds.
    eps : float
        Machine epsilon of the input dtype.
    out : ndarray, shape (B, d, J)
    arc_out : ndarray, shape (B,)
        Chord length of the path (written for every fitted trajectory).
    status : ndarray of int8, shape (B,)
        ``STATUS_OK`` or ``STATUS_DEFER`` (outputs unset).
    """
    k_pad = pos.shape[1]
    d = pos.shape[2]
    n_out = out.shape[2]
    ab = alpha_z * beta
    tt = np.empty(k_pad)
    chords = np.empty(k_pad)
    input_max = np.finfo(pos.dtype).max  # squares beyond it: the torch code decides
    y = np.empty((k_pad, d))
    dif = np.empty((k_pad, d))
    h = np.empty(k_pad)
    m = np.empty((k_pad, d))
    first = np.empty(d)
    last = np.empty(d)
    grid = np.empty(n_out)
    for q in range(n_out):
        grid[q] = q / (n_out - 1)
    seg, coef = grid_scratch(n_out)
    if what == VALUES:
        w0, w1, w2 = 1.0, 0.0, 0.0
    else:  # T^2 y'' + a_z T y' + a_z b_z y
        w0, w1, w2 = ab, alpha_z, 1.0
    for b in range(lo, hi):
        n = lengths[b]
        status[b] = STATUS_DEFER
        if n < min_samples or n < 3:
            continue
        if has_t:
            # Strictly increasing with finite ends means finite everywhere (NaN fails ">").
            increasing = True
            for k in range(n):
                tt[k] = t[b, k]
                if k > 0 and not tt[k] > tt[k - 1]:
                    increasing = False
            if not (increasing and math.isfinite(tt[0]) and math.isfinite(tt[n - 1])):
                continue
        else:
            for k in range(n):
                tt[k] = k * dt
        # Chords (a NaN/Inf position, or an overflow, makes the total non-finite: defer).
        total = copy_with_chords(pos, b, n, y, dif, chords, input_max)
        for k in range(n - 1):
            h[k] = tt[k + 1] - tt[k]
        if not math.isfinite(total):
            continue
        if near_degenerate(pos, b, n, total, eps, check_length, check_goal, 2.0):
            continue
        # Tangents: three-point slopes at the ends, Bessel (parabola through neighbours) inside;
        # evaluation at t0 + T u_q (u uniform in [0, 1]) in the Hermite form of each segment.
        end_slopes(h, dif, n, first, last)
        bessel_tangents(h, dif, n, first, last, m)
        t0 = tt[0]
        span = tt[n - 1] - t0
        hermite_eval(y, dif, h, tt, m, n, grid, t0, span, w0, w1, w2, out, b, seg, coef)
        arc_out[b] = total
        status[b] = STATUS_OK


def kernel_reasons(positions) -> list[str]:
    """Why the fused CPU kernels cannot fit ``positions`` (empty list: they can)."""
    import torch

    reasons = []
    if not HAVE_NUMBA:
        reasons.append("numba is not installed (pip install numba)")
    if positions.device.type != "cpu":
        reasons.append(f"the input is on {positions.device} (the kernel runs on CPUs)")
    if positions.requires_grad:
        reasons.append("the input requires grad (the kernel is not differentiable)")
    if positions.dtype not in (torch.float32, torch.float64):
        reasons.append(f"dtype {positions.dtype} (the kernel takes float32 or float64)")
    return reasons


def run_time_kernel(positions, timestamps, lengths, *, dt, min_samples, n_out, what, **dmp):
    """Run :func:`time_targets` over a (coerced) chunk on the torch intra-op threads.

    ``dmp`` holds ``alpha_z``, ``beta``, ``check_length`` and ``check_goal`` for
    ``what=DMP_TARGETS``.

    Returns
    -------
    out : Tensor, shape (B, d, n_out), dtype of the input
    arc : Tensor of float64, shape (B,)
        Chord length of each fitted path.
    ok : Tensor of bool, shape (B,)
        Fitted here; the others are left to the torch code.
    """
    import torch

    from ._threads import run_in_threads

    b, _, d = positions.shape
    pos = positions.detach().contiguous()
    t = None if timestamps is None else timestamps.detach().contiguous()
    out = torch.empty(b, d, n_out, dtype=pos.dtype)
    arc = torch.empty(b, dtype=torch.float64)
    status = torch.empty(b, dtype=torch.int8)
    args = _input_arrays(pos, t, dt, lengths)
    options = (
        int(min_samples),
        int(what),
        float(dmp.get("alpha_z", 0.0)),
        float(dmp.get("beta", 0.0)),
        bool(dmp.get("check_length", False)),
        bool(dmp.get("check_goal", False)),
        float(torch.finfo(pos.dtype).eps),
    )
    outputs = (out.numpy(), arc.numpy(), status.numpy())
    run_in_threads(lambda lo, hi: time_targets(*args, lo, hi, *options, *outputs), b)
    return out, arc, status == STATUS_OK


BACKENDS = ("auto", "torch", "numba")


def _input_arrays(pos, t, dt: float, lengths) -> tuple:
    """The input arguments both kernels take: positions, timestamps (a 1 x 1 dummy and a flag
    when absent), the step ``dt`` and the lengths, as numpy views."""
    return (
        pos.numpy(),
        (t if t is not None else pos.new_zeros(1, 1)).numpy(),
        t is not None,
        float(dt),
        lengths.contiguous().numpy(),
    )


def use_time_kernel(backend: str, positions) -> bool:
    """Whether the fused CPU kernel runs a chunk (ConfigError when ``"numba"`` cannot)."""
    from ..errors import ConfigError

    if backend not in BACKENDS:
        raise ConfigError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "torch":
        return False
    reasons = kernel_reasons(positions)
    if backend == "numba" and reasons:
        raise ConfigError("backend='numba' cannot run: " + "; ".join(reasons))
    return not reasons


@kernel_jit(depends=(_spline_kernel,))
def dmp_targets(
    pos,
    t,
    has_t,
    dt,
    lengths,
    lo,
    hi,
    min_samples,
    grid,
    alpha_z,
    beta,
    check_length,
    check_goal,
    eps,
    uniform_lengths,
    uniform_tol,
    x_out,
    x_lo,
    f_out,
    length_out,
    tau_out,
    z0_out,
    status,
):
    """Forcing targets of the DMP fit (``dmp._fit_dmp_chunk``) for trajectories ``lo .. hi - 1``.

    As the torch reference: timestamps relative to the first one, subtracted in their own
    precision, then float64; normalised time ``u = t / tau``; the C2 cubic spline over ``u``
    (three-point end slopes, Thomas sweep); at the points ``grid`` (``linspace(0, 1, J)``) the
    values ``y_uu + a_z y_u + a_z b_z y`` (eq. 1 before ``- a_z b_z g`` and the division by
    ``amp x``, which the caller folds into the projection), the chord length L, ``tau`` and
    ``z0 = y_u(0)``.

    Parameters
    ----------
    pos : ndarray, shape (B, K, d), float32 or float64
    t : ndarray, shape (B, K), float32 or float64
        Raw timestamps when ``has_t``.
    grid : ndarray of float64, shape (J,)
    uniform_lengths : ndarray of bool, shape (K + 1,)
        Lengths ``n`` whose trajectories take the linear fast path when their samples are
        uniform in time (``dmp.uniform_operator``): normalised times within ``uniform_tol`` of
        ``k / (n - 1)``. Such a trajectory gets ``STATUS_UNIFORM``, its L and tau, and
        ``x_out[b - x_lo] = (y - g)^T`` (d, K) in float64 (the first n columns) instead of
        forcing targets; its z0 comes from the operator too.
    uniform_tol : float
    x_out : ndarray of float64, shape (B', d, K)
        Rows ``lo - x_lo .. hi - 1 - x_lo`` (B' >= hi - x_lo); a (1, 1, 1) dummy when no length
        takes the fast path.
    x_lo : int
    f_out : ndarray of float64, shape (B, d, J)
    length_out, tau_out : ndarray of float64, shape (B,)
    z0_out : ndarray of float64, shape (B, d)
    status : ndarray of int8, shape (B,)
    """
    k_pad = pos.shape[1]
    d = pos.shape[2]
    ab = alpha_z * beta
    tt = np.empty(k_pad)
    chords = np.empty(k_pad)
    y = np.empty((k_pad, d))
    dif = np.empty((k_pad, d))
    h = np.empty(k_pad)
    m = np.empty((k_pad, d))
    cp = np.empty(k_pad)
    first = np.empty(d)
    last = np.empty(d)
    seg, coef = grid_scratch(grid.shape[0])
    for b in range(lo, hi):
        n = lengths[b]
        status[b] = STATUS_DEFER
        if n < min_samples or n < 3:
            continue
        if has_t:
            t_first = t[b, 0]
            for k in range(n):
                tt[k] = float(t[b, k] - t_first)  # in the precision of the timestamps
            if not (math.isfinite(float(t_first)) and math.isfinite(tt[n - 1])):
                continue
        else:
            for k in range(n):
                tt[k] = k * dt
        increasing = True
        for k in range(n - 1):
            if not tt[k + 1] > tt[k]:
                increasing = False
        if not increasing:
            continue
        total = copy_with_chords(pos, b, n, y, dif, chords, math.inf)
        if not math.isfinite(total):  # NaN/Inf positions (or an overflow): torch decides
            continue
        if near_degenerate(pos, b, n, total, eps, check_length, check_goal, 2.0):
            continue
        tau = tt[n - 1] - tt[0]
        if uniform_lengths[n]:
            # Samples dt apart are uniform (u = k dt / ((n - 1) dt) rounds to within 1.5 ulp of
            # k / (n - 1)); timestamps are checked. Products by the reciprocals instead of the
            # divisions of the fit add at most an ulp each; the test runs without an early exit
            # so that it vectorises.
            dev = 0.0
            if has_t:
                inv_tau, inv_n = 1.0 / tau, 1.0 / (n - 1)
                for k in range(1, n - 1):
                    dev = max(dev, abs(tt[k] * inv_tau - k * inv_n))
            if dev <= uniform_tol:
                r = b - x_lo
                for j in range(d):
                    g = y[n - 1, j]
                    for k in range(n):
                        x_out[r, j, k] = y[k, j] - g
                length_out[b] = total
                tau_out[b] = tau
                status[b] = STATUS_UNIFORM
                continue
        positive = True
        for k in range(n):
            tt[k] = (tt[k] - tt[0]) / tau if k > 0 else 0.0
        for k in range(n - 1):
            h[k] = tt[k + 1] - tt[k]
            if not h[k] > 0.0:
                positive = False
        if not positive:  # normalised steps below float64 resolution: torch decides
            continue
        # Knot tangents over u: three-point end slopes, C2 spline (Thomas sweep) inside (the
        # reference takes Bessel tangents when the padded length is 3); y_uu + a_z y_u + a_z b_z y
        # at the grid, in the Hermite form of each segment.
        end_slopes(h, dif, n, first, last)
        if k_pad > 3:
            c2_tangents(h, dif, n, first, last, m, cp)
        else:
            bessel_tangents(h, dif, n, first, last, m)
        hermite_eval(y, dif, h, tt, m, n, grid, 0.0, 1.0, ab, alpha_z, 1.0, f_out, b, seg, coef)
        for j in range(d):
            z0_out[b, j] = first[j]
        length_out[b] = total
        tau_out[b] = tau
        status[b] = STATUS_OK
