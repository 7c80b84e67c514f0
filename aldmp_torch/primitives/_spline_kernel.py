"""Numba helpers shared by the fused CPU kernels, and how every kernel is compiled and cached.

The kernels of ``_uniform_kernel.py`` (AL-DMP over arc length) and ``_time_kernel.py`` (DMP and
B-spline over normalised time) build the same cubic interpolants of a trajectory: three-point end
slopes, knot tangents of the C2 spline (a Thomas sweep) or Bessel tangents, and the Hermite form
of each segment evaluated on a grid together with the first two derivatives; they test a path
for the same degeneracies. Those pieces live here once, as the torch reference has them once
(``_batch.hermite_resample``, ``_spline``).

Cache versioning. numba caches a compiled function on disk keyed on its own bytecode and on the
time stamp of its own source file; machine code of a helper from another module is compiled into
the caller, and an edit of that module would not invalidate the caller's entry, so an old
version of the helper would keep running. :func:`kernel_jit` therefore folds a hash of the
source files a kernel depends on (``depends``) into the key of each of its cache entries: after an
edit of this file the kernels that use it compile afresh on their next call (old entries stay in
the index, unused). tests/test_spline_kernel.py checks it with an edited helper in a new process.

This module imports nothing from the package, so that it can be loaded on its own.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

try:  # numba is a dependency, but the torch backends must keep working without it
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is missing
    HAVE_NUMBA = False


def source_version(*modules) -> str:
    """SHA-256 of the source files of ``modules`` (empty string for none).

    A module whose source cannot be read (a frozen or compiled-only install) gives a key that
    changes with every process, so that nothing is reused that could be stale.
    """
    h = hashlib.sha256()
    for mod in modules:
        try:
            with open(mod.__file__, "rb") as fh:
                h.update(fh.read())
        except (OSError, TypeError, AttributeError):  # pragma: no cover - no source file
            import os

            h.update(os.urandom(16))
    return h.hexdigest() if modules else ""


if HAVE_NUMBA:
    from numba.core.caching import FunctionCache

    class _VersionedCache(FunctionCache):
        """numba's function cache, with the source version of the helpers in every key."""

        def __init__(self, py_func, version: str):
            super().__init__(py_func)
            self._helpers_version = version

        def _index_key(self, sig, codegen):
            return (*super()._index_key(sig, codegen), self._helpers_version)


def kernel_jit(fn=None, *, depends=(), fastmath=False, inline="never"):
    """Compile ``fn`` lazily (GIL released, IEEE division), cached on disk where possible.

    Parameters
    ----------
    depends : tuple of modules
        Modules whose numba functions ``fn`` calls: the hash of their source is part of the
        cache key (see the module docstring).
    fastmath : bool or set of str
        LLVM fast-math flags for ``fn`` only (e.g. ``{"contract"}``: fused multiply-adds).
    inline : {"never", "always"}
        numba IR inlining into the callers (which then apply their own flags).

    Numba caches next to the source file or in the user's cache directory; where neither is
    writable it refuses ``cache=True`` at decoration time, and the kernel is then compiled per
    process. Without numba, ``fn`` is returned as it is.
    """
    if fn is None:
        return lambda f: kernel_jit(f, depends=depends, fastmath=fastmath, inline=inline)
    if not HAVE_NUMBA:  # pragma: no cover
        return fn
    flags = dict(nogil=True, error_model="numpy", fastmath=fastmath, inline=inline)
    try:
        disp = numba.njit(cache=True, **flags)(fn)
    except RuntimeError:  # pragma: no cover - no writable cache location
        return numba.njit(**flags)(fn)
    if depends:
        disp._cache = _VersionedCache(fn, source_version(*depends))
    return disp


