"""Fused CPU kernel of the uniform AL-DMP method (numba), one trajectory per loop iteration.

:func:`~aldmp_torch.primitives._aldmp_core.uniform_weights` and its helpers express the uniform
method as about forty batched tensor passes plus a sequential tridiagonal sweep; on a CPU each pass
streams the whole chunk through memory. This module does the same per-trajectory work (validation,
pause detection, thinning, compaction, the C2 spline or Bessel tangents over chord length, the
resampling uniform in ``s / L``, the forcing targets of eq. (23) and, when asked for, the
least-squares fit of the speed profile, eq. 28) in one pass over each trajectory, with scalar
float64 arithmetic in cache-resident buffers, down to the projection of the targets onto the
basis (eqs. 21-22, the batch's shared matrix), so that it writes only the fit's results.

The kernel is an accelerator, not a second definition: the torch code is the reference, used on
GPUs, for autograd and whenever numba is absent, and the tests compare the two. Every trajectory
the kernel does not fit with certainty (too few samples, NaN/Inf, non-increasing timestamps, a
zero-length path, start == goal under ``scaling="goal"``, fewer moving samples than needed, with
a margin around each threshold) gets a non-zero status and is fitted by the torch code, which also
words the problem report; so both backends reject exactly the same trajectories.

Shapes follow the package contract: ``pos (B, K, d)``, ``t (B, K)``, ``lengths (B,)``; the
weights are written ``(B, d, N)``.
"""

from __future__ import annotations

import math

import numpy as np

from ..problems import Problem
from . import _spline_kernel
from ._spline_kernel import (
    HAVE_NUMBA,
    bessel_tangents,
    c2_tangents,
    copy_with_chords,
    end_slopes,
    hermite_eval,
    kernel_jit,
    near_degenerate,
    project_rows,
    steps_and_chords,
)

__all__ = [
    "HAVE_NUMBA",
    "SCALING_CODES",
    "STATUS_DEFER",
    "STATUS_OK",
    "speed_weights",
    "uniform_targets",
]


#: Status codes, from the one problem table: fitted here, or "let the torch code decide" (the
#: torch reference then words the problem, if there is one).
STATUS_OK = int(Problem.OK)
STATUS_DEFER = int(Problem.DEFERRED)

#: ``scaling`` of the config as the kernel's integer code (eq. 4: the diagonal of the scaling is
#: 1, L or ``g - y0``).
SCALING_CODES = {"none": 0, "length": 1, "goal": 2}

_TINY = 1e-300


