"""A torch 1-D convolutional classifier for fixed-length paths, as a scikit-learn estimator.

Meant for arc-length-resampled paths (:class:`~aldmp_torch.features.views.ArcLengthResampler`
in front of it makes it speed invariant), it takes a panel ``(n, L, d)`` or any trajectories
(ragged ones are resampled linearly in time to one length first, like MiniRocket).

The network (:func:`cnn1d_logits`, a pure function over the weights): per-channel
standardisation, ``n_layers`` blocks of a same-padded convolution (``kernel_size``, ``channels``
filters) and ReLU, global average and max pooling over the samples, and a linear layer to the
class logits. Trained with Adam on mini-batches, cross-entropy plus weight decay, seeded.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils import check_random_state
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted
from tqdm.auto import tqdm

from aldmp_torch.errors import ConfigError, DataError
from aldmp_torch.features.views import trajectory_list
from aldmp_torch.recognition.peers import to_fixed_length
from aldmp_torch.recognition.torch_classifiers import resolve_device, resolve_dtype, torch_threads

__all__ = ["TorchCNN1DClassifier", "cnn1d_logits"]


def cnn1d_logits(x: torch.Tensor, weights: Sequence[torch.Tensor]) -> torch.Tensor:
    """Class logits of the 1-D CNN.

    Parameters
    ----------
    x : Tensor, shape (n, L, d)
        Standardised paths.
    weights : sequence of Tensor
        ``[conv_w_0, conv_b_0, ..., conv_w_{k-1}, conv_b_{k-1}, lin_w, lin_b]`` with conv
        weights ``(channels, in, kernel)`` and the linear weight ``(n_classes, 2 * channels)``.

    Returns
    -------
    Tensor, shape (n, n_classes)
    """
    h = x.transpose(1, 2)  # (n, d, L)
    n_conv = (len(weights) - 2) // 2
    for i in range(n_conv):
        w, b = weights[2 * i], weights[2 * i + 1]
        h = F.relu(F.conv1d(h, w, b, padding=w.shape[-1] // 2))
    pooled = torch.cat([h.mean(dim=2), h.amax(dim=2)], dim=1)
    return F.linear(pooled, weights[-2], weights[-1])


def _check_int(value, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


class TorchCNN1DClassifier(ClassifierMixin, BaseEstimator):
    """1-D convolutional network on fixed-length paths (seeded, CPU or GPU).

    Parameters
    ----------
    channels : int, default=64
    n_layers : int, default=3
    kernel_size : int (odd), default=5
    epochs : int, default=150
    batch_size : int, default=32
    learning_rate : float, default=1e-3
    weight_decay : float, default=1e-4
    length : int or None, default=None
        Length ragged input is resampled to (default: the median training length).
    random_state : int or None, default=0
        Seeds the initial weights and the batch order: one seed gives one model on one device.
    device : {"cpu", "cuda", "auto"}, default="cpu"
    dtype : {"float32", "float64"}, default="float32"
    n_threads : int or None, default=1
    verbose : bool, default=False

    Attributes
    ----------
    classes_ : ndarray
    weights_ : list of ndarray
    mean_, scale_ : ndarray, shape (d,)
        Per-channel standardisation.
    length_ : int
    loss_curve_ : list of float
    fit_time_, predict_time_ : float
    """

    def __init__(
        self,
        channels: int = 64,
        n_layers: int = 3,
        kernel_size: int = 5,
        epochs: int = 150,
        batch_size: int = 32,
        learning_rate: float = 1e-3,
        weight_decay: float = 1e-4,
        length: int | None = None,
        random_state: int | None = 0,
        device: str = "cpu",
        dtype: str = "float32",
        n_threads: int | None = 1,
        verbose: bool = False,
    ):
        self.channels = channels
        self.n_layers = n_layers
        self.kernel_size = kernel_size
        self.epochs = epochs
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.weight_decay = weight_decay
        self.length = length
        self.random_state = random_state
        self.device = device
        self.dtype = dtype
        self.n_threads = n_threads
        self.verbose = verbose

    def _panel(self, X, fitting: bool = False) -> np.ndarray:
        if isinstance(X, np.ndarray) and X.ndim == 3:
            arr = np.asarray(X, dtype=np.float64)
            if fitting and self.length is None:
                self.length_ = arr.shape[1]
            if arr.shape[1] == self.length_:
                return arr
            return to_fixed_length(list(arr), self.length_)
        trajectories = trajectory_list(X)
        if fitting:
            median = int(round(float(np.median([len(x) for x in trajectories]))))
            self.length_ = int(self.length) if self.length is not None else max(2, median)
        return to_fixed_length(trajectories, self.length_)

    def fit(self, X, y) -> TorchCNN1DClassifier:
        """Train on paths ``X`` ((n, L, d) or trajectories) and labels ``y``."""
        start = time.perf_counter()
        channels = _check_int(self.channels, "channels")
        n_layers = _check_int(self.n_layers, "n_layers")
        kernel = _check_int(self.kernel_size, "kernel_size")
        if kernel % 2 == 0:
            raise ConfigError(f"kernel_size must be odd (same padding), got {kernel}")
        epochs = _check_int(self.epochs, "epochs")
        batch = _check_int(self.batch_size, "batch_size")
        if self.length is not None:
            _check_int(self.length, "length", 2)
        device, dtype = resolve_device(self.device), resolve_dtype(self.dtype)
        panel = self._panel(X, fitting=True)
        y = np.asarray(y)
        if y.ndim != 1 or y.shape[0] != panel.shape[0]:
            raise DataError(f"y must hold one label a path: {panel.shape[0]} paths, y {y.shape}")
        if not np.isfinite(panel).all():
            raise DataError("the paths contain NaN or Inf")
        check_classification_targets(y)
        self.classes_, y_index = np.unique(y, return_inverse=True)
        if self.classes_.shape[0] < 2:
            raise DataError("TorchCNN1DClassifier needs paths of at least 2 classes")
        n, _, d = panel.shape
        self.n_features_in_ = d
        self.mean_ = panel.mean(axis=(0, 1))
        scale = panel.std(axis=(0, 1))
        self.scale_ = np.where(scale > 1e-12, scale, 1.0)
        seed = int(check_random_state(self.random_state).randint(0, 2**31 - 1))
        gen = torch.Generator().manual_seed(seed)
        sizes = [d] + [channels] * n_layers
        init: list[torch.Tensor] = []
        for c_in, c_out in zip(sizes[:-1], sizes[1:], strict=True):
            bound = (6.0 / ((c_in + c_out) * kernel)) ** 0.5
            init.append((torch.rand(c_out, c_in, kernel, generator=gen) * 2 - 1) * bound)
            init.append(torch.zeros(c_out))
        n_classes = self.classes_.shape[0]
        bound = (6.0 / (2 * channels + n_classes)) ** 0.5
        init.append((torch.rand(n_classes, 2 * channels, generator=gen) * 2 - 1) * bound)
        init.append(torch.zeros(n_classes))
        with torch_threads(self.n_threads, device):
            weights = [w.to(device=device, dtype=dtype).requires_grad_() for w in init]
            x_all = torch.tensor((panel - self.mean_) / self.scale_, dtype=dtype, device=device)
            t_all = torch.as_tensor(y_index, dtype=torch.long, device=device)
            optimizer = torch.optim.AdamW(
                weights, lr=float(self.learning_rate), weight_decay=float(self.weight_decay)
            )
            self.loss_curve_ = []
            for _ in tqdm(range(epochs), desc="TorchCNN1DClassifier", disable=not self.verbose):
                order = torch.randperm(n, generator=gen).to(device)
                total = 0.0
                for lo in range(0, n, batch):
                    rows = order[lo : lo + batch]
                    optimizer.zero_grad()
                    loss = F.cross_entropy(cnn1d_logits(x_all[rows], weights), t_all[rows])
                    loss.backward()
                    optimizer.step()
                    total += float(loss.detach()) * rows.shape[0]
                self.loss_curve_.append(total / n)
        self.weights_ = [w.detach().cpu().double().numpy().copy() for w in weights]
        self.fit_time_ = time.perf_counter() - start
        return self

    def decision_function(self, X) -> np.ndarray:
        """Class logits, shape (n, n_classes)."""
        check_is_fitted(self, "weights_")
        start = time.perf_counter()
        panel = self._panel(X)
        if panel.shape[2] != self.n_features_in_:
            raise DataError(
                f"the model was fitted on {self.n_features_in_}-dimensional paths, got "
                f"{panel.shape[2]}"
            )
        device, dtype = resolve_device(self.device), resolve_dtype(self.dtype)
        with torch.no_grad(), torch_threads(self.n_threads, device):
            x = torch.tensor((panel - self.mean_) / self.scale_, dtype=dtype, device=device)
            w = [torch.tensor(a, dtype=dtype, device=device) for a in self.weights_]
            out = cnn1d_logits(x, w).cpu().double().numpy()
        self.predict_time_ = time.perf_counter() - start
        return out

    def predict_proba(self, X) -> np.ndarray:
        """Softmax of the logits, shape (n, n_classes)."""
        z = self.decision_function(X)
        z = z - z.max(axis=1, keepdims=True)
        p = np.exp(z)
        return p / p.sum(axis=1, keepdims=True)

    def predict(self, X) -> np.ndarray:
        """Predicted classes, shape (n,)."""
        return self.classes_[np.argmax(self.decision_function(X), axis=1)]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.two_d_array = False
        tags.input_tags.three_d_array = True
        return tags