@kernel_jit
def copy_with_chords(pos, b, n, y, dif, chords, limit):
    """``y[:n] = pos[b, :n]`` in float64, then :func:`steps_and_chords` of it (returned).

    The sum is infinite (the caller defers the path) when a squared chord exceeds ``limit``:
    ``np.finfo(pos.dtype).max`` where the torch reference squares in the input dtype (it then
    refits in float64 and reports results its dtype cannot hold), ``math.inf`` where it works
    in float64.
    """
    d = pos.shape[2]
    src = pos[b].reshape(pos.shape[1] * d)
    flat_y = y.reshape(y.shape[0] * d)
    for i in range(n * d):
        flat_y[i] = float(src[i])
    total = steps_and_chords(y, n, dif, chords)
    if total * total > limit:  # cheap screen: the largest chord is at most the sum
        for k in range(n - 1):
            if chords[k] * chords[k] > limit:
                return math.inf
    return total


@kernel_jit
def steps_and_chords(y, n, dif, chords):
    """The steps ``dif[k] = y[k + 1] - y[k]`` and the chord lengths ``chords[k] = |dif[k]|`` for
    ``k < n - 1``; returns their sum, which is not finite when a value is NaN or infinite (or
    the squares overflow).

    ``y`` (K, d) and ``dif`` (K, d) are C-contiguous: the steps run over the flattened rows and
    the squares a dimension at a time, so that LLVM vectorises them (for d = 3 in one pass over
    the rows); the sum is a vectorised reduction.
    """
    d = y.shape[1]
    if d == 3:
        for k in range(n - 1):
            dx, dy, dz = y[k + 1, 0] - y[k, 0], y[k + 1, 1] - y[k, 1], y[k + 1, 2] - y[k, 2]
            dif[k, 0], dif[k, 1], dif[k, 2] = dx, dy, dz
            chords[k] = math.sqrt(dx * dx + dy * dy + dz * dz)
        return _sum(chords, n - 1)
    flat_y = y.reshape(y.shape[0] * d)
    flat_dif = dif.reshape(dif.shape[0] * d)
    for i in range((n - 1) * d):
        flat_dif[i] = flat_y[i + d] - flat_y[i]
    for k in range(n - 1):
        chords[k] = 0.0
    for j in range(d):
        for k in range(n - 1):
            chords[k] += dif[k, j] * dif[k, j]
    for k in range(n - 1):
        chords[k] = math.sqrt(chords[k])
    return _sum(chords, n - 1)


@kernel_jit(fastmath={"reassoc"})
def _sum(a, n):
    """``sum(a[:n])``, summed in any order (vectorised)."""
    total = 0.0
    for k in range(n):
        total += a[k]
    return total


@kernel_jit
def near_degenerate(pos, b, n, total, eps, check_length, check_goal, margin):
    """Whether path ``b`` (``pos[b, :n]``, chord length ``total``) is, or is close to being, too
    short to measure (``check_length``) or closed in a dimension, start == goal
    (``check_goal``), by the torch code's tests with ``eps`` of the input dtype; ``margin``
    widens both thresholds, so that the kernel leaves every doubtful path to the torch code.
    """
    scale = 1e-30
    for j in range(pos.shape[2]):
        scale = max(scale, abs(float(pos[b, 0, j])), abs(float(pos[b, n - 1, j])))
    if check_length and total <= margin * 200.0 * eps * scale:
        return True
    if check_goal:
        limit = margin * 2e-6 * max(total, scale * eps)
        for j in range(pos.shape[2]):
            if abs(float(pos[b, n - 1, j]) - float(pos[b, 0, j])) <= limit:
                return True
    return False


@kernel_jit
def end_slopes(h, dif, c, first, last):
    """Three-point slopes at both ends of a curve of ``c`` knots (the torch code's formula).

    ``h`` (c - 1,) are the knot steps, ``dif`` (c - 1, d) the differences of the values;
    writes ``first`` and ``last`` (d,).
    """
    h0, h1 = h[0], h[1]
    ha, hb = h[c - 3], h[c - 2]
    for j in range(dif.shape[1]):
        first[j] = ((2 * h0 + h1) / (h0 * (h0 + h1))) * dif[0, j] - (h0 / (h1 * (h0 + h1))) * dif[
            1, j
        ]
        last[j] = ((2 * hb + ha) / (hb * (ha + hb))) * dif[c - 2, j] - (
            hb / (ha * (ha + hb))
        ) * dif[c - 3, j]


