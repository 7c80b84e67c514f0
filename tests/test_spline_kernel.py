"""The numba helpers shared by the fused kernels, and the versioning of the kernels' disk cache.

numba keys a cached function on its own bytecode and source file only; a kernel that calls a
helper of another module would keep the helper's old machine code after an edit of that module.
``kernel_jit(depends=...)`` folds the helpers' source into the key. The subprocess test shows
both: with plain ``cache=True`` a fresh process runs the stale helper, with ``depends`` it runs the
edited one (and a process after an unedited run loads the kernel from the cache).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from aldmp_torch.primitives import _spline_kernel, _time_kernel, _uniform_kernel
from aldmp_torch.primitives._spline_kernel import HAVE_NUMBA, source_version

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed")


@pytest.mark.parametrize(
    "kernel",
    [_uniform_kernel.uniform_targets, _time_kernel.time_targets, _time_kernel.dmp_targets],
    ids=lambda k: k.__name__,
)
def test_kernels_key_their_cache_on_the_helpers_source(kernel):
    version = source_version(_spline_kernel)
    assert len(version) == 64
    assert kernel._cache._helpers_version == version
    sig, codegen = "(float64,)", kernel.targetctx.codegen()
    key = kernel._cache._index_key(sig, codegen)
    assert key[-1] == version and key[:-1] == super(type(kernel._cache), kernel._cache)._index_key(
        sig, codegen
    )


def test_source_version_follows_the_source(tmp_path):
    import types

    path = tmp_path / "helper.py"
    path.write_text("x = 1\n")
    mod = types.SimpleNamespace(__file__=str(path))
    before = source_version(mod)
    assert source_version(mod) == before
    path.write_text("x = 2\n")
    assert source_version(mod) != before
    assert source_version() == ""


_RUNNER = """
import importlib.util, sys
spec = importlib.util.spec_from_file_location("spline_kernel", sys.argv[1])
sk = sys.modules["spline_kernel"] = importlib.util.module_from_spec(spec)
spec.loader.exec_module(sk)
sys.path.insert(0, sys.argv[2])
import helper, kernel
print(kernel.versioned(1.0), kernel.plain(1.0), kernel.versioned.stats.cache_hits.total())
"""

_KERNEL = """
import numba
import helper
from spline_kernel import kernel_jit


@kernel_jit(depends=(helper,))
def versioned(x):
    return helper.scaled(x)


@numba.njit(cache=True)
def plain(x):
    return helper.scaled(x)
"""


def test_an_edit_of_a_helper_reaches_the_cached_kernel(tmp_path):
    """A helper module, a kernel module with one versioned and one plain cached kernel; fresh
    processes before and after an edit of the helper (the kernel module stays as it is)."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "kernel.py").write_text(textwrap.dedent(_KERNEL))
    helper = pkg / "helper.py"

    def write_helper(factor: int) -> None:
        helper.write_text(
            f"import numba\n\n\n@numba.njit(cache=True)\ndef scaled(x):\n"
            f"    return {factor}.0 * x\n"
        )

    def run() -> list[str]:
        env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
        out = subprocess.run(
            [sys.executable, "-c", _RUNNER, _spline_kernel.__file__, str(pkg)],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )
        assert out.returncode == 0, out.stderr
        return out.stdout.split()

    write_helper(2)
    assert run() == ["2.0", "2.0", "0"]  # compiled
    assert run() == ["2.0", "2.0", "1"]  # loaded from the cache
    write_helper(3)
    versioned, plain, hits = run()
    assert versioned == "3.0" and hits == "0"  # the edit is seen: compiled afresh
    assert plain == "2.0"  # numba's own key misses it: the stale helper runs


def _spline_data(rng, c: int, d: int):
    h = rng.uniform(0.05, 2.0, c)
    knots = np.concatenate([[0.0], np.cumsum(h[: c - 1])])
    y = rng.normal(size=(c, d))
    dif = np.zeros((c, d))
    dif[: c - 1] = np.diff(y, axis=0)
    return h, knots, y, dif, rng.normal(size=d), rng.normal(size=d)


@pytest.mark.parametrize("c", [3, 4, 5, 6, 7, 8, 9, 10, 11, 57, 200])
def test_c2_tangents_solve_the_spline_system_in_every_dimension_count(c):
    """The sweep for d = 3 (from both ends at once from four rows on) and the generic sweep give
    the solution of the tridiagonal system of the C2 spline's tangents (dense solve)."""
    rng = np.random.default_rng(c)
    for d in (1, 2, 3, 4):
        h, _, _, dif, first, last = _spline_data(rng, c, d)
        m, cp = np.full((c, d), np.nan), np.empty(c)
        _spline_kernel.c2_tangents(h, dif, c, first, last, m, cp)
        a = np.zeros((c, c))
        rhs = np.zeros((c, d))
        a[0, 0] = a[c - 1, c - 1] = 1.0
        rhs[0], rhs[c - 1] = first, last
        for r in range(1, c - 1):
            hl, hr = h[r - 1], h[r]
            a[r, r - 1], a[r, r], a[r, r + 1] = hr, 2 * (hl + hr), hl
            rhs[r] = 3 * (hr / hl) * dif[r - 1] + 3 * (hl / hr) * dif[r]
        np.testing.assert_allclose(m, np.linalg.solve(a, rhs), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("c", [2, 3, 4, 9, 150])
def test_hermite_grid_for_three_dimensions_equals_the_generic_path(c):
    """The d = 3 evaluation (segments by walking the knots, then a vectorised pass) against the generic one
    (segments by counting, vectorised passes), run on the same data with a fourth, zero
    dimension; grid points beyond both ends included."""
    rng = np.random.default_rng(c)
    h, knots, y, dif, first, last = _spline_data(rng, c, 3)
    m = rng.normal(size=(c, 3))
    grid = np.linspace(-0.1, 1.1, 100)
    length = knots[c - 1]
    pad = lambda a: np.concatenate([a, np.zeros((a.shape[0], 1))], axis=1)  # noqa: E731
    out3, out4 = np.empty((3, 100)), np.empty((4, 100))
    seg, coef = _spline_kernel.grid_scratch(100)
    args = (grid, 0.1, length, 625.0, 25.0, 1.0)
    _spline_kernel.hermite_grid(y, dif, h, knots, m, c, *args, out3, seg, coef)
    _spline_kernel.hermite_grid(pad(y), pad(dif), h, knots, pad(m), c, *args, out4, seg, coef)
    np.testing.assert_allclose(out3, out4[:3], rtol=1e-13, atol=1e-13 * np.abs(out4).max())
    assert np.all(out4[3] == 0.0)
