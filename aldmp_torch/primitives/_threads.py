"""How many torch intra-op threads a loop of small tensor operations should use.

The step loops (Euler integration of Algorithm 1 and of DMPs) run thousands of operations on
(B, d) and (B, N) tensors. Below some tens of thousands of elements an operation gains nothing
from a second thread, and every parallel region still synchronises the thread pool: on a busy
machine, where the second core is taken, that wait made a 32-trajectory rollout 30-70 times
slower with 2 threads than with 1 (``scripts/bench_features.py`` reports the scaling).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

import torch

from ..errors import ConfigError

#: Trajectories per chunk on the numba kernels. They keep no temporaries of the size of the
#: input, so the chunk only sets the size of their output buffers (B, d, n_resample): at 8192
#: these stay under glibc's 32 MiB mmap threshold (also in float64) and are reused from the heap
#: chunk after chunk, instead of being mapped afresh and page-faulted in (at 65536 that cost
#: 40,000-80,000 page faults per 131,072 trajectories).
KERNEL_CHUNK_SIZE = 8192

#: Trajectories per chunk on the uniform AL-DMP kernel, which writes only the fit's results
#: (about 0.3 KiB a trajectory in float32, the weights already projected): a batch up to this
#: size is one parallel region, with no serial torch code between chunks and no concatenation
#: (which would copy every result into a fresh allocation once more).
UNIFORM_KERNEL_CHUNK_SIZE = 65536

#: Trajectories per chunk of the torch AL-DMP fit on CPUs (``backend="torch"``). Its temporaries
#: are some 20 tensors of the shape of the chunk, (B, d, K) and (B, K): at 2048 trajectories of
#: 200 x 3 float32 samples the largest is 4.9 MB, reused from the heap chunk after chunk and
#: close to the caches, where at 8192 they were mapped afresh (about 60,000 page faults per
#: 50,000 trajectories). The fit's serial part (the spline's Thomas sweep, ~1,400 small
#: operations per chunk) costs more at smaller chunks. 1 thread, process CPU time, 50,000
#: trajectories: 2048 took 0.77 of 8192's time and 4096 0.83.
TORCH_CPU_CHUNK_SIZE = 2048

#: The most trajectories in one block of :func:`run_in_threads` (a few ms of kernel work), so
#: that the threads finish a large chunk together.
MAX_BLOCK = 1024

#: Elements per operation below which one thread is used (torch's own grain size is 32768).
SMALL_OP_ELEMENTS = 65536


@contextmanager
def intra_op_threads(n: int | None) -> Iterator[None]:
    """Run the block with ``n`` torch intra-op threads (None: leave the setting alone); the
    count torch had is restored afterwards.

    The project's one way of setting torch's thread count for a block (the fits, the IK, the
    torch classifiers and ``aldmp-features`` use it). Under torch's OpenMP backend the count is
    partly per thread (seen with torch 2.13: a count set in one Python thread is not always
    the count another thread reads afterwards), so a block is meant for the operations of the
    thread that runs it; overlapping blocks in several threads may change the count that
    other threads start with.

    Parameters
    ----------
    n : int or None
        Threads, at least 1.
    """
    if n is not None and int(n) < 1:
        raise ConfigError(f"the thread count must be at least 1, got {n}")
    before = torch.get_num_threads()
    if n is None or int(n) == before:
        yield
        return
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(before)


_KERNEL_THREADS = threading.local()


def kernel_threads() -> int:
    """Threads for the numba kernels: ``torch.get_num_threads()``, or inside
    :func:`torch_on_one_thread` the count torch had when the block began."""
    n = getattr(_KERNEL_THREADS, "n", None)
    return torch.get_num_threads() if n is None else n


@contextmanager
def torch_on_one_thread(enabled: bool = True) -> Iterator[None]:
    """Run torch's operations in the block on one intra-op thread while the kernels in it keep
    the thread count torch had (:func:`kernel_threads`).

    A parallel torch operation wakes torch's OpenMP pool, whose workers then spin on the cores
    for milliseconds (about 4 ms of CPU per woken thread here), beside the kernel's own threads;
    on a busy machine the operation itself also waits for a core for its second thread (10-20 ms
    for a fill of 50,000 values at load 8). The few small operations around a kernel (checks,
    allocations) gain nothing from a second thread. Per Python thread; nests.
    """
    if not enabled:
        yield
        return
    outer = getattr(_KERNEL_THREADS, "n", None)
    _KERNEL_THREADS.n = kernel_threads()
    try:
        with intra_op_threads(1):
            yield
    finally:
        _KERNEL_THREADS.n = outer


def threads_for(elements: int, device: torch.device | str = "cpu") -> int | None:
    """Thread count for a loop whose operations touch about ``elements`` values each.

    One thread for small CPU operations, else None (the process setting).
    """
    if torch.device(device).type != "cpu" or elements >= SMALL_OP_ELEMENTS:
        return None
    return 1


def run_in_threads(
    work,
    n: int,
    threads: int | None = None,
    *,
    min_per_thread: int = 256,
    blocks_per_thread: int = 8,
) -> None:
    """Call ``work(lo, hi)`` on contiguous ranges covering ``range(n)``, on ``threads`` threads.

    The numba kernels release the GIL, so plain threads run them in parallel; the thread count
    (default :func:`kernel_threads`) follows torch's so that one setting governs every backend.
    The range is
    cut into about ``blocks_per_thread`` blocks per thread that the threads take in turn: when
    another process holds a core, the other threads take over its share instead of waiting for
    it (the results do not depend on the split: every trajectory is fitted on its own).
    """
    threads = kernel_threads() if threads is None else int(threads)
    threads = max(1, min(threads, n // min_per_thread))
    if threads == 1:
        work(0, n)
        return
    work(0, 0)  # compiles (or loads from the cache) once, before the threads share it
    from concurrent.futures import ThreadPoolExecutor

    n_blocks = max(threads * blocks_per_thread, -(-n // MAX_BLOCK))
    n_blocks = min(n_blocks, max(threads, n // min_per_thread))
    bounds = [n * i // n_blocks for i in range(n_blocks + 1)]
    with ThreadPoolExecutor(threads) as pool:
        futures = [
            pool.submit(work, lo, hi) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)
        ]
        for fut in futures:
            fut.result()