@kernel_jit
def c2_tangents(h, dif, c, first, last, m, cp):
    """Knot tangents ``m`` (c, d) of the C2 cubic spline with the end slopes ``first``/``last``.

    Rows ``r = 1 .. c-2`` of ``h_r m_{r-1} + 2 (h_{r-1} + h_r) m_r + h_{r-1} m_{r+1} = rhs_r``,
    solved by a Thomas sweep (``cp``: scratch of length c). Paths in three dimensions take
    :func:`_c2_tangents_3d` (the same arithmetic with the dimensions unrolled) or, from four
    rows on, :func:`_c2_tangents_3d_twisted` (the sweep from both ends at once).
    """
    d = dif.shape[1]
    if d == 3:
        if c - 2 >= 4:
            _c2_tangents_3d_twisted(h, dif, c, first, last, m, cp)
        else:
            _c2_tangents_3d(h, dif, c, first, last, m, cp)
        return
    for j in range(d):
        m[0, j] = first[j]
        m[c - 1, j] = last[j]
    for r in range(1, c - 1):
        hl, hr = h[r - 1], h[r]
        upper = hl if r < c - 2 else 0.0
        pivot = 2.0 * (hl + hr)
        if r > 1:
            pivot -= hr * cp[r - 1]
        inv = 1.0 / pivot
        cp[r] = upper * inv
        wl, wr = 3.0 * (hr / hl), 3.0 * (hl / hr)
        for j in range(d):
            rhs = wl * dif[r - 1, j] + wr * dif[r, j]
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


@kernel_jit
def _c2_tangents_3d(h, dif, c, first, last, m, cp):
    """:func:`c2_tangents` for d = 3, each row's three values kept in registers: the sweep is
    bound by the latency of its chain of pivots, and per-row loops over the dimensions (with
    their run-time checks) came on top of it (about 20 % of the sweep)."""
    m[0, 0], m[0, 1], m[0, 2] = first[0], first[1], first[2]
    m[c - 1, 0], m[c - 1, 1], m[c - 1, 2] = last[0], last[1], last[2]
    p0, p1, p2 = first[0], first[1], first[2]
    for r in range(1, c - 1):
        hl, hr = h[r - 1], h[r]
        upper = hl if r < c - 2 else 0.0
        pivot = 2.0 * (hl + hr)
        if r > 1:
            pivot -= hr * cp[r - 1]
        inv = 1.0 / pivot
        cp[r] = upper * inv
        wl, wr = 3.0 * (hr / hl), 3.0 * (hl / hr)
        r0 = wl * dif[r - 1, 0] + wr * dif[r, 0] - hr * p0
        r1 = wl * dif[r - 1, 1] + wr * dif[r, 1] - hr * p1
        r2 = wl * dif[r - 1, 2] + wr * dif[r, 2] - hr * p2
        if r == c - 2:
            r0 -= hl * last[0]
            r1 -= hl * last[1]
            r2 -= hl * last[2]
        p0, p1, p2 = r0 * inv, r1 * inv, r2 * inv
        m[r, 0], m[r, 1], m[r, 2] = p0, p1, p2
    for r in range(c - 3, 0, -1):
        f = cp[r]
        p0, p1, p2 = m[r, 0] - f * p0, m[r, 1] - f * p1, m[r, 2] - f * p2
        m[r, 0], m[r, 1], m[r, 2] = p0, p1, p2


