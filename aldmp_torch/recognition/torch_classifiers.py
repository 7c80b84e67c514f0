"""Torch classifiers for feature vectors, as scikit-learn estimators.

:class:`TorchLogisticRegression` and :class:`TorchMLPClassifier` follow scikit-learn's estimator
contract; the maths are pure functions over tensors (:func:`mlp_logits`,
:func:`penalized_cross_entropy`, :func:`glorot_init`) shared with the ONNX export. Device, dtype
and thread helpers (:func:`resolve_device`, :func:`resolve_dtype`, :func:`torch_threads`) serve
every torch model of the package.

Standardisation
---------------
The torch classifiers standardise inside (``standardize=True``, the default): the mean and scale
of the training features are learned in ``fit`` and applied in every prediction method. Pass
``standardize=False`` to put them behind your own scaler in a Pipeline instead.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np
import torch
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.exceptions import ConvergenceWarning
from sklearn.model_selection import train_test_split
from sklearn.utils import check_random_state
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data
from tqdm.auto import tqdm

from aldmp_torch.errors import ConfigError, DataError
from aldmp_torch.primitives import intra_op_threads

__all__ = [
    "TorchLogisticRegression",
    "TorchMLPClassifier",
    "glorot_init",
    "mlp_logits",
    "penalized_cross_entropy",
    "resolve_device",
    "resolve_dtype",
    "torch_threads",
]

_DTYPES: dict[str, torch.dtype] = {
    "float32": torch.float32,
    "float": torch.float32,
    "single": torch.float32,
    "float64": torch.float64,
    "double": torch.float64,
}

# device and dtype
# --------------------------------------------------------------------------------------------


def resolve_device(device: str | torch.device | None) -> torch.device:
    """Turn a ``device`` parameter into a :class:`torch.device`.

    Parameters
    ----------
    device : {"cpu", "cuda", "cuda:<i>", "auto"}, torch.device or None
        ``"auto"`` (or None) picks CUDA when it is available, else the CPU.

    Returns
    -------
    torch.device

    Raises
    ------
    ConfigError
        If the name is not a device torch knows, or CUDA is asked for but not available.
    """
    if device is None or (isinstance(device, str) and device.lower() == "auto"):
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise ConfigError(
            f"device must be 'cpu', 'cuda', 'cuda:<index>' or 'auto', got {device!r}"
        ) from exc
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(
            f"device={device!r} was asked for but CUDA is not available in this torch build or "
            "on this machine; use device='cpu' or device='auto'"
        )
    return dev


def resolve_dtype(dtype: str | torch.dtype | type | None) -> torch.dtype:
    """Turn a ``dtype`` parameter (``"float32"``, ``"float64"``, torch or numpy) into a torch dtype.

    Raises
    ------
    ConfigError
        For anything but single or double precision floats.
    """
    if dtype is None:
        return torch.float64
    if isinstance(dtype, torch.dtype):
        if dtype in (torch.float32, torch.float64):
            return dtype
    else:
        name = dtype if isinstance(dtype, str) else getattr(np.dtype(dtype), "name", str(dtype))
        name = name.lower().removeprefix("torch.")
        if name in _DTYPES:
            return _DTYPES[name]
    raise ConfigError(f"dtype must be 'float32' or 'float64', got {dtype!r}")


@contextlib.contextmanager
def torch_threads(n_threads: int | None, device: torch.device) -> Iterator[None]:
    """Run the block with ``n_threads`` CPU threads in torch (None or a GPU: unchanged).

    Tiny models are fastest on one thread: torch's intra-op thread pool costs more than it
    gains at these sizes and becomes very slow when the machine's cores are busy. The previous
    setting is restored afterwards (by :func:`aldmp_torch.primitives.intra_op_threads`; the
    count is meant for the calling Python thread's operations, see there).
    """
    with intra_op_threads(None if device.type != "cpu" else n_threads):
        yield


# --------------------------------------------------------------------------------------------
# the maths: pure functions over tensors
# --------------------------------------------------------------------------------------------


def mlp_logits(
    x: torch.Tensor,
    weights: Sequence[torch.Tensor],
    biases: Sequence[torch.Tensor],
    *,
    dropout: float = 0.0,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Class scores of a fully connected ReLU network (logistic regression without hidden layers).

    Parameters
    ----------
    x : Tensor, shape (n, n_features)
    weights : sequence of Tensor, shapes (n_in_l, n_out_l)
        One matrix a layer; the last one maps to the classes.
    biases : sequence of Tensor, shapes (n_out_l,)
    dropout : float
        Probability of zeroing a hidden unit (inverted dropout, training only); 0 disables it.
    generator : torch.Generator or None
        Source of the dropout masks (on the device of ``x``).

    Returns
    -------
    Tensor, shape (n, n_classes)
        Unnormalised log-probabilities.
    """
    h = x
    last = len(weights) - 1
    for layer, (w, b) in enumerate(zip(weights, biases, strict=True)):
        h = h @ w + b
        if layer < last:
            h = torch.relu(h)
            if dropout > 0.0:
                keep = torch.rand(h.shape, generator=generator, device=h.device, dtype=h.dtype)
                h = h * (keep >= dropout).to(h.dtype) / (1.0 - dropout)
    return h


def penalized_cross_entropy(
    logits: torch.Tensor, target: torch.Tensor, weights: Sequence[torch.Tensor], alpha: float
) -> torch.Tensor:
    """Mean cross-entropy plus the L2 penalty ``alpha / 2 * sum ||W_l||^2`` (biases unpenalised).

    Parameters
    ----------
    logits : Tensor, shape (n, n_classes)
    target : LongTensor, shape (n,)
        Class indices.
    weights : sequence of Tensor
        Weight matrices to penalise.
    alpha : float
        L2 strength (weight decay) on the mean loss.
    """
    loss = torch.nn.functional.cross_entropy(logits, target)
    if alpha > 0.0:
        loss = loss + 0.5 * alpha * sum((w * w).sum() for w in weights)
    return loss


def glorot_init(
    sizes: Sequence[int], generator: torch.Generator, dtype: torch.dtype
) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """Glorot-uniform weights and zero biases for layer sizes ``(n_in, h_1, ..., n_out)`` (CPU)."""
    weights, biases = [], []
    for n_in, n_out in zip(sizes[:-1], sizes[1:], strict=True):
        bound = math.sqrt(6.0 / (n_in + n_out))
        w = (torch.rand((n_in, n_out), generator=generator, dtype=dtype) * 2.0 - 1.0) * bound
        weights.append(w)
        biases.append(torch.zeros(n_out, dtype=dtype))
    return weights, biases


# --------------------------------------------------------------------------------------------
# estimators
# --------------------------------------------------------------------------------------------


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ConfigError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _nonnegative_float(value: Any, name: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        out = -1.0
    if not math.isfinite(out) or out < 0.0:
        raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}")
    return out


class _TorchClassifier(ClassifierMixin, BaseEstimator):
    """Shared fit / predict plumbing of the torch classifiers (subclasses provide ``_fit``).

    Learned state is kept as numpy arrays (``coefs_``, ``intercepts_``, ``mean_``, ``scale_``),
    so a fitted model pickles and loads on any machine; set ``device`` before predicting to run
    the forward pass elsewhere.
    """

    def fit(self, X, y):
        """Fit on features ``X`` (n, n_features) and labels ``y`` (n,) of any label type.

        Returns
        -------
        self
        """
        n_threads = self.n_threads
        if n_threads is not None:
            n_threads = _positive_int(n_threads, "n_threads")
        with torch_threads(n_threads, resolve_device(self.device)):
            return self._fit(X, y)

    def _validated_fit_input(self, X, y):
        X, y = validate_data(self, X, y, dtype=[np.float64, np.float32])
        check_classification_targets(y)
        self.classes_, y_index = np.unique(y, return_inverse=True)
        if self.classes_.shape[0] < 2:
            raise DataError(
                f"{type(self).__name__} needs samples of at least 2 classes to fit, but y holds "
                f"only one class ({self.classes_[0]!r}); check the split or the labels"
            )
        return X, y_index

    def _standardizer(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n_features = X.shape[1]
        if not self.standardize:
            return np.zeros(n_features), np.ones(n_features)
        mean = X.mean(axis=0, dtype=np.float64)
        scale = X.std(axis=0, dtype=np.float64)
        scale[~(scale > 1e-12 * max(1.0, float(np.abs(mean).max(initial=0.0))))] = 1.0
        return mean, scale

    def _seed(self) -> int:
        return int(check_random_state(self.random_state).randint(0, 2**31 - 1))

    def _tensor(self, X: np.ndarray, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
        # torch.tensor copies, so read-only (memory-mapped) input is fine.
        return torch.tensor(np.asarray(X, dtype=np.float64), dtype=dtype, device=device)

    def _forward(self, X) -> np.ndarray:
        check_is_fitted(self, "coefs_")
        X = validate_data(self, X, reset=False, dtype=[np.float64, np.float32])
        device = resolve_device(self.device)
        dtype = resolve_dtype(self.dtype)
        Xs = (np.asarray(X, dtype=np.float64) - self.mean_) / self.scale_
        with torch.no_grad(), torch_threads(self.n_threads, device):
            x = self._tensor(Xs, device, dtype)
            weights = [self._tensor(w, device, dtype) for w in self.coefs_]
            biases = [self._tensor(b, device, dtype) for b in self.intercepts_]
            logits = mlp_logits(x, weights, biases)
        return logits.cpu().numpy().astype(np.float64)

    def decision_function(self, X) -> np.ndarray:
        """Class scores (logits).

        Parameters
        ----------
        X : array-like, shape (n, n_features)

        Returns
        -------
        ndarray, shape (n, n_classes), or (n,) for two classes (score of ``classes_[1]``)
        """
        logits = self._forward(X)
        if logits.shape[1] == 2:
            return logits[:, 1] - logits[:, 0]
        return logits

    def predict_proba(self, X) -> np.ndarray:
        """Class probabilities (softmax of the logits), shape (n, n_classes), columns ``classes_``."""
        logits = self._forward(X)
        logits = logits - logits.max(axis=1, keepdims=True)
        p = np.exp(logits)
        return p / p.sum(axis=1, keepdims=True)

    def predict_log_proba(self, X) -> np.ndarray:
        """Log of :meth:`predict_proba`, shape (n, n_classes)."""
        logits = self._forward(X)
        m = logits.max(axis=1, keepdims=True)
        return logits - m - np.log(np.exp(logits - m).sum(axis=1, keepdims=True))

    def predict(self, X) -> np.ndarray:
        """Most probable class of each row, shape (n,), values from ``classes_``."""
        logits = self._forward(X)
        return self.classes_[np.argmax(logits, axis=1)]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.two_d_array = True
        tags.input_tags.sparse = False
        tags.input_tags.allow_nan = False
        tags.classifier_tags.multi_class = True
        tags.classifier_tags.multi_label = False
        tags.target_tags.required = True
        return tags


class TorchLogisticRegression(_TorchClassifier):
    """Multinomial logistic regression trained with torch, as a scikit-learn classifier.

    Minimises the mean cross-entropy of ``softmax(x W + b)`` plus ``alpha / 2 * ||W||^2`` over the
    training set (full batch), with L-BFGS (strong Wolfe line search) or Adam. The problem is
    convex and the weights start at zero, so the result does not depend on ``random_state``
    (accepted for a uniform interface).

    Parameters
    ----------
    alpha : float, default=1e-4
        L2 penalty (weight decay) on the weights, relative to the mean loss.
    solver : {"lbfgs", "adam"}, default="lbfgs"
    max_iter : int, default=200
        L-BFGS iterations or Adam steps.
    tol : float, default=1e-6
        L-BFGS: gradient tolerance; Adam: stop when the loss improved by less than ``tol``
        (relative) for ``n_iter_no_change`` steps.
    learning_rate : float, default=0.05
        Adam step size.
    n_iter_no_change : int, default=10
    standardize : bool, default=True
        Standardise features inside (mean and scale from the training data); with False, put the
        estimator behind a StandardScaler in a Pipeline if the features differ in scale.
    random_state : int, RandomState or None
    device : {"cpu", "cuda", "auto"}, default="cpu"
    dtype : {"float32", "float64"}, default="float64"
        Precision of the torch computation (float32 is faster on GPUs).
    n_threads : int or None, default=1
        CPU threads torch may use during fit and predict (None: torch's setting); see
        :func:`torch_threads`.
    verbose : bool, default=False
        Show a tqdm progress bar over the Adam steps.

    Attributes
    ----------
    classes_ : ndarray, shape (n_classes,)
    coef_ : ndarray, shape (n_classes, n_features)
        Weights in the space of the input features (standardisation folded in).
    intercept_ : ndarray, shape (n_classes,)
    coefs_, intercepts_ : list of one ndarray each
        The same as ``coef_.T`` and ``intercept_`` (the layout of :class:`TorchMLPClassifier`).
    mean_, scale_ : ndarray, shape (n_features,)
        Zeros and ones (standardisation is folded into ``coef_``).
    n_iter_ : int
    loss_ : float
        Final penalised training loss.
    n_features_in_ : int
    """

    def __init__(
        self,
        alpha: float = 1e-4,
        solver: str = "lbfgs",
        max_iter: int = 200,
        tol: float = 1e-6,
        learning_rate: float = 0.05,
        n_iter_no_change: int = 10,
        standardize: bool = True,
        random_state=None,
        device: str = "cpu",
        dtype: str = "float64",
        n_threads: int | None = 1,
        verbose: bool = False,
    ):
        self.alpha = alpha
        self.solver = solver
        self.max_iter = max_iter
        self.tol = tol
        self.learning_rate = learning_rate
        self.n_iter_no_change = n_iter_no_change
        self.standardize = standardize
        self.random_state = random_state
        self.device = device
        self.dtype = dtype
        self.n_threads = n_threads
        self.verbose = verbose

    def _fit(self, X, y) -> TorchLogisticRegression:
        alpha = _nonnegative_float(self.alpha, "alpha")
        max_iter = _positive_int(self.max_iter, "max_iter")
        tol = _nonnegative_float(self.tol, "tol")
        if self.solver not in ("lbfgs", "adam"):
            raise ConfigError(f"solver must be 'lbfgs' or 'adam', got {self.solver!r}")
        device, dtype = resolve_device(self.device), resolve_dtype(self.dtype)
        X, y_index = self._validated_fit_input(X, y)
        self._seed()  # consume the RandomState like other estimators do; init is deterministic
        mean, scale = self._standardizer(X)
        x = self._tensor((X - mean) / scale, device, dtype)
        target = torch.as_tensor(y_index, dtype=torch.long, device=device)
        n_classes = self.classes_.shape[0]
        w = torch.zeros((X.shape[1], n_classes), dtype=dtype, device=device, requires_grad=True)
        b = torch.zeros(n_classes, dtype=dtype, device=device, requires_grad=True)

        def loss_fn() -> torch.Tensor:
            return penalized_cross_entropy(mlp_logits(x, [w], [b]), target, [w], alpha)

        if self.solver == "lbfgs":
            n_iter, loss = _run_lbfgs(loss_fn, [w, b], max_iter, tol)
        else:
            lr = _nonnegative_float(self.learning_rate, "learning_rate")
            patience = _positive_int(self.n_iter_no_change, "n_iter_no_change")
            n_iter, loss = _run_adam_full_batch(
                loss_fn, [w, b], max_iter, tol, lr, patience, self.verbose
            )
        if n_iter >= max_iter:
            warnings.warn(
                f"TorchLogisticRegression ({self.solver}) reached max_iter={max_iter} before "
                "converging; increase max_iter or alpha",
                ConvergenceWarning,
                stacklevel=3,
            )
        w_std = w.detach().cpu().double().numpy()
        b_std = b.detach().cpu().double().numpy()
        # Fold the standardisation in: (x - m) / s @ W + b = x @ (W / s) + (b - (m / s) @ W).
        w_in = w_std / scale[:, None]
        b_in = b_std - (mean / scale) @ w_std
        self.coef_ = w_in.T.copy()
        self.intercept_ = b_in
        self.coefs_ = [w_in]
        self.intercepts_ = [b_in]
        self.mean_ = np.zeros(X.shape[1])
        self.scale_ = np.ones(X.shape[1])
        self.n_iter_ = max(1, int(n_iter))
        self.loss_ = float(loss)
        return self


class TorchMLPClassifier(_TorchClassifier):
    """Small multilayer perceptron (ReLU, optional dropout) trained with Adam, as a classifier.

    Minimises mean cross-entropy plus ``alpha / 2 * sum ||W_l||^2`` on mini-batches. Training
    stops after ``max_iter`` epochs, or earlier when the monitored loss (training loss, or the
    loss on a held-out validation part with ``early_stopping=True``; then the best weights are
    kept) has not improved by ``tol`` (relative) for ``n_iter_no_change`` epochs.

    Parameters
    ----------
    hidden_layer_sizes : int or tuple of int, default=(64,)
        Units of each hidden layer (one or two layers are typical).
    alpha : float, default=1e-4
        L2 penalty (weight decay) on the weights.
    dropout : float in [0, 1), default=0.0
        Dropout probability of hidden units during training.
    learning_rate : float, default=1e-3
        Adam step size.
    batch_size : int or "auto", default="auto"
        Mini-batch size; "auto" is ``min(200, n)``.
    max_iter : int, default=200
        Maximum number of epochs.
    tol : float, default=1e-4
    n_iter_no_change : int, default=10
    early_stopping : bool, default=False
        Hold out ``validation_fraction`` of the training data (stratified where every class has
        two samples or more) and stop on its loss.
    validation_fraction : float, default=0.1
    standardize : bool, default=True
        Standardise features inside (see the module docstring).
    random_state : int, RandomState or None
        Seeds the initial weights, the batch order, the dropout masks and the validation split:
        a given seed gives the same model on the same device.
    device : {"cpu", "cuda", "auto"}, default="cpu"
    dtype : {"float32", "float64"}, default="float64"
    n_threads : int or None, default=1
        CPU threads torch may use during fit and predict (None: torch's setting); see
        :func:`torch_threads`.
    verbose : bool, default=False
        Show a tqdm progress bar over the epochs.

    Attributes
    ----------
    classes_ : ndarray, shape (n_classes,)
    coefs_ : list of ndarray, shapes (n_in_l, n_out_l)
    intercepts_ : list of ndarray, shapes (n_out_l,)
    mean_, scale_ : ndarray, shape (n_features,)
        Standardisation learned in ``fit`` (zeros and ones with ``standardize=False``).
    n_iter_ : int
        Epochs run.
    loss_curve_ : list of float
        Training loss per epoch.
    validation_loss_curve_ : list of float
        Validation loss per epoch (empty without early stopping).
    best_loss_ : float
        Best monitored loss.
    n_features_in_ : int
    """

    def __init__(
        self,
        hidden_layer_sizes=(64,),
        alpha: float = 1e-4,
        dropout: float = 0.0,
        learning_rate: float = 1e-3,
        batch_size="auto",
        max_iter: int = 200,
        tol: float = 1e-4,
        n_iter_no_change: int = 10,
        early_stopping: bool = False,
        validation_fraction: float = 0.1,
        standardize: bool = True,
        random_state=None,
        device: str = "cpu",
        dtype: str = "float64",
        n_threads: int | None = 1,
        verbose: bool = False,
    ):
        self.hidden_layer_sizes = hidden_layer_sizes
        self.alpha = alpha
        self.dropout = dropout
        self.learning_rate = learning_rate
        self.batch_size = batch_size
        self.max_iter = max_iter
        self.tol = tol
        self.n_iter_no_change = n_iter_no_change
        self.early_stopping = early_stopping
        self.validation_fraction = validation_fraction
        self.standardize = standardize
        self.random_state = random_state
        self.device = device
        self.dtype = dtype
        self.n_threads = n_threads
        self.verbose = verbose

    def _hidden_sizes(self) -> list[int]:
        sizes = self.hidden_layer_sizes
        if isinstance(sizes, int | np.integer) and not isinstance(sizes, bool):
            sizes = [sizes]
        try:
            sizes = list(sizes)
        except TypeError:
            sizes = None
        if not sizes:
            raise ConfigError(
                "hidden_layer_sizes must be a positive integer or a non-empty sequence of them, "
                f"got {self.hidden_layer_sizes!r}"
            )
        return [_positive_int(s, "hidden_layer_sizes") for s in sizes]

    def _fit(self, X, y) -> TorchMLPClassifier:
        hidden = self._hidden_sizes()
        alpha = _nonnegative_float(self.alpha, "alpha")
        dropout = _nonnegative_float(self.dropout, "dropout")
        if dropout >= 1.0:
            raise ConfigError(f"dropout must be in [0, 1), got {self.dropout!r}")
        lr = _nonnegative_float(self.learning_rate, "learning_rate")
        max_iter = _positive_int(self.max_iter, "max_iter")
        tol = _nonnegative_float(self.tol, "tol")
        patience = _positive_int(self.n_iter_no_change, "n_iter_no_change")
        val_fraction = _nonnegative_float(self.validation_fraction, "validation_fraction")
        if self.early_stopping and not 0.0 < val_fraction < 1.0:
            raise ConfigError(
                f"validation_fraction must be in (0, 1), got {self.validation_fraction!r}"
            )
        device, dtype = resolve_device(self.device), resolve_dtype(self.dtype)
        X, y_index = self._validated_fit_input(X, y)
        n = X.shape[0]
        if self.batch_size == "auto":
            batch = min(200, n)
        else:
            batch = min(_positive_int(self.batch_size, "batch_size"), n)

        seed = self._seed()
        cpu_gen = torch.Generator().manual_seed(seed)
        dev_gen = torch.Generator(device=device).manual_seed(seed)

        train_rows, val_rows = np.arange(n), np.array([], dtype=np.intp)
        if self.early_stopping:
            train_rows, val_rows = _validation_split(y_index, val_fraction, seed)
        mean, scale = self._standardizer(X[train_rows])
        x_all = self._tensor((X - mean) / scale, device, dtype)
        t_all = torch.as_tensor(y_index, dtype=torch.long, device=device)
        x_tr, t_tr = x_all[train_rows], t_all[train_rows]
        x_va, t_va = x_all[val_rows], t_all[val_rows]
        n_tr = x_tr.shape[0]

        sizes = [X.shape[1], *hidden, self.classes_.shape[0]]
        w0, b0 = glorot_init(sizes, cpu_gen, dtype)
        weights = [w.to(device).requires_grad_() for w in w0]
        biases = [b.to(device).requires_grad_() for b in b0]
        optimizer = torch.optim.Adam([*weights, *biases], lr=lr)

        loss_curve: list[float] = []
        val_curve: list[float] = []
        best = math.inf
        best_state = [p.detach().clone() for p in (*weights, *biases)]
        stale = 0
        epoch = 0
        bar = tqdm(range(max_iter), desc="TorchMLPClassifier", disable=not self.verbose)
        for epoch in bar:  # noqa: B007 (epoch is used after the loop)
            order = torch.randperm(n_tr, generator=cpu_gen).to(device)
            total = 0.0
            for start in range(0, n_tr, batch):
                rows = order[start : start + batch]
                optimizer.zero_grad()
                logits = mlp_logits(x_tr[rows], weights, biases, dropout=dropout, generator=dev_gen)
                loss = penalized_cross_entropy(logits, t_tr[rows], weights, alpha)
                loss.backward()
                optimizer.step()
                total += float(loss.detach()) * rows.shape[0]
            loss_curve.append(total / n_tr)
            monitored = loss_curve[-1]
            if self.early_stopping:
                with torch.no_grad():
                    val_logits = mlp_logits(x_va, weights, biases)
                    monitored = float(
                        penalized_cross_entropy(val_logits, t_va, weights, alpha).detach()
                    )
                val_curve.append(monitored)
            if monitored < best - tol * max(1.0, abs(best) if math.isfinite(best) else 1.0):
                stale = 0
            else:
                stale += 1
            if monitored < best:
                best = monitored
                best_state = [p.detach().clone() for p in (*weights, *biases)]
            bar.set_postfix(loss=f"{monitored:.4g}")
            if stale >= patience:
                break
        bar.close()
        n_epochs = epoch + 1
        if n_epochs >= max_iter and stale < patience:
            warnings.warn(
                f"TorchMLPClassifier stopped at max_iter={max_iter} epochs before the loss "
                "settled; increase max_iter or learning_rate",
                ConvergenceWarning,
                stacklevel=3,
            )
        if not self.early_stopping:
            best_state = [p.detach() for p in (*weights, *biases)]
        n_layers = len(weights)
        self.coefs_ = [p.cpu().double().numpy().copy() for p in best_state[:n_layers]]
        self.intercepts_ = [p.cpu().double().numpy().copy() for p in best_state[n_layers:]]
        self.mean_, self.scale_ = mean, scale
        self.n_iter_ = n_epochs
        self.loss_curve_ = loss_curve
        self.validation_loss_curve_ = val_curve
        self.best_loss_ = float(best)
        return self


def _validation_split(y_index: np.ndarray, fraction: float, seed: int):
    """Rows for training and validation; stratified when every class can give one to each."""
    n = y_index.shape[0]
    n_val = max(1, int(round(fraction * n)))
    if n - n_val < 1:
        raise DataError(
            f"early_stopping needs at least 2 training samples, got {n}; "
            "turn early_stopping off for such small training sets"
        )
    counts = np.bincount(y_index)
    n_classes = int((counts > 0).sum())
    stratify = y_index if counts.min() >= 2 and n_classes <= n_val <= n - n_classes else None
    rows = np.arange(n)
    train_rows, val_rows = train_test_split(
        rows, test_size=n_val, random_state=seed, stratify=stratify
    )
    return np.sort(train_rows), np.sort(val_rows)


def _run_lbfgs(
    loss_fn: Callable[[], torch.Tensor], params: list[torch.Tensor], max_iter: int, tol: float
) -> tuple[int, float]:
    """Full-batch L-BFGS with strong Wolfe line search; returns (iterations, final loss)."""
    optimizer = torch.optim.LBFGS(
        params,
        lr=1.0,
        max_iter=max_iter,
        max_eval=max(25, 2 * max_iter),
        tolerance_grad=tol,
        tolerance_change=1e-12,
        history_size=20,
        line_search_fn="strong_wolfe",
    )

    def closure() -> torch.Tensor:
        optimizer.zero_grad()
        loss = loss_fn()
        loss.backward()
        return loss

    optimizer.step(closure)
    n_iter = int(optimizer.state[optimizer.param_groups[0]["params"][0]].get("n_iter", 0))
    with torch.no_grad():
        final = float(loss_fn())
    return n_iter, final


def _run_adam_full_batch(
    loss_fn: Callable[[], torch.Tensor],
    params: list[torch.Tensor],
    max_iter: int,
    tol: float,
    lr: float,
    patience: int,
    verbose: bool,
) -> tuple[int, float]:
    """Full-batch Adam until the loss stalls; returns (steps, final loss)."""
    optimizer = torch.optim.Adam(params, lr=lr)
    best = math.inf
    stale = 0
    step = 0
    loss_value = math.inf
    for step in tqdm(range(1, max_iter + 1), desc="TorchLogisticRegression", disable=not verbose):
        optimizer.zero_grad()
        loss = loss_fn()
        loss.backward()
        optimizer.step()
        loss_value = float(loss.detach())
        if loss_value < best - tol * max(1.0, abs(best) if math.isfinite(best) else 1.0):
            stale = 0
        else:
            stale += 1
        best = min(best, loss_value)
        if stale >= patience:
            return step, loss_value
    return step, loss_value


# --------------------------------------------------------------------------------------------
