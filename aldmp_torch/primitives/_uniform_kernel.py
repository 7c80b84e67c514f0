"""Fused CPU kernel of the uniform AL-DMP method (numba), one trajectory per loop iteration.

:func:`aldmp_torch.primitives.aldmp._fit_uniform` and the helpers it uses express the uniform
method as about forty batched tensor passes plus a sequential tridiagonal sweep; on a CPU each pass
streams the whole chunk through memory. This module does the same per-trajectory work (validation,
pause detection, thinning, compaction, the C2 spline or Bessel tangents over chord length, the
resampling uniform in ``s / L``, the forcing targets of eq. (23) and, when asked for, the
least-squares fit of the speed profile, eq. 28) in one pass over each trajectory, with scalar
float64 arithmetic in cache-resident buffers. What is shared by the batch (the projection onto
the basis, eqs. 21-22) stays a matrix product in torch.

The kernel is an accelerator, not a second definition: the torch code is the reference, used on
GPUs, for autograd and whenever numba is absent, and the tests compare the two. Every trajectory
the kernel does not fit with certainty (too few samples, NaN/Inf, non-increasing timestamps, a
zero-length path, start == goal under ``scaling="goal"``, fewer moving samples than needed, with
a margin around each threshold) gets a non-zero status and is fitted by the torch code, which also
words the problem report; so both backends reject exactly the same trajectories.

Shapes follow the package contract: ``pos (B, K, d)``, ``t (B, K)``, ``lengths (B,)``; the
targets are written time last, ``f (B, d, n_out)``, ready for the projection.
"""

from __future__ import annotations

import math

import numpy as np

from ..problems import Problem

try:  # numba is a dependency, but the torch backend must keep working without it
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is missing
    HAVE_NUMBA = False


def _jit(fn):
    """Compile ``fn`` lazily (GIL released, IEEE division), cached on disk where possible.

    Numba caches next to this file or in the user's cache directory; where neither is writable
    it refuses ``cache=True`` at decoration time, and the kernel is then compiled per process.
    """
    if not HAVE_NUMBA:  # pragma: no cover
        return fn
    try:
        return numba.njit(nogil=True, cache=True, error_model="numpy")(fn)
    except RuntimeError:  # pragma: no cover - no writable cache location
        return numba.njit(nogil=True, error_model="numpy")(fn)


#: Status codes, from the one problem table: fitted here, or "let the torch code decide" (the
#: torch reference then words the problem, if there is one).
STATUS_OK = int(Problem.OK)
STATUS_DEFER = int(Problem.DEFERRED)

_TINY = 1e-300