@kernel_jit
def _c2_tangents_3d_twisted(h, dif, c, first, last, m, cp):
    """:func:`c2_tangents` for d = 3 and at least four rows, eliminated from both ends at once.

    The Thomas sweep is one chain of divisions (each pivot needs the previous one). Here the top
    half of the rows is eliminated downwards (``m_r + cp_r m_{r+1} = t_r``) while the bottom half
    is eliminated upwards (``m_s + cp_s m_{s-1} = b_s``), in the same loop, so that the two
    chains overlap; the two middle rows give a 2 x 2 system, and both substitutions run outwards
    from there. The system is diagonally dominant, so both directions are stable, and the
    middle system's determinant ``1 - cp_p cp_{p+1}`` is at least 3/4. About 40 % faster than
    the sweep from one end (``t_r``, ``b_s`` are kept in ``m``).
    """
    m[0, 0], m[0, 1], m[0, 2] = first[0], first[1], first[2]
    m[c - 1, 0], m[c - 1, 1], m[c - 1, 2] = last[0], last[1], last[2]
    rows = c - 2
    p = (rows + 1) // 2  # rows 1 .. p from the top, c - 2 .. p + 1 from the bottom
    tc, t0, t1, t2 = 0.0, first[0], first[1], first[2]
    bc, b0, b1, b2 = 0.0, last[0], last[1], last[2]
    for i in range(p):
        r = 1 + i  # row r: h_r m_{r-1} + 2 (h_{r-1} + h_r) m_r + h_{r-1} m_{r+1} = rhs_r
        hl, hr = h[r - 1], h[r]
        inv = 1.0 / (2.0 * (hl + hr) - hr * tc)
        wl, wr = 3.0 * (hr / hl), 3.0 * (hl / hr)
        t0 = (wl * dif[r - 1, 0] + wr * dif[r, 0] - hr * t0) * inv
        t1 = (wl * dif[r - 1, 1] + wr * dif[r, 1] - hr * t1) * inv
        t2 = (wl * dif[r - 1, 2] + wr * dif[r, 2] - hr * t2) * inv
        tc = hl * inv
        cp[r] = tc
        m[r, 0], m[r, 1], m[r, 2] = t0, t1, t2
        if i == rows - p:  # an odd count of rows: the top takes the extra one
            break
        q = c - 2 - i
        gl, gr = h[q - 1], h[q]
        inv = 1.0 / (2.0 * (gl + gr) - gl * bc)
        vl, vr = 3.0 * (gr / gl), 3.0 * (gl / gr)
        b0 = (vl * dif[q - 1, 0] + vr * dif[q, 0] - gl * b0) * inv
        b1 = (vl * dif[q - 1, 1] + vr * dif[q, 1] - gl * b1) * inv
        b2 = (vl * dif[q - 1, 2] + vr * dif[q, 2] - gl * b2) * inv
        bc = gr * inv
        cp[q] = bc
        m[q, 0], m[q, 1], m[q, 2] = b0, b1, b2
    den = 1.0 / (1.0 - tc * bc)  # m_p + tc m_{p+1} = t, m_{p+1} + bc m_p = b
    x0, x1, x2 = (t0 - tc * b0) * den, (t1 - tc * b1) * den, (t2 - tc * b2) * den
    y0, y1, y2 = b0 - bc * x0, b1 - bc * x1, b2 - bc * x2
    m[p, 0], m[p, 1], m[p, 2] = x0, x1, x2
    m[p + 1, 0], m[p + 1, 1], m[p + 1, 2] = y0, y1, y2
    for i in range(rows - p - 1):  # outwards from the middle, both ways at once
        r = p - 1 - i
        f = cp[r]
        x0, x1, x2 = m[r, 0] - f * x0, m[r, 1] - f * x1, m[r, 2] - f * x2
        m[r, 0], m[r, 1], m[r, 2] = x0, x1, x2
        q = p + 2 + i
        g = cp[q]
        y0, y1, y2 = m[q, 0] - g * y0, m[q, 1] - g * y1, m[q, 2] - g * y2
        m[q, 0], m[q, 1], m[q, 2] = y0, y1, y2
    if rows % 2:  # the top's extra row
        f = cp[1]
        m[1, 0], m[1, 1], m[1, 2] = m[1, 0] - f * x0, m[1, 1] - f * x1, m[1, 2] - f * x2


@kernel_jit
def bessel_tangents(h, dif, c, first, last, m):
    """Knot tangents ``m`` (c, d): the end slopes at the ends, Bessel (the slope of the parabola
    through the two neighbours) inside."""
    d = dif.shape[1]
    for j in range(d):
        m[0, j] = first[j]
        m[c - 1, j] = last[j]
    for r in range(1, c - 1):
        hl, hr = h[r - 1], h[r]
        wl, wr = hr / (hl * (hl + hr)), hl / (hr * (hl + hr))
        for j in range(d):
            m[r, j] = wl * dif[r - 1, j] + wr * dif[r, j]


#: Rows of the float64 scratch of :func:`hermite_grid` (:func:`grid_scratch`).
_GRID_ROWS = 15


