"""torch's intra-op thread count for a block (aldmp_torch/primitives/_threads.py)."""

from __future__ import annotations

import pytest
import torch

from aldmp_torch.errors import ConfigError
from aldmp_torch.primitives import intra_op_threads
from aldmp_torch.primitives._threads import kernel_threads, torch_on_one_thread


@pytest.fixture
def two_threads():
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)


def test_blocks_set_the_count_nest_and_restore_it(two_threads):
    with intra_op_threads(1):
        assert torch.get_num_threads() == 1
        with intra_op_threads(3):
            assert torch.get_num_threads() == 3
        assert torch.get_num_threads() == 1
        with intra_op_threads(None):
            assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == 2


def test_the_count_is_restored_when_the_block_raises(two_threads):
    with pytest.raises(KeyError):
        with intra_op_threads(1):
            raise KeyError("boom")
    assert torch.get_num_threads() == 2


def test_a_count_below_one_is_refused(two_threads):
    with pytest.raises(ConfigError, match="at least 1, got 0"):
        with intra_op_threads(0):
            pass
    assert torch.get_num_threads() == 2


def test_kernels_keep_the_count_torch_had_beside_a_one_thread_block(two_threads):
    with torch_on_one_thread():
        assert torch.get_num_threads() == 1
        assert kernel_threads() == 2
        with torch_on_one_thread():  # nests: the outer block's count still holds
            assert kernel_threads() == 2
    assert kernel_threads() == 2
    with intra_op_threads(1), torch_on_one_thread():
        assert kernel_threads() == 1  # a lasting count of 1 (aldmp-features' torch_threads)


def test_the_one_implementation_is_what_the_other_packages_use():
    from aldmp_torch import kinematics

    assert kinematics.intra_op_threads is intra_op_threads
