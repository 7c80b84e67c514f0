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