@kernel_jit(depends=(_spline_kernel,))
def uniform_targets(
    pos,
    t,
    has_t,
    dt,
    lengths,
    lo,
    hi,
    threshold,
    min_step,
    min_samples,
    eps,
    scaling,
    use_spline,
    alpha_z,
    beta,
    proj_t,
    proj_sum,
    w_out,
    start_out,
    goal_out,
    amp_out,
    length_out,
    z0_out,
    duration_out,
    pause_out,
    centers,
    widths,
    alpha_x,
    regularization,
    v_out,
    want_speed,
    status,
):
    """Per-trajectory part of the uniform fit for trajectories ``lo .. hi - 1``.

    Writes the weights of eqs. (21)-(23) (the forcing targets at ``n_out`` points uniform in
    ``s / L``, projected onto the basis in float64), the start, goal and scaling of eq. (4), L,
    z0, the duration, the pause time and (``want_speed``) the speed weights of eq. (28), each in
    the dtype of its output array, and a status: ``STATUS_OK``, or ``STATUS_DEFER`` for a
    trajectory left to the torch code (outputs unset).

    Parameters
    ----------
    pos : ndarray, shape (B, K, d), float32 or float64
    t : ndarray, shape (B, K)
        Timestamps when ``has_t``; otherwise ignored and the samples are ``dt`` apart.
    lengths : ndarray of int64, shape (B,)
    lo, hi : int
        Range of trajectories to process (threads split the batch by range).
    threshold, min_step, min_samples :
        ``ALDMPConfig.stationary_threshold``, ``thinning_step`` and ``min_samples``.
    eps : float
        Machine epsilon of the input dtype (for the zero-length test of the torch code).
    scaling : int
        ``SCALING_CODES[config.scaling]`` (with ``"goal"``, start == goal in a dimension defers to
        torch).
    use_spline : bool
        C2 spline tangents (``interpolation="spline"``), else Bessel tangents.
    proj_t, proj_sum : ndarray, shapes (N, n_out), (N,), float64
        The transpose of ``uniform_projection``'s ``P / x`` and its sums over the grid: the
        weights are ``(f P - a_z b_z g sum(P)) / amp`` with ``f = L^2 y'' + a_z L y' + a_z b_z y``
        at the grid points (eq. 23).
    w_out : ndarray, shape (B, d, N)
    start_out, goal_out, amp_out : ndarray, shape (B, d)
    length_out, z0_out, duration_out, pause_out : ndarray, shapes (B,), (B, d), (B,), (B,)
    centers, widths : ndarray, shape (M,)
        Speed basis (eqs. 25-26), float64.
    alpha_x, regularization : float
    v_out : ndarray, shape (B, M)
        Speed weights of eq. (28), written when ``want_speed``.
    status : ndarray of int8, shape (B,)
    """
    k_pad = pos.shape[1]
    d = pos.shape[2]
    n_out = proj_t.shape[1]
    n_basis = proj_t.shape[0]
    goal_scaling = scaling == 2
    ab = alpha_z * beta
    f_loc = np.empty((1, d, n_out))
    acc = np.empty((d, n_basis))
    chords = np.empty(k_pad)
    input_max = np.finfo(pos.dtype).max  # squares beyond it: the torch code decides
    smov = np.empty(k_pad)
    keep = np.empty(k_pad, dtype=np.bool_)
    thin = np.empty(k_pad, dtype=np.bool_)
    y_all = np.empty((k_pad, d))
    dif_all = np.empty((k_pad, d))
    y = np.empty((k_pad, d))
    dif = np.empty((k_pad, d))
    h = np.empty(k_pad)
    s = np.empty(k_pad)
    m = np.empty((k_pad, d))
    cp = np.empty(k_pad)
    first = np.empty(d)
    last = np.empty(d)
    n_speed = centers.shape[0]
    grid = np.empty(n_out)
    for q in range(n_out):
        grid[q] = q / (n_out - 1)
    gram = np.empty((n_speed, n_speed))
    rhs_v = np.empty(n_speed)
    basis = np.empty((n_speed if want_speed else 0, k_pad))
    work = np.empty((4, k_pad))
    bits = np.empty(k_pad, dtype=np.int64)
    span = np.empty((2, n_speed), dtype=np.int64)
    for b in range(lo, hi):
        n = lengths[b]
        status[b] = STATUS_DEFER
        if n < min_samples or n < 3:
            continue
        if has_t:
            # Strictly increasing with finite ends means finite everywhere (NaN fails ">").
            increasing = math.isfinite(t[b, 0]) and math.isfinite(t[b, n - 1])
            for k in range(n - 1):
                if not t[b, k + 1] > t[b, k]:
                    increasing = False
            if not increasing:
                continue
        # Pauses (stationary segments) and the arc length along the moving path.
        total = copy_with_chords(pos, b, n, y_all, dif_all, chords, input_max)
        if not math.isfinite(total):  # a NaN/Inf position (or an overflow): torch decides
            continue
        gap = threshold * total / (n - 1)
        keep[0] = True
        smov[0] = 0.0
        n_moving = 1
        pause = 0.0
        margin = 1e-6 * gap
        near_threshold = False
        for k in range(n - 1):
            moving = chords[k] > gap
            if abs(chords[k] - gap) <= margin:
                near_threshold = True  # float32 and float64 could disagree: let torch decide
            keep[k + 1] = moving
            if moving:
                n_moving += 1
                smov[k + 1] = smov[k] + chords[k]
            else:
                smov[k + 1] = smov[k]
                pause += (t[b, k + 1] - t[b, k]) if has_t else dt
        if near_threshold or n_moving < min_samples + 1:
            continue
        if near_degenerate(pos, b, n, total, eps, True, goal_scaling, 1.0):
            continue
        length = smov[n - 1]
        # Thinning to about one sample per min_step * L (bins centred on multiples of the step).
        if min_step > 0:
            step = min_step * length
            stepc = max(step, _TINY)
            n_thin = 1
            thin[0] = True
            prev_bin = math.floor(smov[0] / stepc + 0.5)
            for k in range(1, n):
                cur_bin = math.floor(smov[k] / stepc + 0.5)
                thin[k] = keep[k] and cur_bin != prev_bin
                prev_bin = cur_bin
                if thin[k]:
                    n_thin += 1
            if n_thin >= 3:
                for k in range(n):
                    keep[k] = thin[k]
                gap = max(gap, step)
        keep[n - 1] = True
        before = 0
        n_keep = 0
        for k in range(n):
            if keep[k]:
                n_keep += 1
                if k < n - 1:
                    before = k
        if before > 0 and n_keep > 3 and smov[n - 1] - smov[before] < gap:
            keep[before] = False
        # Compaction and the chord-length parameter, rescaled to L.
        c = 0
        for k in range(n):  # branch-free: a sample not kept is overwritten by the next one
            for j in range(d):
                y[c, j] = y_all[k, j]
            c += 1 if keep[k] else 0
        steps_and_chords(y, c, dif, h)
        s[0] = 0.0
        for i in range(c - 1):
            s[i + 1] = s[i] + h[i]
        rescale = length / max(s[c - 1], _TINY)
        for i in range(c - 1):
            h[i] = max(h[i] * rescale, _TINY)
            s[i + 1] = s[i + 1] * rescale
        # Knot tangents: three-point end slopes, C2 spline (Thomas sweep) or Bessel inside;
        # the forcing targets at points uniform in s / L (Hermite form of each segment).
        end_slopes(h, dif, c, first, last)
        if use_spline and k_pad > 3:
            c2_tangents(h, dif, c, first, last, m, cp)
        else:
            bessel_tangents(h, dif, c, first, last, m)
        hermite_eval(y, dif, h, s, m, c, grid, 0.0, length, ab, alpha_z, 1.0, f_loc, 0)
        project_rows(f_loc[0], proj_t, acc)
        for j in range(d):
            y0, g = y_all[0, j], y_all[n - 1, j]
            amp = (g - y0) if scaling == 2 else (length if scaling == 1 else 1.0)
            for i in range(n_basis):
                w_out[b, j, i] = (acc[j, i] - ab * g * proj_sum[i]) / amp
            start_out[b, j] = y0
            goal_out[b, j] = g
            amp_out[b, j] = amp
            z0_out[b, j] = length * first[j]
        length_out[b] = length
        duration_out[b] = (t[b, n - 1] - t[b, 0]) if has_t else (n - 1) * dt
        pause_out[b] = pause
        if want_speed and not speed_weights(
            smov,
            t,
            b,
            has_t,
            dt,
            n,
            length,
            centers,
            widths,
            alpha_x,
            regularization,
            gram,
            rhs_v,
            basis,
            work,
            bits,
            span,
            v_out,
        ):
            continue  # no finite solution of eq. (28) here: torch decides
        status[b] = STATUS_OK


