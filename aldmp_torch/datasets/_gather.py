"""Rows of a long-format column chunk into a padded batch, in one pass (numba kernel).

The streaming reader (:mod:`~aldmp_torch.datasets.streaming`) writes every coordinate column
into the padded ``(B, K, d)`` batch. Done column by column with numpy, every column is a strided
pass over the whole batch (each pass reads and writes every cache line of it); this kernel writes
up to three columns in one pass, pads each trajectory by repeating its last sample, and returns
what the checks need (whether every value written is finite; for a time column, whether it
rises within every trajectory), so that the checks need no further pass when the data are
good. The numpy code in ``streaming.py`` stays the reference and finds
the trajectories to report when a check fails.

:func:`run_starts` finds the runs of equal values of a column chunk (a batch's labels), in one
pass without the temporaries of numpy's ``flatnonzero(codes[1:] != codes[:-1])``, its reference
:func:`run_starts_reference`. Planning (the id column of every file) uses the reference: there it
took the same time (0.58-0.72 s for the 10^6 benchmark set either way, reading dominates), and a
process that only plans (the driver of a Ray run) then loads neither numba nor torch.
"""

from __future__ import annotations

import numpy as np

__all__ = ["put_rows", "run_starts", "run_starts_reference"]


def _put_rows_py(a, b, c, m, j, out, starts, lengths, row0, rising):  # pragma: no cover - jitted
    """Write rows ``row0 .. row0 + len(a)`` of the batch's table into ``out``.

    Parameters
    ----------
    a, b, c : 1-D arrays, one chunk of ``m`` (1-3) columns (the unused ones repeat ``a``)
        Row ``q`` of a chunk is table row ``row0 + q``; trajectory ``i`` is rows
        ``starts[i] .. starts[i] + lengths[i]`` of the table (rows grouped by trajectory).
    m, j : int
        The chunk's columns go to ``out[:, :, j .. j + m]``.
    out : (B, K, d) array, C-contiguous
        A trajectory's samples past ``lengths[i]`` repeat its last sample (written once its
        last row is). Three columns into ``d = 3`` and one into ``d = 1`` (the times) are
        written through the flat array (constant strides: vectorised stores).
    starts, lengths : int64 arrays, shape (B,)
    row0 : int
    rising : bool
        Also check that column ``a`` rises within each trajectory (time columns). A
        trajectory cut by a chunk border is checked across it: its first sample in this chunk
        is compared with its last one in ``out`` (chunks are written in order).

    Returns
    -------
    finite : bool
        Every value written is finite (``x - x == 0`` exactly for finite ``x``; the test is an
        AND of comparisons, which the compiler may reorder, unlike a floating-point sum).
    increasing : bool
        ``rising``: every step of column ``a`` within a trajectory increases (False for NaN).
    """
    n = a.shape[0]
    k_max = out.shape[1]
    d = out.shape[2]
    flat = out.reshape(out.size)  # out is C-contiguous (put_rows checks)
    finite = True
    increasing = True
    end = row0 + n
    i = np.searchsorted(starts, row0, side="right") - 1
    r = row0
    while r < end and i < starts.shape[0]:
        s = starts[i]
        length = lengths[i]
        k0 = r - s
        k1 = min(length, end - s)
        q0 = s - row0
        row = out[i]  # (K, d): 2-D indexing and 1-D slices of the chunk (15 % faster)
        xs = a[q0 + k0 : q0 + k1]
        count = k1 - k0
        if m == 3 and d == 3:
            # the whole row of samples: a constant stride of 3 (interleaved stores, which
            # the compiler vectorises; 2.4 -> 1.8 ms for 4096 x 200 float64 -> float32)
            ys = b[q0 + k0 : q0 + k1]
            zs = c[q0 + k0 : q0 + k1]
            base = (i * k_max + k0) * 3
            dst = flat[base : base + 3 * count]
            for k in range(count):
                x = xs[k]
                y = ys[k]
                z = zs[k]
                dst[3 * k] = x
                dst[3 * k + 1] = y
                dst[3 * k + 2] = z
                finite &= (x - x == 0.0) & (y - y == 0.0) & (z - z == 0.0)
        elif m == 1 and d == 1:
            # one column (the times): contiguous stores and the rising test as independent
            # comparisons of neighbours (vectorised: 2.6 -> 0.8 ms for 4096 x 200)
            base = i * k_max + k0
            dst = flat[base : base + count]
            for k in range(count):
                x = xs[k]
                dst[k] = x
                finite &= x - x == 0.0
            if rising:
                for k in range(1, count):
                    increasing &= xs[k] > xs[k - 1]  # False for NaN
                if count > 0 and k0 > 0:
                    increasing &= xs[0] > flat[base - 1]
        elif m == 3:
            ys = b[q0 + k0 : q0 + k1]
            zs = c[q0 + k0 : q0 + k1]
            for k in range(count):
                x = xs[k]
                y = ys[k]
                z = zs[k]
                row[k0 + k, j] = x
                row[k0 + k, j + 1] = y
                row[k0 + k, j + 2] = z
                finite &= (x - x == 0.0) & (y - y == 0.0) & (z - z == 0.0)
        elif m == 2:
            ys = b[q0 + k0 : q0 + k1]
            for k in range(count):
                x = xs[k]
                y = ys[k]
                row[k0 + k, j] = x
                row[k0 + k, j + 1] = y
                finite &= (x - x == 0.0) & (y - y == 0.0)
        else:
            for k in range(count):
                x = xs[k]
                row[k0 + k, j] = x
                finite &= x - x == 0.0
        if rising and count > 0 and d > 1:
            prev = row[k0 - 1, j] if k0 > 0 else xs[0]
            for k in range(1 if k0 == 0 else 0, count):
                x = xs[k]
                increasing &= x > prev  # False for NaN
                prev = x
        if k1 == length:  # the trajectory is complete: pad it
            for k in range(length, k_max):
                for t in range(m):
                    row[k, j + t] = row[length - 1, j + t]
        r = s + k1
        i += 1
    return finite, increasing


