"""Tests of aldmp_torch.recognition.minirocket: the project's transform against aeon's."""

from __future__ import annotations

import numpy as np
import pytest

from aldmp_torch.errors import ConfigError, ShapeError
from aldmp_torch.recognition.minirocket import (
    KERNEL_TRIPLES,
    MiniRocketKernels,
    fit_minirocket_kernels,
    minirocket_transform,
)
from aldmp_torch.recognition.peers import MiniRocketClassifier

pytest.importorskip("aeon")


def _panel(n: int, channels: int, length: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(size=(n, channels, length)), axis=2)


@pytest.mark.parametrize(("channels", "length"), [(1, 30), (3, 64), (63, 64)])
def test_transform_matches_aeon_on_the_same_kernels(channels, length):
    from aeon.transformations.collection.convolution_based import MiniRocket

    train, test = _panel(20, channels, length, 0), _panel(20, channels, length, 1)
    kernels = fit_minirocket_kernels(train, 2000, 32, random_state=0)
    reference = MiniRocket(n_kernels=2000, random_state=0).fit(train)
    for ours, theirs in zip(kernels.arrays().values(), reference.parameters, strict=True):
        np.testing.assert_array_equal(ours, theirs)
    assert KERNEL_TRIPLES.shape == (84, 3)
    # unseen series: identical features
    np.testing.assert_array_equal(
        minirocket_transform(test, kernels), np.asarray(reference.transform(test))
    )
    # training series: a bias is a quantile of one training series' convolution, so a value
    # may tie it to the last bit and round the other way: at most one PPV step, rarely
    diff = np.abs(minirocket_transform(train, kernels) - np.asarray(reference.transform(train)))
    assert (diff > 0).mean() < 1e-3
    assert diff.max() <= 1.0 / (length - 8 * int(kernels.dilations.max())) + 1e-6


def test_classifier_predicts_as_aeons_minirocket_classifier():
    from aeon.classification.convolution_based import MiniRocketClassifier as AeonMiniRocket

    rng = np.random.default_rng(0)
    y = np.repeat(np.arange(3), 12)
    base = _panel(36, 3, 40, 2)
    base[:, 0] += y[:, None] * np.linspace(0, 3, 40)  # classes differ in a drift
    test_y = np.repeat(np.arange(3), 5)
    test = _panel(15, 3, 40, 3)
    test[:, 0] += test_y[:, None] * np.linspace(0, 3, 40)
    ours = MiniRocketClassifier(n_kernels=840, length=40, random_state=0)
    ours.fit(list(base.transpose(0, 2, 1)), y)
    theirs = AeonMiniRocket(n_kernels=840, random_state=0).fit(base, y)
    np.testing.assert_array_equal(ours.predict(list(test.transpose(0, 2, 1))), theirs.predict(test))
    np.testing.assert_allclose(
        ours.decision_function(list(test.transpose(0, 2, 1))),
        theirs.pipeline_.decision_function(test),
        rtol=1e-4,
        atol=1e-4,
    )
    assert rng is not None


def test_kernels_are_checked():
    kernels = fit_minirocket_kernels(_panel(5, 2, 20, 0), 84, 32, random_state=0)
    arrays = kernels.arrays()
    again = MiniRocketKernels.from_arrays(arrays, n_channels=2)
    np.testing.assert_array_equal(again.biases, kernels.biases)
    with pytest.raises(ConfigError, match="inconsistent"):
        MiniRocketKernels.from_arrays({**arrays, "biases": arrays["biases"][:-1]}, n_channels=2)
    with pytest.raises(ConfigError, match="inconsistent"):
        MiniRocketKernels.from_arrays(arrays, n_channels=1)
    with pytest.raises(ConfigError, match="lack"):
        MiniRocketKernels.from_arrays({"biases": arrays["biases"]}, n_channels=2)
    with pytest.raises(ShapeError, match="channels"):
        minirocket_transform(_panel(2, 3, 20, 0), kernels)
    with pytest.raises(ShapeError, match="too short|at least"):
        minirocket_transform(_panel(2, 2, 8, 0), kernels)


def _reference_transform(x: np.ndarray, kernels: MiniRocketKernels) -> np.ndarray:
    """The transform's definition in float32 numpy, in the order of operations it documents."""
    x = x.astype(np.float32)
    n, n_ch, length = x.shape
    out = np.empty((n, kernels.n_features), dtype=np.float32)
    feature = combination = start = 0
    for j, d in enumerate(kernels.dilations.tolist()):
        padded = np.pad(x, ((0, 0), (0, 0), (4 * d, 4 * d)))
        taps = [padded[:, :, m * d : m * d + length] for m in range(9)]
        total = np.zeros_like(x)
        for tap in taps:
            total = total + tap
        base = -total
        for k, (a, b, c) in enumerate(KERNEL_TRIPLES.tolist()):
            used = kernels.n_channels_per_combination[combination]
            channels = kernels.channel_indices[start : start + used]
            conv = np.zeros((n, length), dtype=np.float32)
            for ch in channels:
                conv = conv + (
                    base[:, ch]
                    + np.float32(3.0) * (taps[a][:, ch] + taps[b][:, ch] + taps[c][:, ch])
                )
            pad = 4 * d
            counted = conv if (j + k) % 2 == 0 else conv[:, pad : length - pad]
            for f in range(kernels.n_features_per_dilation[j]):
                bias = kernels.biases[feature + f]
                out[:, feature + f] = (counted > bias).sum(axis=1) / counted.shape[1]
            feature += kernels.n_features_per_dilation[j]
            combination += 1
            start += used
    return out


@pytest.mark.parametrize("channels", [1, 5])
def test_transform_is_its_definition_to_the_bit_also_with_ties(channels):
    # runs of exactly repeated values (as the unit tangents of straight runs of a path):
    # convolution values tie biases, so another order of the sums changes hundreds of features
    # (aeon's fastmath order does here)
    rng = np.random.default_rng(3)
    panel = np.repeat(rng.normal(size=(12, channels, 8)), 6, axis=2)
    kernels = fit_minirocket_kernels(panel[:6], 840, 32, random_state=1)
    np.testing.assert_array_equal(
        minirocket_transform(panel, kernels), _reference_transform(panel, kernels)
    )