_NEGLIGIBLE_LOGIT = -40.0  # exp(-40) = 4e-18: below float64 resolution next to the largest term
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # ln 2 in two parts (Cody and Waite): n ln 2 is exact
_LN2_LO = 1.90821492927058770002e-10


@kernel_jit(fastmath={"contract"}, inline="always")
def _exp_parts(x):
    """``exp(x) = p * 2^n`` for ``-700 < x <= 0``: ``n = round(x / ln 2)`` and the Taylor
    polynomial of degree 13 of ``exp(r)``, ``|r| <= ln(2) / 2`` (truncation below 1e-17
    relative). Inlined into its callers, whose loops LLVM then vectorises."""
    ni = -np.int64(0.5 - x * _LOG2E)  # round half up (x <= 0): truncation of a positive
    nf = float(ni)
    r = (x - nf * _LN2_HI) - nf * _LN2_LO
    p = 1.0 / 6227020800.0
    p = p * r + 1.0 / 479001600.0
    p = p * r + 1.0 / 39916800.0
    p = p * r + 1.0 / 3628800.0
    p = p * r + 1.0 / 362880.0
    p = p * r + 1.0 / 40320.0
    p = p * r + 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    p = p * r + 1.0
    p = p * r + 1.0
    return p, (ni + 1023) << 52


