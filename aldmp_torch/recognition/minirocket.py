"""MiniRocket's fitted kernels as plain arrays, and the project's own transform that applies them.

MiniRocket (Dempster, Schmidt and Webb, KDD 2021) turns a panel ``(n, channels, length)`` into
``84 * sum(n_features_per_dilation)`` features. Every feature is the proportion of positive
values (PPV) of one convolution minus one bias. The 84 kernels have 9 taps spaced ``dilation``
samples apart, weight ``-1`` on six taps and ``+2`` on the three taps of one of the 84 triples of
``range(9)`` (:data:`KERNEL_TRIPLES`); a kernel is applied to the sum of a few channels (one
random *combination* of channels per kernel and dilation), with zero padding at both ends, and
every second (kernel, dilation) pair counts only the samples that do not need the padding.

What fitting learns (:class:`MiniRocketKernels`) is five arrays: channels per combination, the
channel indices, the dilations, the features per dilation and the biases. They are drawn and
fitted by aeon's :class:`aeon.transformations.collection.convolution_based.MiniRocket` (its
public ``parameters``, :func:`fit_minirocket_kernels`); :func:`minirocket_transform` applies them
with this module's numba code, so a fitted model is data (five arrays) and is saved, logged and
reloaded without pickling or aeon's private functions. ``tests/test_minirocket.py`` checks the
transform against aeon's own on the same kernels.

Arithmetic is float32, as in aeon. The convolution sums may round differently from aeon's
(``fastmath``) order, which changes a feature only when a convolution value ties a bias to the
last bit. A bias is a quantile of one training case's convolution values, so this happens on
training cases, and on series with exactly repeated values (constant stretches, e.g. the unit
tangents of a path that runs straight): on the eight views of the recommended recognizer of the
MSR Action3D test subjects, 1 to 16 of the 273 x 1,932 features of a view differ from aeon's.
The transform computes every value with one fixed order of operations (see ``_transform_py``),
so its features do not depend on how its loops are arranged; the last rearrangement (padded
buffer, contiguous slices, about 2x faster) gave the same features to the bit on those views.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from aldmp_torch.errors import ConfigError, ShapeError
from aldmp_torch.primitives import kernel_jit

__all__ = [
    "KERNEL_TRIPLES",
    "MINIROCKET_MIN_LENGTH",
    "MiniRocketKernels",
    "fit_minirocket_kernels",
    "minirocket_transform",
]

#: The taps with weight +2 of the 84 MiniRocket kernels (lexicographic triples of range(9)).
KERNEL_TRIPLES = np.asarray(list(itertools.combinations(range(9), 3)), dtype=np.int32)

#: Shortest series MiniRocket takes (the kernel spans 9 samples).
MINIROCKET_MIN_LENGTH = 9

_FIELDS = (
    "n_channels_per_combination",
    "channel_indices",
    "dilations",
    "n_features_per_dilation",
    "biases",
)


@dataclass(frozen=True)
class MiniRocketKernels:
    """The fitted state of MiniRocket (int32 / float32 arrays).

    Attributes
    ----------
    n_channels_per_combination : ndarray of int32, shape (84 * n_dilations,)
        Channels summed by each (dilation, kernel) pair, in dilation-major order.
    channel_indices : ndarray of int32, shape (sum of n_channels_per_combination,)
        The channels of each pair, one after the other.
    dilations : ndarray of int32, shape (n_dilations,)
    n_features_per_dilation : ndarray of int32, shape (n_dilations,)
        Biases (features) of each kernel at each dilation.
    biases : ndarray of float32, shape (84 * sum(n_features_per_dilation),)
    n_channels : int
        Channels of the series the kernels were fitted on.
    """

    n_channels_per_combination: np.ndarray
    channel_indices: np.ndarray
    dilations: np.ndarray
    n_features_per_dilation: np.ndarray
    biases: np.ndarray
    n_channels: int

    @property
    def n_features(self) -> int:
        """Features of one series: ``84 * sum(n_features_per_dilation)``."""
        return int(KERNEL_TRIPLES.shape[0] * int(self.n_features_per_dilation.sum()))

    def arrays(self) -> dict[str, np.ndarray]:
        """The five arrays by name (for a model file)."""
        return {name: getattr(self, name) for name in _FIELDS}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], n_channels: int) -> MiniRocketKernels:
        """Kernels from :meth:`arrays` (checked for consistency; :class:`ConfigError` if not)."""
        missing = [name for name in _FIELDS if name not in arrays]
        if missing:
            raise ConfigError(f"MiniRocket kernels lack the arrays {missing}")
        ints = {n: np.ascontiguousarray(arrays[n], dtype=np.int32) for n in _FIELDS[:4]}
        biases = np.ascontiguousarray(arrays["biases"], dtype=np.float32)
        kernels = cls(**ints, biases=biases, n_channels=int(n_channels))
        kernels.check()
        return kernels

    def check(self) -> None:
        """Raise :class:`ConfigError` when the arrays do not fit together."""
        n_dil = self.dilations.shape[0]
        n_comb = KERNEL_TRIPLES.shape[0] * n_dil
        ok = (
            self.n_features_per_dilation.shape == (n_dil,)
            and self.n_channels_per_combination.shape == (n_comb,)
            and int(self.n_channels_per_combination.sum()) == self.channel_indices.shape[0]
            and self.biases.shape == (self.n_features,)
            and bool((self.dilations >= 1).all())
            and bool((self.n_channels_per_combination >= 1).all())
            and (
                self.channel_indices.size == 0
                or 0
                <= int(self.channel_indices.min())
                <= int(self.channel_indices.max())
                < self.n_channels
            )
        )
        if not ok:
            raise ConfigError(
                "MiniRocket kernels are inconsistent (array sizes or channel indices do not "
                "fit together); the model was damaged or not written by aldmp_torch"
            )


def fit_minirocket_kernels(
    panel: np.ndarray,
    n_kernels: int = 10000,
    max_dilations_per_kernel: int = 32,
    random_state: int | None = None,
) -> MiniRocketKernels:
    """Draw and fit MiniRocket's kernels on a panel with aeon (seeded).

    Parameters
    ----------
    panel : ndarray, shape (n, channels, length), length >= 9
    n_kernels, max_dilations_per_kernel, random_state
        Of aeon's ``MiniRocket``.

    Returns
    -------
    MiniRocketKernels
    """
    from aeon.transformations.collection.convolution_based import MiniRocket

    panel = np.asarray(panel)
    if panel.ndim != 3 or panel.shape[2] < MINIROCKET_MIN_LENGTH:
        raise ShapeError(
            f"MiniRocket needs a panel (n, channels, length >= {MINIROCKET_MIN_LENGTH}), got "
            f"shape {panel.shape}"
        )
    transformer = MiniRocket(
        n_kernels=n_kernels,
        max_dilations_per_kernel=max_dilations_per_kernel,
        random_state=random_state,
    ).fit(panel)
    arrays = dict(zip(_FIELDS, transformer.parameters, strict=True))
    return MiniRocketKernels.from_arrays(arrays, n_channels=int(panel.shape[1]))


def minirocket_transform(
    panel: np.ndarray, kernels: MiniRocketKernels, *, channels_last: bool = False
) -> np.ndarray:
    """MiniRocket features of a panel (the project's implementation, float32).

    Parameters
    ----------
    panel : ndarray, shape (n, channels, length), or (n, length, channels) with channels_last
        ``channels`` must be ``kernels.n_channels``; any length >= 9 (usually the fitted one).
        float32 is used as it is; any other dtype is rounded to float32 (a float64 array is
        rounded inside the compiled loop, the same values as ``panel.astype(np.float32)``).
    kernels : MiniRocketKernels
    channels_last : bool, default=False
        ``panel`` is ``(n, length, channels)``, the trajectories' own layout (no transposed
        copy is made).

    Returns
    -------
    ndarray of float32, shape (n, kernels.n_features)
        PPV features, ordered dilation, kernel, bias (as aeon orders them).
    """
    x = np.asarray(panel)
    if x.dtype not in (np.float32, np.float64):
        x = x.astype(np.float32)
    x = np.ascontiguousarray(x)
    shape = (x.shape[0], x.shape[2], x.shape[1]) if x.ndim == 3 and channels_last else x.shape
    if x.ndim != 3 or shape[1] != kernels.n_channels:
        raise ShapeError(
            f"MiniRocket kernels were fitted on {kernels.n_channels} channels, got a panel of "
            f"shape {shape} (n, channels, length)"
        )
    if shape[2] < MINIROCKET_MIN_LENGTH:
        raise ShapeError(
            f"MiniRocket needs series of at least {MINIROCKET_MIN_LENGTH} samples, got {shape[2]}"
        )
    if shape[2] <= 8 * int(kernels.dilations.max()):
        raise ShapeError(
            f"series of {shape[2]} samples are too short for the kernels' largest dilation "
            f"{int(kernels.dilations.max())} (fitted on longer series)"
        )
    out = np.empty((x.shape[0], kernels.n_features), dtype=np.float32)
    _transform(
        x,
        bool(channels_last),
        kernels.n_channels_per_combination,
        kernels.channel_indices,
        kernels.dilations,
        kernels.n_features_per_dilation,
        kernels.biases,
        KERNEL_TRIPLES,
        out,
    )
    return out


def _transform_py(
    x, channels_last, n_channels_per_comb, channel_indices, dilations, n_feat, biases, triples, out
):
    """Fill ``out`` (n, F) with the PPV features of ``x`` (n, C, T), or (n, T, C) with
    ``channels_last``; see the module docstring.

    For dilation ``d`` the tap ``m`` (0..8) sees ``x[t + (m - 4) d]`` (zero outside the series).
    A kernel with +2 taps ``(a, b, c)`` gives ``-sum_m tap_m + 3 (tap_a + tap_b + tap_c)`` on each
    of its channels; the values of its channels are summed.

    How it is computed (the arithmetic of every value is fixed, so that a feature never changes
    with the loop order: float32, ``base = -(tap_0 + ... + tap_8)`` summed in tap order, then
    ``base + 3 (tap_a + tap_b + tap_c)`` per channel, summed over the combination's channels in
    their order):

    - each series is copied once into a zero-padded float32 buffer (``4 * max(dilations)``
      zeros at both ends, channels first, rounded to float32 on the way), so that every tap is
      a contiguous slice and no loop tests the series' ends;
    - ``base`` is computed once per dilation and channel and shared by the 84 kernels;
    - each kernel's convolution is a few passes over contiguous slices (one per channel of its
      combination), and each PPV counts over a contiguous slice: loops numba vectorises.
    """
    n = x.shape[0]
    n_ch, length = (x.shape[2], x.shape[1]) if channels_last else (x.shape[1], x.shape[2])
    n_kernels = triples.shape[0]
    max_d = 1
    for j in range(dilations.shape[0]):
        max_d = max(max_d, dilations[j])
    margin = 4 * max_d
    xpad = np.zeros((n_ch, length + 2 * margin), dtype=np.float32)
    base = np.zeros((n_ch, length), dtype=np.float32)
    conv = np.zeros(length, dtype=np.float32)
    three = np.float32(3.0)
    for i in range(n):
        if channels_last:
            for t in range(length):
                for c in range(n_ch):
                    xpad[c, margin + t] = np.float32(x[i, t, c])
        else:
            for c in range(n_ch):
                dst = xpad[c, margin : margin + length]
                src = x[i, c]
                for t in range(length):
                    dst[t] = np.float32(src[t])
        feature = 0
        combination = 0
        channel_start = 0
        for j in range(dilations.shape[0]):
            d = dilations[j]
            pad = 4 * d
            first = margin - pad  # buffer index of tap 0 at t = 0
            for c in range(n_ch):
                row = xpad[c]
                r0 = row[first : first + length]
                r1 = row[first + d : first + d + length]
                r2 = row[first + 2 * d : first + 2 * d + length]
                r3 = row[first + 3 * d : first + 3 * d + length]
                r4 = row[first + 4 * d : first + 4 * d + length]
                r5 = row[first + 5 * d : first + 5 * d + length]
                r6 = row[first + 6 * d : first + 6 * d + length]
                r7 = row[first + 7 * d : first + 7 * d + length]
                r8 = row[first + 8 * d : first + 8 * d + length]
                b = base[c]
                for t in range(length):
                    total = np.float32(0.0)
                    total += r0[t]
                    total += r1[t]
                    total += r2[t]
                    total += r3[t]
                    total += r4[t]
                    total += r5[t]
                    total += r6[t]
                    total += r7[t]
                    total += r8[t]
                    b[t] = -total
            for k in range(n_kernels):
                oa = first + triples[k, 0] * d
                ob = first + triples[k, 1] * d
                oc = first + triples[k, 2] * d
                n_used = n_channels_per_comb[combination]
                for u in range(n_used):
                    c = channel_indices[channel_start + u]
                    row = xpad[c]
                    ra = row[oa : oa + length]
                    rb = row[ob : ob + length]
                    rc = row[oc : oc + length]
                    b = base[c]
                    if u == 0:  # 0 + v is v (a -0.0 compares as 0.0)
                        for t in range(length):
                            conv[t] = b[t] + three * (ra[t] + rb[t] + rc[t])
                    else:
                        for t in range(length):
                            conv[t] += b[t] + three * (ra[t] + rb[t] + rc[t])
                # every second (dilation, kernel) pair counts only the unpadded samples
                if (j + k) % 2 == 0:
                    lo, hi = 0, length
                else:
                    lo, hi = pad, length - pad
                counted = conv[lo:hi]
                m = hi - lo
                for f in range(n_feat[j]):
                    bias = biases[feature + f]
                    count = 0
                    for t in range(m):
                        if counted[t] > bias:
                            count += 1
                    out[i, feature + f] = np.float32(count / m)
                feature += n_feat[j]
                combination += 1
                channel_start += n_used


_transform = kernel_jit(_transform_py)