@kernel_jit
def grid_scratch(n_grid):
    """The scratch arrays of :func:`hermite_grid` for ``n_grid`` points: ``seg`` (J,) int64 and
    ``coef`` (15, J) float64 (allocate once, reuse for every trajectory)."""
    return np.empty(n_grid, dtype=np.int64), np.empty((_GRID_ROWS, n_grid))


@kernel_jit
def hermite_eval(y, dif, h, knots, m, c, grid, origin, scale, w0, w1, w2, out, b, seg, coef):
    """:func:`hermite_grid` into ``out[b]`` (``out`` (B, d, J)); ``seg``, ``coef`` as there."""
    hermite_grid(y, dif, h, knots, m, c, grid, origin, scale, w0, w1, w2, out[b], seg, coef)


@kernel_jit(fastmath={"contract"})
def hermite_grid(y, dif, h, knots, m, c, grid, origin, scale, w0, w1, w2, out, seg, coef):
    """``w0 y + w1 S y' + w2 S^2 y''`` of the cubic Hermite interpolant at ``origin + S grid``.

    The interpolant runs through ``y`` (c, d) at ``knots`` (c,) with tangents ``m`` (c, d);
    ``dif`` (c - 1, d) and ``h`` (c - 1,) are the differences of the values and of the knots;
    ``S = scale``. Values, derivatives and second derivatives of a segment are linear in
    ``y_i``, ``y_{i+1} - y_i`` and the two tangents, so each grid point takes four scalar
    coefficients. Points beyond the ends evaluate the end segments at their end (as the torch
    code's clamp). Writes ``out[:, q]`` (``out`` (d, J)) for the ``J`` points of ``grid``
    (ascending); ``seg`` (J,) int64 and ``coef`` (15, J) are scratch (:func:`grid_scratch`).

    The segment of a point is the number of inner knots at or below it (``searchsorted(...,
    right=True) - 1`` clamped to the segments): each inner knot is counted at the first point at
    or above it, found from the uniform spacing and corrected by exact comparisons, and the
    counts are summed along the grid; no loop branches on the data, and the evaluation runs
    vectorised over the points. Paths in three dimensions take :func:`_hermite_grid_3d`.
    """
    d = y.shape[1]
    if d == 3:
        _hermite_grid_3d(y, dif, h, knots, m, c, grid, origin, scale, w0, w1, w2, out, coef)
        return
    n_grid = grid.shape[0]
    target = coef[3]
    for q in range(n_grid):
        target[q] = origin + scale * grid[q]
        seg[q] = 0
    span = target[n_grid - 1] - target[0]
    per = (n_grid - 1) / span if span > 0.0 else 0.0
    for k in range(1, c - 1):
        x = knots[k]
        if not x <= target[n_grid - 1]:
            continue  # beyond the last point (or NaN): counted by no point
        q = int(min(max((x - target[0]) * per, 0.0), n_grid - 1.0))
        while q > 0 and target[q - 1] >= x:
            q -= 1
        while target[q] < x:
            q += 1
        seg[q] += 1
    for q in range(1, n_grid):
        seg[q] += seg[q - 1]
    c_d, c_m0, c_m1 = coef[0], coef[1], coef[2]
    for q in range(n_grid):
        i = seg[q]
        hs = h[i]
        tau = min(max((target[q] - knots[i]) / hs, 0.0), 1.0)
        t2 = tau * tau
        t3 = t2 * tau
        h01, h10, h11 = -2 * t3 + 3 * t2, t3 - 2 * t2 + tau, t3 - t2
        dh01, dh10, dh11 = -6 * t2 + 6 * tau, 3 * t2 - 4 * tau + 1, 3 * t2 - 2 * tau
        d2h01, d2h10, d2h11 = -12 * tau + 6, 6 * tau - 4, 6 * tau - 2
        r = scale / hs
        c_d[q] = w0 * h01 + (w1 * dh01 + w2 * r * d2h01) * r
        c_m0[q] = w0 * h10 * hs + scale * (w1 * dh10 + w2 * r * d2h10)
        c_m1[q] = w0 * h11 * hs + scale * (w1 * dh11 + w2 * r * d2h11)
    for j in range(d):
        for q in range(n_grid):
            i = seg[q]
            out[j, q] = (
                w0 * y[i, j] + c_d[q] * dif[i, j] + c_m0[q] * m[i, j] + c_m1[q] * m[i + 1, j]
            )