@kernel_jit(fastmath={"contract"})
def exp_into(a, out, row, bits, lo, hi):
    """``out[row, k] = exp(a[k])`` for ``lo <= k < hi``, ``-700 < a[k] <= 0``; ``out`` is 2-D
    and is not ``a``.

    Written so that LLVM vectorises it (``math.exp`` is a scalar library call, about 4x slower
    per value here): the polynomial of :func:`_exp_parts`, and ``2^n`` built in the exponent
    bits of a float64 (``bits``, int64 scratch of length >= hi). Within 1 ulp of ``math.exp``
    on that range (tests/test_uniform_kernel.py).
    """
    for k in range(lo, hi):
        out[row, k], bits[k] = _exp_parts(a[k])
    scale = bits.view(np.float64)
    for k in range(lo, hi):
        out[row, k] *= scale[k]


@kernel_jit(fastmath={"contract"})
def gaussian_into(x, c, h, out, row, bits, total, lo, hi):
    """``out[row, k] = exp(-h (x[k] - c)^2)`` as :func:`exp_into` (the logit must be above
    -700), added to ``total[k]``, for ``lo <= k < hi``: one basis function of eqs. (25)-(26)
    over a run of samples."""
    for k in range(lo, hi):
        e = x[k] - c
        out[row, k], bits[k] = _exp_parts(-h * (e * e))
    scale = bits.view(np.float64)
    for k in range(lo, hi):
        value = out[row, k] * scale[k]
        out[row, k] = value
        total[k] += value