_kernel = None


def put_rows(columns, j, out, starts, lengths, row0, rising=False):
    """:func:`_put_rows_py` for 1-3 numpy columns (one chunk each); the kernel compiles (or
    loads from numba's cache) on first use, by the project's one way of compiling kernels
    (:func:`aldmp_torch.primitives.kernel_jit`: GIL released, disk cache where writable)."""
    global _kernel
    if not out.flags.c_contiguous:
        raise ValueError("put_rows writes into a C-contiguous (B, K, d) array")
    if _kernel is None:
        from aldmp_torch.primitives import kernel_jit

        _kernel = kernel_jit(_put_rows_py)
    m = len(columns)
    a = columns[0]
    b = columns[1] if m > 1 else a
    c = columns[2] if m > 2 else a
    finite, increasing = _kernel(a, b, c, m, j, out, starts, lengths, row0, rising)
    return bool(finite), bool(increasing)


def _run_starts_py(codes):  # pragma: no cover - jitted
    """First rows of the runs of equal values of a non-empty 1-D integer array: 0 and every
    ``r`` with ``codes[r] != codes[r - 1]`` (int64, rising). Two passes: a count (branch-free,
    vectorised), then the rows."""
    n = codes.shape[0]
    count = 1
    for r in range(1, n):
        count += codes[r] != codes[r - 1]
    out = np.empty(count, dtype=np.int64)
    out[0] = 0
    q = 1
    for r in range(1, n):
        if codes[r] != codes[r - 1]:
            out[q] = r
            q += 1
    return out


def run_starts_reference(codes: np.ndarray) -> np.ndarray:
    """First rows (int64, rising) of the runs of equal values of a 1-D array, by numpy: 0 and
    every ``r`` with ``codes[r] != codes[r - 1]``; an empty array has none. The reference of
    :func:`run_starts`; it imports no compiled code."""
    if codes.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    changes = np.flatnonzero(codes[1:] != codes[:-1]).astype(np.int64, copy=False) + 1
    return np.concatenate((np.zeros(1, dtype=np.int64), changes))


_runs_kernel = None


def run_starts(codes):
    """:func:`_run_starts_py` (compiled on first use as :func:`put_rows`); an empty array has
    no runs."""
    global _runs_kernel
    if codes.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    if _runs_kernel is None:
        from aldmp_torch.primitives import kernel_jit

        _runs_kernel = kernel_jit(_run_starts_py)
    return _runs_kernel(np.ascontiguousarray(codes))
