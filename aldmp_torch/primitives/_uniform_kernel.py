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
    grid_scratch,
    hermite_grid,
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
    ``s / L``, projected onto the basis), the start, goal and scaling of eq. (4), L,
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
    proj_t, proj_sum : ndarray, shapes (N, n_out), (N,)
        The transpose of ``uniform_projection``'s ``P / x`` (in the input dtype: the targets are
        rounded to it and projected in it, as a torch matrix product in that dtype would) and
        its sums over the grid (float64): the weights are ``(f P - a_z b_z g sum(P)) / amp``
        with ``f = L^2 y'' + a_z L y' + a_z b_z y`` at the grid points (eq. 23).
    w_out : ndarray, shape (B, d, N)
    start_out, goal_out, amp_out : ndarray, shape (B, d)
    length_out, z0_out, duration_out, pause_out : ndarray, shapes (B,), (B, d), (B,), (B,)
    centers, widths : ndarray, shape (M,)
        Speed basis (eqs. 25-26), float64.
    alpha_x, regularization : float
    v_out : ndarray, shape (B, M)
        Speed weights of eq. (28), written when ``want_speed`` (solved in float64, rounded to
        ``v_out``'s dtype).
    status : ndarray of int8, shape (B,)
    """
    k_pad = pos.shape[1]
    d = pos.shape[2]
    n_out = proj_t.shape[1]
    n_basis = proj_t.shape[0]
    goal_scaling = scaling == 2
    ab = alpha_z * beta
    f_loc = np.empty((d, n_out), dtype=proj_t.dtype)
    grid_seg, grid_coef = grid_scratch(n_out)
    acc = np.empty((d, n_basis), dtype=proj_t.dtype)
    chords = np.empty(k_pad)
    input_max = np.finfo(pos.dtype).max  # squares beyond it: the torch code decides
    smov = np.empty(k_pad)
    keep = np.empty(k_pad, dtype=np.bool_)
    thin = np.empty(k_pad, dtype=np.bool_)
    y = np.empty((k_pad, d))
    dif = np.empty((k_pad, d))
    h = np.empty(k_pad)
    s = np.empty(k_pad)
    m = np.empty((k_pad, d))
    cp = np.empty(k_pad)
    first = np.empty(d)
    last = np.empty(d)
    grid = np.empty(n_out)
    for q in range(n_out):
        grid[q] = q / (n_out - 1)
    speed_buf = speed_scratch(centers, widths, np.finfo(t.dtype).eps, k_pad if want_speed else 0)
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
        # y: all n samples, compacted in place below; dif: scratch until the compacted steps
        total = copy_with_chords(pos, b, n, y, dif, chords, input_max)
        if not math.isfinite(total):  # a NaN/Inf position (or an overflow): torch decides
            continue
        gap = threshold * total / (n - 1)
        keep[0] = True
        smov[0] = 0.0
        n_moving = 1
        pause = 0.0
        margin = 1e-6 * gap
        near_threshold = False
        along = 0.0
        for k in range(n - 1):  # branch-free: a sum that skips a term adds +0.0 (exact)
            chord = chords[k]
            moving = chord > gap
            # float32 and float64 could disagree near the threshold: let torch decide
            near_threshold |= abs(chord - gap) <= margin
            keep[k + 1] = moving
            n_moving += moving
            along += chord if moving else 0.0
            smov[k + 1] = along
            pause += 0.0 if moving else ((t[b, k + 1] - t[b, k]) if has_t else dt)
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
                kept = keep[k] & (cur_bin != prev_bin)
                thin[k] = kept
                prev_bin = cur_bin
                n_thin += kept
            if n_thin >= 3:
                for k in range(n):
                    keep[k] = thin[k]
                gap = max(gap, step)
        keep[n - 1] = True
        before = 0
        n_keep = 0
        for k in range(n - 1):  # branch-free: the last kept sample before the end
            n_keep += keep[k]
            before = k if keep[k] else before
        n_keep += 1  # keep[n - 1]
        if before > 0 and n_keep > 3 and smov[n - 1] - smov[before] < gap:
            keep[before] = False
        # Compaction in place (row c <= k is written after row k was read; the first and the
        # last sample are kept) and the chord-length parameter, rescaled to L.
        c = 0
        if d == 3:  # branch-free: a sample not kept is overwritten by the next one
            for k in range(n):
                y[c, 0], y[c, 1], y[c, 2] = y[k, 0], y[k, 1], y[k, 2]
                c += 1 if keep[k] else 0
        else:
            for k in range(n):
                for j in range(d):
                    y[c, j] = y[k, j]
                c += 1 if keep[k] else 0
        steps_and_chords(y, c, dif, h)
        s[0] = 0.0
        along = 0.0
        for i in range(c - 1):
            along += h[i]
            s[i + 1] = along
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
        # The speed fit (it needs only the arc lengths) between the tangents and the grid, which
        # do not depend on it: the out-of-order core overlaps the latency-bound ends of the
        # tangents' sweep and of the speed fit's solve with the work that follows each.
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
            speed_buf,
            v_out,
        ):
            continue  # no finite solution of eq. (28) here: torch decides
        hermite_grid(
            y, dif, h, s, m, c, grid, 0.0, length, ab, alpha_z, 1.0, f_loc, grid_seg, grid_coef
        )
        project_rows(f_loc, proj_t, acc)
        for j in range(d):
            y0, g = y[0, j], y[c - 1, j]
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
        status[b] = STATUS_OK


_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # ln 2 in two parts (Cody and Waite): n ln 2 is exact
_LN2_LO = 1.90821492927058770002e-10
# The same in float32: ln 2 = 0.693359375 (9 bits: n ln2_hi is exact for |n| < 2^15) + ln2_lo.
_LOG2E_F32 = np.float32(_LOG2E)
_LN2_HI_F32 = np.float32(0.693359375)
_LN2_LO_F32 = np.float32(-2.12194440054690583e-04)
_HALF_F32 = np.float32(0.5)
_T0, _T1, _T2, _T3, _T4, _T5, _T6, _T7 = (np.float32(1.0 / math.factorial(q)) for q in range(8))
#: ``1 / k!`` for k = 0 .. 13: the Taylor polynomial of degree 13 of float64's exp.
_INV_FACTORIAL = tuple(1.0 / math.factorial(k) for k in range(14))
_BIAS_F32 = np.int32(127)
_SHIFT_F32 = np.int32(23)
#: Width of the window of basis functions the banded speed fit evaluates at each sample.
_BAND = 7
#: Lanes of the sums' vectorised loop: each window's run is rounded up to a multiple of it
#: (:func:`_window_sums`), so the scratch arrays hold this many entries past their data.
_PAD = 4
#: The largest half bandwidth of the sums of :func:`_run_normal_equations` done in one pass a
#: basis function (float64 data and M = 20, alpha_x = 2: 9); wider bands take a dot product a pair.
_QMAX = 10


@kernel_jit(fastmath={"contract"}, inline="always")
def _reduce_ln2(x):
    """``n = round(x / ln 2)`` (half up, for ``x <= 0``) and ``r = x - n ln 2`` with ln 2 in
    two parts (Cody and Waite: ``n ln2_hi`` is exact), ``|r| <= ln(2) / 2``."""
    ni = -np.int64(0.5 - x * _LOG2E)  # round half up (x <= 0): truncation of a positive
    nf = float(ni)
    return ni, (x - nf * _LN2_HI) - nf * _LN2_LO


@kernel_jit(fastmath={"contract"}, inline="always")
def _exp_parts(x):
    """``exp(x) = p * 2^n`` for ``-700 < x <= 0``: ``n = round(x / ln 2)`` and the Taylor
    polynomial of degree 13 of ``exp(r)``, ``|r| <= ln(2) / 2`` (truncation below 1e-17
    relative). Inlined into its callers, whose loops LLVM then vectorises."""
    ni, r = _reduce_ln2(x)
    p = _INV_FACTORIAL[13]
    for k in range(12, -1, -1):  # Horner
        p = p * r + _INV_FACTORIAL[k]
    return p, (ni + 1023) << 52


@kernel_jit(fastmath={"contract"}, inline="always")
def _exp_parts_f32(x):
    """:func:`_exp_parts` in float32 arithmetic for a float32 ``-87 < x <= 0``, with the Taylor
    polynomial of degree 7 (truncation below 6e-9 relative, a tenth of float32's unit
    roundoff); ``2^n`` as the bits of a float32."""
    ni = -np.int32(_HALF_F32 - x * _LOG2E_F32)
    nf = np.float32(ni)
    r = (x - nf * _LN2_HI_F32) - nf * _LN2_LO_F32
    p = _T7 * r + _T6
    p = p * r + _T5
    p = p * r + _T4
    p = p * r + _T3
    p = p * r + _T2
    p = p * r + _T1
    p = p * r + _T0
    return p, (ni + _BIAS_F32) << _SHIFT_F32


@kernel_jit(fastmath={"contract"}, inline="always")
def _exp_pair_parts(x):
    """``exp(x) = p * 2^n`` and ``exp(-x) = p' * 2^-n`` for ``-700 < x <= 0``, from one range
    reduction (that of :func:`_exp_parts`): the Taylor polynomial of degree 13 split into its
    even and odd parts, ``E(r^2) +- r O(r^2)`` (the same terms, so the same truncation below
    1e-17 relative; ``E >= 1 > r O`` here, so the difference loses no digits). The exponent
    bits of both powers of two."""
    ni, r = _reduce_ln2(x)
    s = r * r
    e, o = _INV_FACTORIAL[12], _INV_FACTORIAL[13]
    for k in range(10, -1, -2):  # Horner in r^2: the even terms, and the odd ones over r
        e = e * s + _INV_FACTORIAL[k]
        o = o * s + _INV_FACTORIAL[k + 1]
    ro = r * o
    return e + ro, (ni + 1023) << 52, e - ro, (1023 - ni) << 52


@kernel_jit(fastmath={"contract"})
def exp_pair_into(a, out, row, up, down, lo, hi):
    """``out[row, k] = exp(a[k])`` and, in place, ``a[k] = exp(-a[k])`` for ``lo <= k < hi``,
    ``-700 < a[k] <= 0``; ``out`` is 2-D and is not ``a``.

    Written so that LLVM vectorises it (``math.exp`` is a scalar library call, about 4x slower
    per value here): the polynomials of :func:`_exp_pair_parts`, and the powers of two built in
    the exponent bits of a float64 (``up``, ``down``: int64 scratch of length >= hi). Both
    within 2 ulp of numpy's exp on that range (3.2e-16 relative; tests/test_uniform_kernel.py).
    The speed fit's phase and its reciprocal (eq. 24; the targets of eq. 28 divide by the
    phase): one range reduction, and a product in place of a division a sample.
    """
    # Views indexed from 0 up: indices from a run-time ``lo`` would each be checked for
    # numba's wraparound of negative indices, which keeps LLVM from vectorising the loops.
    o, x, u, d = out[row, lo:hi], a[lo:hi], up[lo:hi], down[lo:hi]
    for k in range(hi - lo):
        o[k], u[k], x[k], d[k] = _exp_pair_parts(x[k])
    scale_up = u.view(np.float64)
    scale_down = d.view(np.float64)
    for k in range(hi - lo):
        o[k] *= scale_up[k]
        x[k] *= scale_down[k]


@kernel_jit(fastmath={"contract"})
def exp_flat(a, bits, n, single):
    """``a[k] = exp(a[k])`` in place for ``k < n``, ``-700 < a[k] <= 0`` (as :func:`exp_pair_into`);
    with ``single``, ``exp(float32(a[k]))`` in float32 arithmetic (:func:`_exp_parts_f32`,
    ``-87 < a[k]``), within 2 ulp of float32 of its exact value (tests/test_uniform_kernel.py).
    ``bits``: int64 scratch of length >= n."""
    if single:
        bits32 = bits.view(np.int32)
        for k in range(n):
            p, bits32[k] = _exp_parts_f32(np.float32(a[k]))
            a[k] = p
        scale32 = bits32.view(np.float32)
        for k in range(n):
            a[k] *= scale32[k]
    else:
        for k in range(n):
            a[k], bits[k] = _exp_parts(a[k])
        scale = bits.view(np.float64)
        for k in range(n):
            a[k] *= scale[k]


@kernel_jit(fastmath={"contract"})
def gaussian_into(x, c, h, out, row, bits, total, lo, hi, single):
    """``out[row, k] = exp(-h (x[k] - c)^2)`` as :func:`exp_flat` (the logit must be above
    -700, or -87 with ``single``), added to ``total[k]``, for ``lo <= k < hi``: one basis
    function of eqs. (25)-(26) over a run of samples. Views indexed from 0 up, as in
    :func:`exp_pair_into` (3x faster than indices from ``lo``)."""
    xs, o, ts = x[lo:hi], out[row, lo:hi], total[lo:hi]
    if single:
        bits32 = bits[: hi - lo].view(np.int32)
        for k in range(hi - lo):
            e = xs[k] - c
            p, bits32[k] = _exp_parts_f32(np.float32(-h * (e * e)))
            o[k] = p
        scale32 = bits32.view(np.float32)
        for k in range(hi - lo):
            value = o[k] * scale32[k]
            o[k] = value
            ts[k] += value
    else:
        bs = bits[: hi - lo]
        for k in range(hi - lo):
            e = xs[k] - c
            o[k], bs[k] = _exp_parts(-h * (e * e))
        scale = bs.view(np.float64)
        for k in range(hi - lo):
            value = o[k] * scale[k]
            o[k] = value
            ts[k] += value


@kernel_jit(inline="always")
def negligible_logit(eps, m):
    """The logit below which a term of the speed basis is left out, for data of machine epsilon
    ``eps`` and ``m`` basis functions: ``-(2 + log(m - 1) + log(2 / eps))``.

    The largest term of a sample is at least ``exp(-2)`` (see :func:`speed_weights`) and at
    most ``m - 1`` terms are left out, each below ``exp(-2) eps / (2 (m - 1))``: what is left
    out weighs below ``eps / 2`` (the unit roundoff of the data's dtype) of the sum, so the
    normalised basis is the full softmax of eqs. (22), (27) to within its own rounding
    (tests/test_uniform_kernel.py checks the bound). m = 20: -41.7 in float64, -21.5 in float32.
    """
    return -(2.0 + math.log(max(m - 1, 1)) + math.log(2.0 / eps))


@kernel_jit
def speed_scratch(centers, widths, eps, k):
    """The scratch arrays of :func:`speed_weights` for the speed basis ``centers``, ``widths``
    (M,), data of machine epsilon ``eps`` (the dtype of the timestamps :func:`speed_weights`
    is given) and ``k`` samples, one tuple: allocate once, reuse for every trajectory fitted
    with that basis and dtype. It holds ``lim``, where each basis function matters
    (:func:`speed_weights`), which depends on nothing else."""
    m = centers.shape[0]
    w = max(m, _BAND, _QMAX + 1)
    lim = np.empty((2, m))
    cut = -negligible_logit(eps, m)
    for i in range(m):
        reach = math.sqrt(cut / widths[i])
        lim[0, i], lim[1, i] = centers[i] - reach, centers[i] + reach
    return (
        np.empty((w, m + _BAND)),  # band: the normal matrix, then its L D L^T factors
        np.empty(m + _BAND),  # rhs: right-hand side, then the solution
        np.empty((m + _QMAX, k)),  # basis: per basis function (runs), zero rows past m
        np.empty(_BAND * k + _PAD),  # vals: the windows' basis terms, a function at a time
        np.empty(_BAND * k + _PAD, dtype=np.float32),  # vals32: the same for float32 data
        np.empty((4, k + _PAD)),  # work: logits, phases, targets, sums
        np.empty(_BAND * k, dtype=np.int64),  # bits: exponent bits of the exponentials
        np.empty((2, m), dtype=np.int64),  # span: the runs (windows: offsets in vals)
        np.empty(max(k, m) + 1, dtype=np.int64),  # start: the runs of the windows
        lim,  # where each basis function matters: c_i -+ sqrt(cut / h_i)
    )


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
    scratch,
    v_out,
):
    """Ridge least squares of eq. (28) for trajectory ``b``, written to ``v_out[b]``.

    As the torch reference (``_aldmp_core``): at every sample the phase of its arc length along
    the moving path (eq. 24), the speed of the segment that starts there (eq. 19; the last sample
    repeats the last segment), the target ``(s_dot - 1) / x`` and the normalised basis; the ridge
    term is ``regularization`` times the mean diagonal of the normal matrix (at least 1e-12).

    The basis is banded in the phase. A logit ``-h_i (x - c_i)^2`` is below the cut of
    :func:`negligible_logit` outside ``c_i -+ sqrt(cut / h_i)`` (``lim``), and what is left out
    weighs below the unit roundoff of the data's dtype. The largest logit of a sample is at least
    -2: with ``h_i = 2 / (c_i - c_{i+1})^2`` (eq. 26) a phase ``x = c_i - u (c_i - c_{i+1})``,
    ``u`` in [0, 1], between two centres has logit ``-2 u^2`` for ``c_i``; with M = 1 the logit
    is ``-(1 - x)^2 > -1``. So the softmax needs no shift by its maximum, and a sum below 0.13
    (which the basis cannot give) is deferred. Two basis functions meet only where both matter,
    so the normal matrix is banded; it is factored (``L D L^T``) and solved in its band.

    Where the basis functions that matter at any phase fit in a window of ``_BAND`` (float32
    data and M = 20, alpha_x = 2: at most 7), each sample gets the window that starts at its
    first one (:func:`_band_normal_equations`, long vectorised passes). Otherwise the work
    is done a basis function at a time over its run of samples (:func:`_run_normal_equations`).

    Precision: float64 throughout for float64 data (``t.dtype``). For float32 data the cut is
    float32's and the exponentials are evaluated in float32 (within 2 ulp of float32, on logits
    computed in float64): the torch reference computes this design matrix in float32 too (the
    softmax in the data's dtype), so the basis is the same to float32 rounding; the sums, the
    normal matrix, the factorisation and the solves stay float64.

    ``scratch`` is :func:`speed_scratch` of ``centers``, ``widths``, the eps of ``t.dtype`` and
    ``K`` (its ``lim`` is that basis's and dtype's). Returns False (and writes nothing) when a
    sum of basis terms is below 0.13, the factorisation meets a non-positive pivot or
    the solution is not finite; the inputs are checked beforehand, so none of these should
    happen.
    """
    band, rhs, basis, vals, vals32, work, bits, span, start, lim = scratch
    m = centers.shape[0]
    if not alpha_x <= 700.0:  # the phase would underflow (exp_pair_into's range): torch decides
        return False
    single = np.finfo(t.dtype).eps > 1e-10  # float32 data
    arg, xk, target = work[0], work[1], work[2]
    per_length = -alpha_x / length
    for k in range(n):
        arg[k] = smov[k] * per_length
    # The phase, eq. (24), in xk and its reciprocal (exp of the opposite) in arg.
    exp_pair_into(arg, work, 1, bits[:n], bits[n : 2 * n], 0, n)
    # Sample k < n - 1 starts segment k; the last repeats segment n - 2. Views from 0 up and
    # no branch in the loops, so that they vectorise.
    sk, ix, ys = smov[:n], arg[:n], target[:n]
    if has_t:
        tb = t[b, :n]
        for k in range(n - 1):
            dt_k = tb[k + 1] - tb[k]
            dt_k = dt_k if dt_k > 1e-300 else 1e-300
            ys[k] = ((sk[k + 1] - sk[k]) / dt_k - 1.0) * ix[k]
        dt_k = tb[n - 1] - tb[n - 2]
        dt_k = dt_k if dt_k > 1e-300 else 1e-300
        ys[n - 1] = ((sk[n - 1] - sk[n - 2]) / dt_k - 1.0) * ix[n - 1]
    else:  # one step: times its reciprocal (a division a sample is the pass's cost)
        dt_k = dt if dt > 1e-300 else 1e-300
        rate = 1.0 / dt_k
        for k in range(n - 1):
            ys[k] = ((sk[k + 1] - sk[k]) * rate - 1.0) * ix[k]
        ys[n - 1] = ((sk[n - 1] - sk[n - 2]) * rate - 1.0) * ix[n - 1]
    q = -1
    if m >= _BAND:
        q = _band_normal_equations(
            xk,
            target,
            n,
            centers,
            widths,
            single,
            lim,
            vals,
            vals32,
            bits,
            start,
            span[0],
            band,
            rhs,
        )
    if q == -1:  # the window is too narrow for this basis (or M < _BAND)
        q = _run_normal_equations(
            xk, work, n, centers, widths, single, lim, basis, bits, span, work[3], band, rhs
        )
    if q < 0 or not _band_solve(band, rhs, m, q, regularization):
        return False
    for i in range(m):
        v_out[b, i] = rhs[i]
    return True


@kernel_jit(fastmath={"contract"})
def _band_normal_equations(
    xk, target, n, centers, widths, single, lim, vals, vals32, bits, start, off, band, rhs
):
    """Normal equations of eq. (28), one window of ``_BAND`` basis functions per sample.

    Sample ``k`` gets the window that starts at the first basis function that matters there
    (at most ``M - _BAND``). The phase falls along the samples, so the samples of one window
    form a run, ``start[w] .. start[w + 1] - 1`` for the window that starts at ``w``, found by
    one scan; basis function ``i`` is evaluated on the runs of the windows that hold it, one
    run of samples ``start[max(i - 6, 0)] .. start[min(i, M - 7) + 1] - 1`` (7 n terms in
    all). Its terms are stored one function after the other (function ``i`` at sample ``k``
    in ``vals[off[i] + k]``), so that every pass is a long loop that LLVM vectorises: the
    logits a function at a time (:func:`_function_logits`), all exponentials at once
    (:func:`exp_flat`), then the normalisation by each sample's sum and the window's 28 sums
    of products and 7 right-hand sides over its run, added to the band (``band[b - a, w + a]``;
    :func:`_window_sums`, every window in one call).

    Returns the half bandwidth ``_BAND - 1``; -1 (nothing written) where a basis function past
    the window can matter (``lim``); -2 where a sum of basis terms is below 0.13.
    """
    m = centers.shape[0]
    floor = -87.0 if single else -700.0  # exp_flat's range; such terms weigh nothing
    for i in range(m - _BAND):
        # Phases just above lim[0, i] have their first basis function at i (lim[0] falls):
        # the basis functions past the window must not matter there.
        if lim[0, i] < lim[1, i + _BAND]:
            return -1
    nw = m - _BAND + 1  # windows
    k = 0
    for w in range(nw - 1):  # window w takes the samples above lim[0, w] after window w - 1
        start[w] = k
        down = lim[0, w]
        # The phases fall along the samples: whole blocks of 8 above it, then the count of
        # those above it in the next block (its first ones).
        while k + 8 <= n and xk[k + 7] > down:
            k += 8
        k += _count_above(xk, k, min(k + 8, n), down)
    start[nw - 1] = k
    start[nw] = n
    q = 0
    for i in range(m):  # the logits, a basis function at a time over the runs that hold it
        lo = start[max(i - _BAND + 1, 0)]
        hi = start[min(i, nw - 1) + 1]
        off[i] = q - lo
        if hi > lo:
            if single:  # float32 storage: the exponentials vectorise twice as wide
                _function_logits(xk, lo, hi, centers[i], widths[i], floor, vals32, q)
            else:
                _function_logits(xk, lo, hi, centers[i], widths[i], floor, vals, q)
        q += hi - lo
    for o in range(_BAND):
        for i in range(m):
            band[o, i] = 0.0
    for i in range(m):
        rhs[i] = 0.0
    for k in range(n, n + _PAD - 1):  # what the last lanes of a run read past the data
        target[k] = 0.0
    if single:
        exp_flat32(vals32, bits.view(np.int32), q)
        for k in range(q, q + _PAD - 1):
            vals32[k] = 0.0
        good = _window_sums(vals32, off, start, nw, target, band, rhs)
    else:
        exp_flat(vals, bits, q, False)
        for k in range(q, q + _PAD - 1):
            vals[k] = 0.0
        good = _window_sums(vals, off, start, nw, target, band, rhs)
    if good != n:  # a sum of basis terms below 0.13
        return -2
    return _BAND - 1


@kernel_jit(inline="always")
def _count_above(xk, lo, hi, down):
    """How many of ``xk[lo:hi]`` are above ``down``: for the falling phases, the length of the
    run from ``lo`` that is above it (a branch-free count, which vectorises)."""
    xr = xk[lo:hi]
    count = 0
    for j in range(hi - lo):
        count += xr[j] > down
    return count


@kernel_jit(fastmath={"contract"})
def _function_logits(xk, lo, hi, c, h, floor, out, q):
    """The logits ``-h (x_k - c)^2`` of one basis function of :func:`_band_normal_equations`
    for the samples ``lo .. hi - 1``, at least ``floor``, stored in ``out[q : q + hi - lo]``
    in ``out``'s dtype (one output stream: the loop vectorises at any length)."""
    xr = xk[lo:hi]
    y = out[q : q + hi - lo]
    neg = -h
    for j in range(hi - lo):
        e = xr[j] - c
        y[j] = max(neg * (e * e), floor)


@kernel_jit(fastmath={"contract"})
def exp_flat32(a, bits32, n):
    """:func:`exp_flat` with ``single`` for a float32 ``a`` (``-87 < a[k] <= 0``), in place,
    with int32 scratch ``bits32``: all in 32-bit lanes. The same values as :func:`exp_flat`
    of the same float32 logits: ``p 2^n`` is exact in float32 above ``exp(-87)``."""
    for k in range(n):
        a[k], bits32[k] = _exp_parts_f32(a[k])
    scale = bits32.view(np.float32)
    for k in range(n):
        a[k] *= scale[k]


@kernel_jit(fastmath={"reassoc", "contract"})
def _window_sums(vals, off, start, nw, y, band, rhs):
    """The sums of :func:`_band_normal_equations`: for each window ``w`` of its ``nw``, over
    its run ``start[w] .. start[w + 1] - 1`` (basis function ``w + a`` at sample ``k`` in
    ``vals[off[w + a] + k]``, targets ``y[k]``), added to ``band`` and ``rhs``: dot products
    over the run, summed in any order (a loop LLVM vectorises along the samples, over the run
    rounded up to whole vectors: ``vals`` and ``y`` need ``_PAD - 1`` finite entries past their
    data). Returns the number of samples whose sum of basis terms is above 0.13."""
    good = 0
    for w in range(nw):
        lo, hi = start[w], start[w + 1]
        g00 = g11 = g22 = g33 = g44 = g55 = g66 = 0.0
        g01 = g12 = g23 = g34 = g45 = g56 = 0.0
        g02 = g13 = g24 = g35 = g46 = 0.0
        g03 = g14 = g25 = g36 = 0.0
        g04 = g15 = g26 = 0.0
        g05 = g16 = 0.0
        g06 = 0.0
        r0 = r1 = r2 = r3 = r4 = r5 = r6 = 0.0
        # The run rounded up to a multiple of _PAD (LLVM's vector width here): a loop with no
        # scalar remainder. The samples past the run read the next terms of the storage (finite:
        # other basis terms or the zeros past them, targets zeroed past n) and weigh 0.
        size = hi - lo
        up = lo + ((size + _PAD - 1) & -_PAD)
        # Views, indexed from 0 up: no wraparound of negative indices to keep LLVM from vectorising.
        x0, x1 = vals[off[w] + lo : off[w] + up], vals[off[w + 1] + lo : off[w + 1] + up]
        x2, x3 = vals[off[w + 2] + lo : off[w + 2] + up], vals[off[w + 3] + lo : off[w + 3] + up]
        x4, x5 = vals[off[w + 4] + lo : off[w + 4] + up], vals[off[w + 5] + lo : off[w + 5] + up]
        x6 = vals[off[w + 6] + lo : off[w + 6] + up]
        yk = y[lo:up]
        for k in range(up - lo):
            v0 = np.float64(x0[k])  # float32 storage: the arithmetic stays float64
            v1 = np.float64(x1[k])
            v2 = np.float64(x2[k])
            v3 = np.float64(x3[k])
            v4 = np.float64(x4[k])
            v5 = np.float64(x5[k])
            v6 = np.float64(x6[k])
            total = v0 + v1 + v2 + v3 + v4 + v5 + v6
            inside = k < size
            good += inside & (total > 0.13)  # above exp(-2) (NaN is not)
            inv = (1.0 / total) if inside else 0.0  # the normalised basis of eqs. (22), (27)
            v0 *= inv
            v1 *= inv
            v2 *= inv
            v3 *= inv
            v4 *= inv
            v5 *= inv
            v6 *= inv
            tk = yk[k]
            r0 += v0 * tk
            r1 += v1 * tk
            r2 += v2 * tk
            r3 += v3 * tk
            r4 += v4 * tk
            r5 += v5 * tk
            r6 += v6 * tk
            g00 += v0 * v0
            g11 += v1 * v1
            g22 += v2 * v2
            g33 += v3 * v3
            g44 += v4 * v4
            g55 += v5 * v5
            g66 += v6 * v6
            g01 += v0 * v1
            g12 += v1 * v2
            g23 += v2 * v3
            g34 += v3 * v4
            g45 += v4 * v5
            g56 += v5 * v6
            g02 += v0 * v2
            g13 += v1 * v3
            g24 += v2 * v4
            g35 += v3 * v5
            g46 += v4 * v6
            g03 += v0 * v3
            g14 += v1 * v4
            g25 += v2 * v5
            g36 += v3 * v6
            g04 += v0 * v4
            g15 += v1 * v5
            g26 += v2 * v6
            g05 += v0 * v5
            g16 += v1 * v6
            g06 += v0 * v6
        band[0, w + 0] += g00
        band[0, w + 1] += g11
        band[0, w + 2] += g22
        band[0, w + 3] += g33
        band[0, w + 4] += g44
        band[0, w + 5] += g55
        band[0, w + 6] += g66
        band[1, w + 0] += g01
        band[1, w + 1] += g12
        band[1, w + 2] += g23
        band[1, w + 3] += g34
        band[1, w + 4] += g45
        band[1, w + 5] += g56
        band[2, w + 0] += g02
        band[2, w + 1] += g13
        band[2, w + 2] += g24
        band[2, w + 3] += g35
        band[2, w + 4] += g46
        band[3, w + 0] += g03
        band[3, w + 1] += g14
        band[3, w + 2] += g25
        band[3, w + 3] += g36
        band[4, w + 0] += g04
        band[4, w + 1] += g15
        band[4, w + 2] += g26
        band[5, w + 0] += g05
        band[5, w + 1] += g16
        band[6, w + 0] += g06
        rhs[w + 0] += r0
        rhs[w + 1] += r1
        rhs[w + 2] += r2
        rhs[w + 3] += r3
        rhs[w + 4] += r4
        rhs[w + 5] += r5
        rhs[w + 6] += r6
    return good


@kernel_jit(fastmath={"contract"})
def _run_normal_equations(
    xk, work, n, centers, widths, single, lim, basis, bits, span, total, band, rhs
):
    """Normal equations of eq. (28), a basis function at a time over its run of samples.

    The samples where basis function ``i`` matters (``lim``) form one run ``span[:, i]``,
    found by two pointers (the phase falls along the samples); its terms are computed in one
    vectorised pass (:func:`gaussian_into`) into ``basis[i]`` and summed into ``total``; the
    normal matrix's entries are dot products over the overlaps of two runs.

    Returns the half bandwidth (the farthest pair of overlapping runs), or -2 where a sum of
    basis terms is below 0.13.
    """
    m = centers.shape[0]
    for k in range(n):
        total[k] = 0.0
    for i in range(m + _QMAX):  # zero outside the runs: the one-pass sums read every row there
        for k in range(n):
            basis[i, k] = 0.0
    lo, hi = 0, 0
    prev_up, prev_down = math.inf, math.inf
    for i in range(m):
        down, up = lim[0, i], lim[1, i]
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
        gaussian_into(xk, centers[i], widths[i], basis, i, bits, total, lo, hi, single)
    for k in range(n):
        if not total[k] > 0.13:  # above exp(-2) (NaN lands here too)
            return -2
        total[k] = 1.0 / total[k]
    for i in range(m):
        row, inv = basis[i, span[0, i] : span[1, i]], total[span[0, i] : span[1, i]]
        for k in range(row.shape[0]):  # from 0 up (see exp_pair_into)
            row[k] *= inv[k]
    q = 0
    for i in range(m):
        for j in range(m - 1, i + q, -1):
            if max(span[0, i], span[0, j]) < min(span[1, i], span[1, j]):
                q = j - i
                break
    if q <= _QMAX:
        _run_sums(basis, work[2], span, m, band, rhs)  # work[2]: the targets
        return q
    for i in range(m):
        lo, hi = span[0, i], span[1, i]
        rhs[i] = _dot(basis, i, work, 2, lo, hi)
        for j in range(i, min(m, i + q + 1)):
            a, z = max(lo, span[0, j]), min(hi, span[1, j])
            band[j - i, i] = _dot(basis, i, basis, j, a, z) if z > a else 0.0
    return q


@kernel_jit(fastmath={"reassoc", "contract"})
def _run_sums(basis, y, span, m, band, rhs):
    """The sums of :func:`_run_normal_equations` for a half bandwidth of at most ``_QMAX``: for
    each basis function ``i`` one pass over its run, ``G[i, i + o] = sum_k basis[i, k]
    basis[i + o, k]`` for ``o = 0 .. _QMAX`` and ``rhs[i] = sum_k basis[i, k] y[k]`` (a loop
    LLVM vectorises along the samples, summed in any order). ``basis`` is zero outside the runs
    and in its rows past ``m``, so the pairs that do not overlap there, and the diagonals past
    the half bandwidth, sum to 0 exactly."""
    for i in range(m):
        lo, hi = span[0, i], span[1, i]
        g0 = g1 = g2 = g3 = g4 = g5 = g6 = g7 = g8 = g9 = g10 = r = 0.0
        x0, x1, x2 = basis[i, lo:hi], basis[i + 1, lo:hi], basis[i + 2, lo:hi]
        x3, x4, x5 = basis[i + 3, lo:hi], basis[i + 4, lo:hi], basis[i + 5, lo:hi]
        x6, x7, x8 = basis[i + 6, lo:hi], basis[i + 7, lo:hi], basis[i + 8, lo:hi]
        x9, x10, yk = basis[i + 9, lo:hi], basis[i + 10, lo:hi], y[lo:hi]
        for k in range(hi - lo):
            v = x0[k]
            g0 += v * v
            g1 += v * x1[k]
            g2 += v * x2[k]
            g3 += v * x3[k]
            g4 += v * x4[k]
            g5 += v * x5[k]
            g6 += v * x6[k]
            g7 += v * x7[k]
            g8 += v * x8[k]
            g9 += v * x9[k]
            g10 += v * x10[k]
            r += v * yk[k]
        band[0, i], band[1, i], band[2, i], band[3, i] = g0, g1, g2, g3
        band[4, i], band[5, i], band[6, i], band[7, i] = g4, g5, g6, g7
        band[8, i], band[9, i], band[10, i] = g8, g9, g10
        rhs[i] = r


@kernel_jit(fastmath={"contract"})
def _band_solve(band, rhs, m, q, regularization):
    """Solve ``(G + lam I) v = rhs`` in place (``v`` in ``rhs``) for the symmetric ``G`` of half
    bandwidth ``q`` stored by diagonals, ``band[o, i] = G[i, i + o]``; ``lam`` is
    ``regularization`` times the mean diagonal (at least 1e-12), as the torch reference's.

    Banded ``L D L^T`` factorisation (no square roots), right-looking: column ``j`` (pivot
    ``D[j]``, then ``L[j + o, j]``), then the update of the rows below it (independent
    multiply-adds), overwriting the band: ``L[i, j]`` in ``band[i - j, j]``, ``1 / D[j]`` on the
    diagonal; then the unit triangular solves around the scaling by ``1 / D``. The chain from one
    pivot to the next is a division and two multiply-adds (a Cholesky factor adds a square root
    to it). ``band`` and ``rhs`` need ``m + q`` columns (:func:`speed_scratch`). False on a
    non-positive pivot or a solution that is not finite.
    """
    trace = 0.0
    for i in range(m):
        trace += band[0, i]
    lam = max(regularization * trace / m, 1e-12)
    for i in range(m):
        band[0, i] += lam
    if q == _BAND - 1:
        # Extended by q rows and columns of the identity, so that every loop below has a
        # constant trip count (unrolled): the solution's first m entries are unchanged.
        for o in range(_BAND):
            for i in range(m - o, m + _BAND - 1):
                if i >= m or o > 0:
                    band[o, i] = 1.0 if o == 0 else 0.0
        for i in range(m, m + _BAND - 1):
            rhs[i] = 0.0
        for j in range(m):
            d = band[0, j]
            if not d > 0.0:
                return False
            inv = 1.0 / d
            band[0, j] = inv
            for o1 in range(1, _BAND):
                l1 = band[o1, j] * inv
                for o2 in range(o1, _BAND):
                    band[o2 - o1, j + o1] -= l1 * band[o2, j]
                band[o1, j] = l1
        for j in range(m):
            z = rhs[j]
            for o in range(1, _BAND):
                rhs[j + o] -= band[o, j] * z
            rhs[j] = z * band[0, j]
        for i in range(m - 1, -1, -1):
            acc = rhs[i]
            for o in range(_BAND - 1, 0, -1):
                acc -= band[o, i] * rhs[i + o]
            rhs[i] = acc
    else:
        for j in range(m):  # right-looking: column j of L, then the update of what follows
            d = band[0, j]
            if not d > 0.0:
                return False
            inv = 1.0 / d
            band[0, j] = inv
            top = min(q, m - 1 - j)
            for o1 in range(1, top + 1):
                l1 = band[o1, j] * inv
                for o2 in range(o1, top + 1):
                    band[o2 - o1, j + o1] -= l1 * band[o2, j]
                band[o1, j] = l1
        for j in range(m):  # forward: L z = rhs, a column at a time, then z / D
            z = rhs[j]
            for o in range(1, min(q, m - 1 - j) + 1):
                rhs[j + o] -= band[o, j] * z
            rhs[j] = z * band[0, j]
        for i in range(m - 1, -1, -1):  # backward: L^T v = z / D, the newest term last
            acc = rhs[i]
            for o in range(min(q, m - 1 - i), 0, -1):
                acc -= band[o, i] * rhs[i + o]
            rhs[i] = acc
    for i in range(m):
        if not math.isfinite(rhs[i]):
            return False
    return True


@kernel_jit(fastmath={"contract", "reassoc"})
def _dot(a, i, b, j, lo, hi):
    """``sum(a[i, lo:hi] * b[j, lo:hi])``, summed in any order (vectorised; views from 0 up,
    see :func:`exp_pair_into`)."""
    x, y = a[i, lo:hi], b[j, lo:hi]
    acc = 0.0
    for k in range(hi - lo):
        acc += x[k] * y[k]
    return acc