@_jit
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
    goal_scaling,
    use_spline,
    alpha_z,
    beta,
    f_out,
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

    Writes the forcing targets of eq. (23) at ``n_out`` points uniform in ``s / L``, L, z0, the
    duration, the pause time and (``want_speed``) the speed weights of eq. (28), and a status:
    ``STATUS_OK``, or ``STATUS_DEFER`` for a trajectory left to the torch code (outputs unset).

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
    goal_scaling : bool
        ``scaling == "goal"`` (then start == goal in a dimension defers to torch).
    use_spline : bool
        C2 spline tangents (``interpolation="spline"``), else Bessel tangents.
    f_out : ndarray, shape (B, d, n_out)
        Receives ``L^2 y'' + a_z L y' + a_z b_z y`` (eq. 23 before ``- a_z b_z g`` and the
        division by ``amp x``, which the caller folds into the projection).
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
    n_out = f_out.shape[2]
    ab = alpha_z * beta
    chords = np.empty(k_pad)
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
    n_speed = centers.shape[0]
    gram = np.empty((n_speed, n_speed))
    rhs_v = np.empty(n_speed)
    phi = np.empty(n_speed)
    for b in range(lo, hi):
        n = lengths[b]
        status[b] = STATUS_DEFER
        if n < min_samples or n < 3:
            continue
        finite = True
        for k in range(n):
            for j in range(d):
                if not math.isfinite(pos[b, k, j]):
                    finite = False
            if has_t and not math.isfinite(t[b, k]):
                finite = False
        if not finite:
            continue
        if has_t:
            increasing = True
            for k in range(n - 1):
                if not t[b, k + 1] > t[b, k]:
                    increasing = False
            if not increasing:
                continue
        # Pauses (stationary segments) and the arc length along the moving path.
        total = 0.0
        for k in range(n - 1):
            acc = 0.0
            for j in range(d):
                e = float(pos[b, k + 1, j]) - float(pos[b, k, j])
                acc += e * e
            chords[k] = math.sqrt(acc)
            total += chords[k]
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
        scale = 1e-30
        for j in range(d):
            scale = max(scale, abs(float(pos[b, 0, j])), abs(float(pos[b, n - 1, j])))
        if total <= 200.0 * eps * scale:
            continue
        if goal_scaling:
            limit = 2e-6 * max(total, scale * eps)
            coincide = False
            for j in range(d):
                if abs(float(pos[b, n - 1, j]) - float(pos[b, 0, j])) <= limit:
                    coincide = True
            if coincide:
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
        for k in range(n):
            if keep[k]:
                for j in range(d):
                    y[c, j] = pos[b, k, j]
                c += 1
        s[0] = 0.0
        for i in range(c - 1):
            acc = 0.0
            for j in range(d):
                e = y[i + 1, j] - y[i, j]
                dif[i, j] = e
                acc += e * e
            h[i] = math.sqrt(acc)
            s[i + 1] = s[i] + h[i]
        rescale = length / max(s[c - 1], _TINY)
        for i in range(c - 1):
            h[i] = max(h[i] * rescale, _TINY)
            s[i + 1] = s[i + 1] * rescale
        # Knot tangents: three-point end slopes, C2 spline (Thomas sweep) or Bessel inside.
        h0, h1 = h[0], h[1]
        ha, hb = h[c - 3], h[c - 2]
        for j in range(d):
            first[j] = ((2 * h0 + h1) / (h0 * (h0 + h1))) * dif[0, j] - (
                h0 / (h1 * (h0 + h1))
            ) * dif[1, j]
            last[j] = ((2 * hb + ha) / (hb * (ha + hb))) * dif[c - 2, j] - (
                hb / (ha * (ha + hb))
            ) * dif[c - 3, j]
            m[0, j] = first[j]
            m[c - 1, j] = last[j]
        if use_spline and k_pad > 3:
            # rows r = 1 .. c-2: h_r m_{r-1} + 2 (h_{r-1} + h_r) m_r + h_{r-1} m_{r+1} = rhs_r
            for r in range(1, c - 1):
                hl, hr = h[r - 1], h[r]
                upper = hl if r < c - 2 else 0.0
                pivot = 2.0 * (hl + hr)
                if r > 1:
                    pivot -= hr * cp[r - 1]
                inv = 1.0 / pivot
                cp[r] = upper * inv
                for j in range(d):
                    rhs = 3.0 * (hr / hl) * dif[r - 1, j] + 3.0 * (hl / hr) * dif[r, j]
                    if r == 1:
                        rhs -= hr * first[j]
                    else:
                        rhs -= hr * m[r - 1, j]
                    if r == c - 2:
                        rhs -= hl * last[j]
                    m[r, j] = rhs * inv
            for r in range(c - 3, 0, -1):
                for j in range(d):
                    m[r, j] -= cp[r] * m[r + 1, j]
        else:
            for r in range(1, c - 1):
                hl, hr = h[r - 1], h[r]
                for j in range(d):
                    m[r, j] = (hr * dif[r - 1, j] / hl + hl * dif[r, j] / hr) / (hl + hr)
        # Resampling uniform in s / L and the forcing targets (Hermite form of each segment).
        i = 0
        for q in range(n_out):
            target = length * q / (n_out - 1)
            while i + 1 <= c - 2 and s[i + 1] <= target:
                i += 1
            hs = h[i]
            tau = min(max((target - s[i]) / hs, 0.0), 1.0)
            t2 = tau * tau
            t3 = t2 * tau
            h01, h10, h11 = -2 * t3 + 3 * t2, t3 - 2 * t2 + tau, t3 - t2
            dh01, dh10, dh11 = -6 * t2 + 6 * tau, 3 * t2 - 4 * tau + 1, 3 * t2 - 2 * tau
            d2h01, d2h10, d2h11 = -12 * tau + 6, 6 * tau - 4, 6 * tau - 2
            r0 = length / hs
            c_d = r0 * r0 * d2h01 + alpha_z * r0 * dh01 + ab * h01
            c_m0 = length * (r0 * d2h10 + alpha_z * dh10) + ab * h10 * hs
            c_m1 = length * (r0 * d2h11 + alpha_z * dh11) + ab * h11 * hs
            for j in range(d):
                f_out[b, j, q] = (
                    ab * y[i, j] + c_d * dif[i, j] + c_m0 * m[i, j] + c_m1 * m[i + 1, j]
                )
        for j in range(d):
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
            phi,
            v_out,
        ):
            continue  # no finite solution of eq. (28) here: torch decides
        status[b] = STATUS_OK