@kernel_jit(fastmath={"contract"})
def _hermite_grid_3d(y, dif, h, knots, m, c, grid, origin, scale, w0, w1, w2, out, g):
    """:func:`hermite_grid` for d = 3 in two passes over the points: the first finds each
    point's segment by walking the knots (about one step a point) and copies what the point
    reads (its segment's knot and step, the values, steps and both tangents) into the rows of
    ``g`` (15, J); the second evaluates the same formulas, now from contiguous rows, so that
    LLVM vectorises it (the scalar evaluation was bound by its arithmetic; about 30 % faster).
    For d = 3 the walk beat the segment counts of the generic path (its gathers cost more than
    the walk's mispredicted branches). The segment index is unsigned: its loads skip numba's
    wraparound of negative indices."""
    n_grid = grid.shape[0]
    one = np.uint64(1)
    top = np.uint64(max(c - 2, 0))  # the last segment
    i = np.uint64(0)
    g_t, g_k, g_h = g[0], g[1], g[2]
    y0, y1, y2, d0, d1, d2 = g[3], g[4], g[5], g[6], g[7], g[8]
    a0, a1, a2, b0, b1, b2 = g[9], g[10], g[11], g[12], g[13], g[14]
    for q in range(n_grid):
        target = origin + scale * grid[q]
        while i + one <= top and knots[i + one] <= target:
            i += one
        g_t[q], g_k[q], g_h[q] = target, knots[i], h[i]
        y0[q], y1[q], y2[q] = y[i, 0], y[i, 1], y[i, 2]
        d0[q], d1[q], d2[q] = dif[i, 0], dif[i, 1], dif[i, 2]
        a0[q], a1[q], a2[q] = m[i, 0], m[i, 1], m[i, 2]
        b0[q], b1[q], b2[q] = m[i + one, 0], m[i + one, 1], m[i + one, 2]
    o0, o1, o2 = out[0], out[1], out[2]
    for q in range(n_grid):
        hs = g_h[q]
        tau = min(max((g_t[q] - g_k[q]) / hs, 0.0), 1.0)
        t2 = tau * tau
        t3 = t2 * tau
        h01, h10, h11 = -2 * t3 + 3 * t2, t3 - 2 * t2 + tau, t3 - t2
        dh01, dh10, dh11 = -6 * t2 + 6 * tau, 3 * t2 - 4 * tau + 1, 3 * t2 - 2 * tau
        d2h01, d2h10, d2h11 = -12 * tau + 6, 6 * tau - 4, 6 * tau - 2
        r = scale / hs
        c_d = w0 * h01 + (w1 * dh01 + w2 * r * d2h01) * r
        c_m0 = w0 * h10 * hs + scale * (w1 * dh10 + w2 * r * d2h10)
        c_m1 = w0 * h11 * hs + scale * (w1 * dh11 + w2 * r * d2h11)
        o0[q] = w0 * y0[q] + c_d * d0[q] + c_m0 * a0[q] + c_m1 * b0[q]
        o1[q] = w0 * y1[q] + c_d * d1[q] + c_m0 * a1[q] + c_m1 * b1[q]
        o2[q] = w0 * y2[q] + c_d * d2[q] + c_m0 * a2[q] + c_m1 * b2[q]


@kernel_jit(fastmath={"contract", "reassoc"})
def project_rows(vals, proj_t, acc):
    """``acc[j, n] = sum_q vals[j, q] proj_t[n, q]``: targets (d, J) onto a basis projection
    (its transpose ``proj_t``, (N, J), C-contiguous), summed in any order (vectorised) in the
    dtype of ``acc``."""
    for j in range(vals.shape[0]):
        for n in range(proj_t.shape[0]):
            acc[j, n] = 0
            s = acc[j, n]
            for q in range(vals.shape[1]):
                s += vals[j, q] * proj_t[n, q]
            acc[j, n] = s