@kernel_jit
def speed_weights(
    smov,
    t,
    b,
    has_t,
    dt,
    n,
    length,
    centers,
    widths,
    alpha_x,
    regularization,
    gram,
    rhs,
    basis,
    work,
    bits,
    span,
    v_out,
):
    """Ridge least squares of eq. (28) for trajectory ``b``, written to ``v_out[b]``.

    As the torch reference (``_aldmp_core``): at every sample the phase of its arc length along
    the moving path (eq. 24), the speed of the segment that starts there (eq. 19; the last sample
    repeats the last segment), the target ``(s_dot - 1) / x`` and the normalised basis; the ridge
    term is ``regularization`` times the mean diagonal of the normal matrix (at least 1e-12).

    Work is done a basis function at a time over the samples where it matters. A logit
    ``-h_i (x - c_i)^2`` is below -40 outside ``c_i -+ sqrt(40 / h_i)``; the phase falls along
    the samples, so the samples inside form one run ``span[:, i]``, found by two pointers.
    The largest logit of a sample is at least -2: with ``h_i = 2 / (c_i - c_{i+1})^2`` (eq. 26)
    a phase ``x = c_i - u (c_i - c_{i+1})``, ``u`` in [0, 1], between two centres has logit
    ``-2 u^2`` for ``c_i``; with M = 1 the logit is ``-(1 - x)^2 > -1``. So the terms left
    out weigh below 1e-16 of a sum above exp(-2), the softmax needs no shift by its maximum,
    and a sum below 0.13 (which the basis cannot give) is deferred. The exponentials run
    vectorised (:func:`gaussian_into`) over each run; the normal matrix is banded, its entries
    dot products over overlapping runs.

    ``gram`` (M, M), ``rhs`` (M,), ``basis`` (M, K), ``work`` (4, K), ``bits`` (K,) int64 and
    ``span`` (2, M) int64 are scratch. Returns False (and writes nothing) when a sum of basis
    terms is below 0.13, the Cholesky factorisation meets a non-positive pivot or the solution is
    not finite; the inputs are checked beforehand, so none of these should happen.
    """
    m = centers.shape[0]
    if not alpha_x <= 700.0:  # the phase would underflow (exp_into's range): torch decides
        return False
    arg, xk, target, inv_total = work[0], work[1], work[2], work[3]
    for k in range(n):
        arg[k] = -alpha_x * smov[k] / length
    exp_into(arg, work, 1, bits, 0, n)  # the phase, eq. (24), in xk
    for k in range(n):
        seg = k if k < n - 2 else n - 2
        dt_k = (t[b, seg + 1] - t[b, seg]) if has_t else dt
        dt_k = dt_k if dt_k > 1e-300 else 1e-300
        target[k] = ((smov[seg + 1] - smov[seg]) / dt_k - 1.0) / xk[k]
        inv_total[k] = 0.0
    lo, hi = 0, 0
    prev_up, prev_down = math.inf, math.inf
    for i in range(m):
        ci, wi = centers[i], widths[i]
        reach = math.sqrt(-_NEGLIGIBLE_LOGIT / wi)
        up, down = ci + reach, ci - reach
        if up > prev_up:  # the runs move forward with falling centres; else search afresh
            lo = 0
        if down > prev_down:
            hi = 0
        prev_up, prev_down = up, down
        while lo < n and not xk[lo] < up:
            lo += 1
        while hi < n and xk[hi] > down:
            hi += 1
        hi = max(hi, lo)
        span[0, i], span[1, i] = lo, hi
        gaussian_into(xk, ci, wi, basis, i, bits, inv_total, lo, hi)
    for k in range(n):
        if not inv_total[k] > 0.13:  # above exp(-2) (NaN lands here too)
            return False
        inv_total[k] = 1.0 / inv_total[k]
    for i in range(m):
        for k in range(span[0, i], span[1, i]):
            basis[i, k] *= inv_total[k]
    for i in range(m):
        lo, hi = span[0, i], span[1, i]
        rhs[i] = _dot(basis, i, work, 2, lo, hi)  # work[2]: the targets
        for j in range(i, m):
            a, z = max(lo, span[0, j]), min(hi, span[1, j])
            gram[i, j] = _dot(basis, i, basis, j, a, z) if z > a else 0.0
    trace = 0.0
    for i in range(m):
        trace += gram[i, i]
    lam = max(regularization * trace / m, 1e-12)
    # Cholesky factor L (lower, in the lower triangle of gram; the upper triangle holds G).
    for i in range(m):
        for j in range(i + 1):
            acc = (gram[j, i] + lam) if i == j else gram[j, i]
            acc -= _dot(gram, i, gram, j, 0, j)
            if i == j:
                if not acc > 0.0:
                    return False
                gram[i, i] = math.sqrt(acc)
            else:
                gram[i, j] = acc / gram[j, j]
    for i in range(m):  # forward: L z = rhs
        acc = rhs[i]
        for q in range(i):
            acc -= gram[i, q] * rhs[q]
        rhs[i] = acc / gram[i, i]
    for i in range(m - 1, -1, -1):  # backward: L^T v = z
        acc = rhs[i]
        for q in range(i + 1, m):
            acc -= gram[q, i] * rhs[q]
        rhs[i] = acc / gram[i, i]
    for i in range(m):
        if not math.isfinite(rhs[i]):
            return False
    for i in range(m):
        v_out[b, i] = rhs[i]
    return True


@kernel_jit(fastmath={"contract", "reassoc"})
def _dot(a, i, b, j, lo, hi):
    """``sum(a[i, lo:hi] * b[j, lo:hi])``, summed in any order (vectorised)."""
    acc = 0.0
    for k in range(lo, hi):
        acc += a[i, k] * b[j, k]
    return acc