_NEGLIGIBLE_LOGIT = -40.0  # exp(-40) = 4e-18: below float64 resolution next to the largest term


@_jit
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
    phi,
    v_out,
):
    """Ridge least squares of eq. (28) for trajectory ``b``, written to ``v_out[b]``.

    As the torch code (``aldmp._fit_speed``): at every sample the phase of its arc length along
    the moving path (eq. 24), the speed of the segment that starts there (eq. 19; the last sample
    repeats the last segment), the target ``(s_dot - 1) / x`` and the normalised basis; the ridge
    term is ``regularization`` times the mean diagonal of the normal matrix (at least 1e-12).
    Basis terms more than 40 below the largest logit of a sample are dropped from its softmax
    (their weight is below 1e-17), which makes the normal matrix banded.

    Returns False (and writes nothing) when the Cholesky factorisation meets a non-positive pivot
    or the solution is not finite; the inputs are checked beforehand, so neither should happen.
    """
    m = centers.shape[0]
    for i in range(m):
        rhs[i] = 0.0
        for j in range(m):
            gram[i, j] = 0.0
    for k in range(n):
        x = math.exp(-alpha_x * smov[k] / length)
        seg = min(k, n - 2)
        dt_k = (t[b, seg + 1] - t[b, seg]) if has_t else dt
        speed = (smov[seg + 1] - smov[seg]) / max(dt_k, 1e-300)
        target = (speed - 1.0) / x
        top = -1e300
        for i in range(m):
            e = x - centers[i]
            phi[i] = -widths[i] * e * e
            top = max(top, phi[i])
        total = 0.0
        lo, hi = m, -1
        for i in range(m):
            a = phi[i] - top
            if a > _NEGLIGIBLE_LOGIT:
                phi[i] = math.exp(a)
                total += phi[i]
                lo = min(lo, i)
                hi = max(hi, i)
            else:
                phi[i] = 0.0
        inv_total = 1.0 / total
        for i in range(lo, hi + 1):
            p = phi[i] * inv_total
            rhs[i] += p * target
            for j in range(i, hi + 1):
                gram[i, j] += p * phi[j] * inv_total
    trace = 0.0
    for i in range(m):
        trace += gram[i, i]
    lam = max(regularization * trace / m, 1e-12)
    # Cholesky factor L (lower, in the lower triangle of gram; the upper triangle holds G).
    for i in range(m):
        for j in range(i + 1):
            acc = (gram[j, i] + lam) if i == j else gram[j, i]
            for q in range(j):
                acc -= gram[i, q] * gram[j, q]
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
