"""The fitted state of raw-trajectory recognizers as JSON + arrays: one writer/reader a component.

A recognizer on raw trajectories (:func:`~aldmp_torch.recognition.recommended_classifier`,
:func:`~aldmp_torch.recognition.arc_length_classifier`, the DTW 1-NN and MiniRocket peers) is a
tree of components: pipelines, an :class:`~aldmp_torch.features.views.ArcLengthResampler`, a
time-series classifier, an ensemble of views, and for views on AL-DMP weights a registered feature
transformer (its parameters, as in a feature model) and scikit-learn estimators (skops bytes,
trusted types only, as ``classifier.skops``). Each component type has one registered
:class:`Component`: a ``write`` that turns a fitted instance into a JSON node (parameters and
small fitted values) plus named arrays, and a ``read`` that builds the fitted instance back
from them. Nothing is pickled: the arrays go into one ``.npz`` file read with
``allow_pickle=False`` through :func:`~aldmp_torch.export.runtime.read_listed_file` (listed in
the manifest with its sha256, see :mod:`aldmp_torch.export.model_file`).

Adding a component type (e.g. a new kind of view) is one :func:`register_component` call with
its writer and reader, here or in the module that defines it::

    register_component("my_view", MyView, write=_write_my_view, read=_read_my_view)

A writer gets the fitted estimator and a :class:`Writer` (``w.array(name, a)`` stores an array,
``w.child(name, estimator)`` a sub-component); a reader gets the node and a :class:`Reader`
(``r.array(name)``, ``r.child(name)``). A component whose type has no writer is refused when
saving with a :class:`~aldmp_torch.errors.ConfigError` naming it.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from aldmp_torch.errors import ConfigError, ModelError

__all__ = [
    "TORCH_CLASSIFIERS",
    "TRUSTED_SKOPS_TYPES",
    "Component",
    "Reader",
    "Writer",
    "classes_from",
    "classes_record",
    "component_types",
    "decode_component",
    "encode_component",
    "load_arrays",
    "register_component",
    "save_arrays",
    "torch_classifier_from",
    "torch_classifier_state",
]


#: Types beyond skops' defaults that a stored scikit-learn estimator may contain (calibrated
#: SVMs); anything else in a skops payload is refused, so loading never builds other objects.
TRUSTED_SKOPS_TYPES: tuple[str, ...] = (
    "sklearn.calibration._CalibratedClassifier",
    "sklearn.calibration._SigmoidCalibration",
    "sklearn.calibration._TemperatureScaling",
    "sklearn.isotonic.IsotonicRegression",
    "sklearn.model_selection._split.StratifiedKFold",
)


@dataclass(frozen=True)
class Component:
    """How one component type is stored: its name in the file, its class (or, for a family of
    classes, ``match``), writer and reader."""

    kind: str
    cls: type
    write: Callable[[Any, Writer], dict[str, Any]]
    read: Callable[[Mapping[str, Any], Reader], Any]
    match: Callable[[Any], bool] | None = None


_BY_KIND: dict[str, Component] = {}
_builtins_registered = False


def register_component(
    kind: str,
    cls: type,
    *,
    write: Callable[[Any, Writer], dict[str, Any]],
    read: Callable[[Mapping[str, Any], Reader], Any],
    match: Callable[[Any], bool] | None = None,
) -> Component:
    """Register how instances of ``cls`` (exactly that class) are written and read.

    ``match`` (optional) makes the component cover every estimator it accepts instead (a family
    such as "any registered feature transformer"); exact classes are looked up first.

    Raises
    ------
    ConfigError
        When ``kind`` is taken by another class.
    """
    held = _BY_KIND.get(kind)
    if held is not None and held.cls is not cls:
        raise ConfigError(
            f"component kind {kind!r} is taken by {held.cls.__module__}.{held.cls.__qualname__}"
        )
    component = Component(kind, cls, write, read, match)
    _BY_KIND[kind] = component
    return component


def component_types() -> dict[str, type]:
    """Every registered component, ``{kind: class}``."""
    _register_builtins()
    return {k: c.cls for k, c in _BY_KIND.items()}


def _component_of(estimator: Any) -> Component | None:
    _register_builtins()
    for component in _BY_KIND.values():
        if component.match is None and type(estimator) is component.cls:
            return component
    for component in _BY_KIND.values():
        if component.match is not None and component.match(estimator):
            return component
    return None


def classes_record(classes: Any) -> dict[str, Any]:
    """JSON form of a ``classes_`` array: its values and dtype."""
    return {
        "values": [c.item() if isinstance(c, np.generic) else c for c in np.asarray(classes)],
        "dtype": np.asarray(classes).dtype.str,
    }


def classes_from(record: Mapping[str, Any]) -> np.ndarray:
    """The ``classes_`` array of a :func:`classes_record`."""
    return np.asarray(record["values"], dtype=np.dtype(record["dtype"]))


def _json(value: Any) -> Any:
    """Parameters as JSON values (numpy scalars -> Python, tuples -> lists)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple | list):
        return [_json(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _json(v) for k, v in value.items()}
    if value is None or isinstance(value, str | int | float | bool):
        return value
    raise ConfigError(
        f"the parameter value {value!r} ({type(value).__name__}) cannot be stored in a model file"
    )


class Writer:
    """Collects the arrays of a component tree under unique keys (``<path>.<name>``)."""

    def __init__(self, arrays: dict[str, np.ndarray] | None = None, path: str = "r"):
        self.arrays = {} if arrays is None else arrays
        self.path = path

    def array(self, name: str, value: Any) -> str:
        """Store ``value`` (numeric or string array) and return its key."""
        key = f"{self.path}.{name}"
        arr = np.asarray(value)
        if arr.dtype == object:
            raise ConfigError(f"{key}: object arrays cannot be stored in a model file")
        self.arrays[key] = arr
        return key

    def child(self, name: str, estimator: Any) -> dict[str, Any]:
        """The node of a sub-component ``estimator``."""
        return encode_component(estimator, Writer(self.arrays, f"{self.path}.{name}"))


class Reader:
    """Arrays of a component tree by key, for the readers."""

    def __init__(self, arrays: Mapping[str, np.ndarray], path: str = "r"):
        self.arrays = arrays
        self.path = path

    def array(self, name: str) -> np.ndarray:
        key = f"{self.path}.{name}"
        if key not in self.arrays:
            raise ModelError(f"the model's arrays lack {key!r}; the model file is damaged")
        return np.array(self.arrays[key])

    def child(self, name: str, node: Mapping[str, Any]) -> Any:
        return decode_component(node, Reader(self.arrays, f"{self.path}.{name}"))


def encode_component(estimator: Any, writer: Writer) -> dict[str, Any]:
    """The JSON node of a fitted component (arrays into ``writer``).

    Raises
    ------
    ConfigError
        When the component's type (or one inside it) has no registered writer.
    """
    component = _component_of(estimator)
    if component is None:
        known = ", ".join(sorted(c.cls.__name__ for c in _BY_KIND.values()))
        raise ConfigError(
            f"{type(estimator).__module__}.{type(estimator).__name__} cannot be saved in a "
            f"pickle-free model file: no writer is registered for it (registered: {known}; see "
            "aldmp_torch.export.components.register_component)"
        )
    node = component.write(estimator, writer)
    return {"type": component.kind, **node}


def decode_component(node: Mapping[str, Any], reader: Reader) -> Any:
    """The fitted component of a node.

    Raises
    ------
    ModelError
        Unknown component kind or parameters this version does not have.
    """
    _register_builtins()
    kind = node.get("type") if isinstance(node, Mapping) else None
    component = _BY_KIND.get(kind) if isinstance(kind, str) else None
    if component is None:
        raise ModelError(
            f"the model holds a component of kind {kind!r}, which this version of aldmp_torch "
            f"does not read (known: {sorted(_BY_KIND)}); install the version recorded in the "
            "model (tag aldmp.package_version)"
        )
    try:
        return component.read(node, reader)
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelError(
            f"the saved {component.cls.__name__} does not fit this version of aldmp_torch "
            f"({type(exc).__name__}: {exc})"
        ) from None


def save_arrays(arrays: Mapping[str, np.ndarray]) -> bytes:
    """The ``.npz`` bytes of named arrays (uncompressed, no pickle)."""
    buffer = io.BytesIO()
    np.savez(buffer, **dict(arrays))
    return buffer.getvalue()


def load_arrays(data: bytes) -> dict[str, np.ndarray]:
    """Arrays of :func:`save_arrays` bytes (``allow_pickle=False``)."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            return {k: np.array(npz[k]) for k in npz.files}
    except (OSError, ValueError) as exc:
        raise ModelError(f"cannot read the model's arrays ({exc})") from None


# --------------------------------------------------------------------------------------------
# helpers of the built-in writers and readers
# --------------------------------------------------------------------------------------------


def _params(estimator: Any, skip: tuple[str, ...] = ()) -> dict[str, Any]:
    return {k: _json(v) for k, v in estimator.get_params(deep=False).items() if k not in skip}


def _build(cls: type, params: Mapping[str, Any], **extra: Any) -> Any:
    import inspect

    known = set(inspect.signature(cls.__init__).parameters) - {"self"}
    unknown = sorted(set(params) - known)
    if unknown:
        raise ModelError(
            f"the saved {cls.__name__} parameters {unknown} do not exist in this version of "
            "aldmp_torch; install the version recorded in the model (tag aldmp.package_version)"
        )
    return cls(**dict(params), **extra)


def _cpu_if_no_cuda(params: dict[str, Any]) -> dict[str, Any]:
    if str(params.get("device", "cpu")).startswith(("cuda", "auto")):
        import torch

        if not torch.cuda.is_available():
            params["device"] = "cpu"
    return params


# ---------------------------------------------------------------- Pipeline


def _write_pipeline(est: Any, w: Writer) -> dict[str, Any]:
    return {
        "steps": [[str(name), w.child(str(i), step)] for i, (name, step) in enumerate(est.steps)]
    }


def _read_pipeline(node: Mapping[str, Any], r: Reader) -> Any:
    from sklearn.pipeline import Pipeline

    steps = [(str(name), r.child(str(i), sub)) for i, (name, sub) in enumerate(node["steps"])]
    return Pipeline(steps)


# ---------------------------------------------------------------- ArcLengthResampler


def _write_resampler(est: Any, w: Writer) -> dict[str, Any]:
    return {
        "params": _params(est),
        "n_dims": int(est.n_dims_),
        "joints": [int(j) for j in est.joints_],
        "n_dims_out": int(est.n_dims_out_),
    }


def _read_resampler(node: Mapping[str, Any], r: Reader) -> Any:
    from aldmp_torch.features.views import ArcLengthResampler

    params = dict(node["params"])
    if isinstance(params.get("joints"), list):
        params["joints"] = [int(j) for j in params["joints"]]
    est = _build(ArcLengthResampler, params)
    est.n_dims_ = int(node["n_dims"])
    est.joints_ = [int(j) for j in node["joints"]]
    est.n_dims_out_ = int(node["n_dims_out"])
    return est


# ---------------------------------------------------------------- MiniRocketClassifier


def _write_minirocket(est: Any, w: Writer) -> dict[str, Any]:
    for name, value in est.kernels_.arrays().items():
        w.array(f"kernels.{name}", value)
    w.array("scale", est.scale_)
    w.array("coef", est.coef_)
    w.array("intercept", est.intercept_)
    return {
        "params": _params(est),
        "classes": classes_record(est.classes_),
        "length": int(est.length_),
        "n_dims": int(est.n_dims_),
        "n_channels": int(est.kernels_.n_channels),
        "alpha": float(est.alpha_),
    }


def _read_minirocket(node: Mapping[str, Any], r: Reader) -> Any:
    from aldmp_torch.recognition.minirocket import MiniRocketKernels
    from aldmp_torch.recognition.peers import MiniRocketClassifier

    est = _build(MiniRocketClassifier, node["params"])
    names = (
        "n_channels_per_combination",
        "channel_indices",
        "dilations",
        "n_features_per_dilation",
        "biases",
    )
    try:
        est.kernels_ = MiniRocketKernels.from_arrays(
            {n: r.array(f"kernels.{n}") for n in names}, n_channels=int(node["n_channels"])
        )
    except ConfigError as exc:
        raise ModelError(str(exc)) from None
    est.scale_ = r.array("scale")
    est.coef_ = r.array("coef")
    est.intercept_ = r.array("intercept")
    if est.coef_.shape != (est.intercept_.shape[0], est.kernels_.n_features) or (
        est.scale_.shape != (est.kernels_.n_features,)
    ):
        raise ModelError("the saved MiniRocket head does not fit its kernels; the file is damaged")
    est.classes_ = classes_from(node["classes"])
    est.length_ = int(node["length"])
    est.n_dims_ = est.n_features_in_ = int(node["n_dims"])
    est.alpha_ = float(node["alpha"])
    est.skipped_ = []
    return est


# ---------------------------------------------------------------- DTW1NNClassifier


def _write_dtw(est: Any, w: Writer) -> dict[str, Any]:
    if est.backend_ != "aeon":
        raise ConfigError(
            "a DTW1NNClassifier fitted with backend='tslearn' cannot be saved (its state is a "
            "tslearn object); fit it with backend='aeon' (the default when aeon is installed)"
        )
    series = est.train_series_  # (d, T_i) each
    w.array("series", np.concatenate(series, axis=1) if series else np.zeros((0, 0)))
    w.array("lengths", np.asarray([s.shape[1] for s in series], dtype=np.int64))
    w.array("label_index", np.asarray(est.train_label_index_, dtype=np.int64))
    return {
        "params": _params(est),
        "classes": classes_record(est.classes_),
        "n_dims": int(est.n_dims_),
    }


def _read_dtw(node: Mapping[str, Any], r: Reader) -> Any:
    from aldmp_torch.recognition.peers import DTW1NNClassifier

    est = _build(DTW1NNClassifier, node["params"])
    series, lengths = r.array("series"), r.array("lengths")
    if series.ndim != 2 or lengths.ndim != 1 or int(lengths.sum()) != series.shape[1]:
        raise ModelError("the saved DTW training series do not fit their lengths")
    bounds = np.concatenate([[0], np.cumsum(lengths)])
    est.train_series_ = [
        np.ascontiguousarray(series[:, bounds[i] : bounds[i + 1]]) for i in range(len(lengths))
    ]
    est.train_label_index_ = r.array("label_index").astype(np.intp)
    est.classes_ = classes_from(node["classes"])
    if est.train_label_index_.shape != (len(lengths),) or (
        len(lengths) and int(est.train_label_index_.max()) >= est.classes_.shape[0]
    ):
        raise ModelError("the saved DTW labels do not fit the training series")
    est.backend_ = "aeon"
    est.model_ = None
    est.n_dims_ = est.n_features_in_ = int(node["n_dims"])
    est.skipped_ = []
    return est


# ---------------------------------------------------------------- TorchCNN1DClassifier


def _write_cnn(est: Any, w: Writer) -> dict[str, Any]:
    for i, weight in enumerate(est.weights_):
        w.array(f"weight_{i}", weight)
    w.array("mean", est.mean_)
    w.array("scale", est.scale_)
    return {
        "params": _params(est),
        "classes": classes_record(est.classes_),
        "n_weights": len(est.weights_),
        "length": int(est.length_),
        "n_features_in": int(est.n_features_in_),
    }


def _read_cnn(node: Mapping[str, Any], r: Reader) -> Any:
    from aldmp_torch.recognition.cnn import TorchCNN1DClassifier

    est = _build(TorchCNN1DClassifier, _cpu_if_no_cuda(dict(node["params"])))
    est.weights_ = [r.array(f"weight_{i}") for i in range(int(node["n_weights"]))]
    est.mean_, est.scale_ = r.array("mean"), r.array("scale")
    est.classes_ = classes_from(node["classes"])
    est.length_ = int(node["length"])
    est.n_features_in_ = int(node["n_features_in"])
    return est


# ---------------------------------------------------------------- ViewEnsembleClassifier


def _write_ensemble(est: Any, w: Writer) -> dict[str, Any]:
    names = list(est.selected_)
    every = [str(n) for n, _ in est.views]
    given = [1.0] * len(every) if est.weights is None else [float(v) for v in est.weights]
    weights = dict(zip(every, given, strict=True))  # the weight of every view, by name
    node: dict[str, Any] = {
        "params": _params(est, skip=("views", "weights")),
        "classes": classes_record(est.classes_),
        "selected": names,
        "weights": [float(weights[n]) for n in names],
        "uniform_weights": est.weights is None,
        "views": [w.child(f"view{i}", est.estimators_[n]) for i, n in enumerate(names)],
        "temperature": float(est.temperature_),
        "calibrated": bool(est.calibrated_),
        "oof_accuracy": {str(k): float(v) for k, v in est.oof_accuracy_.items()},
        "view_cost": {str(k): float(v) for k, v in est.view_cost_.items()},
        "stacker": None,
    }
    if est.meta_ is not None:
        w.array("stacker.coef", est.meta_.coef_)
        w.array("stacker.intercept", est.meta_.intercept_)
        w.array("stacker.classes", est.meta_.classes_)
        node["stacker"] = {"params": _params(est.meta_)}
    return node


def _read_ensemble(node: Mapping[str, Any], r: Reader) -> Any:
    from sklearn.base import clone
    from sklearn.linear_model import LogisticRegression

    from aldmp_torch.recognition.ensemble import ViewEnsembleClassifier

    names = [str(n) for n in node["selected"]]
    fitted = [r.child(f"view{i}", sub) for i, sub in enumerate(node["views"])]
    if len(fitted) != len(names) or not names:
        raise ModelError("the saved ensemble's views do not match its selected names")
    weights = None if node.get("uniform_weights") else [float(v) for v in node["weights"]]
    est = _build(
        ViewEnsembleClassifier,
        node["params"],
        views=[(n, clone(v)) for n, v in zip(names, fitted, strict=True)],
        weights=weights,
    )
    est.classes_ = classes_from(node["classes"])
    est.estimators_ = dict(zip(names, fitted, strict=True))
    est.selected_ = names
    est.temperature_ = float(node["temperature"])
    est.calibrated_ = bool(node["calibrated"])
    est.oof_accuracy_ = dict(node.get("oof_accuracy") or {})
    est.view_cost_ = dict(node.get("view_cost") or {})
    est.meta_ = None
    if node.get("stacker") is not None:
        meta = LogisticRegression(**dict(node["stacker"]["params"]))
        meta.coef_ = r.array("stacker.coef")
        meta.intercept_ = r.array("stacker.intercept")
        meta.classes_ = r.array("stacker.classes")
        meta.n_features_in_ = int(meta.coef_.shape[1])
        est.meta_ = meta
    est.n_features_in_ = getattr(fitted[0], "n_features_in_", None)
    return est


# ---------------------------------------------------------------- torch classifiers

#: The torch classifiers of aldmp_torch.recognition stored as arrays (in feature models too).
TORCH_CLASSIFIERS = ("TorchLogisticRegression", "TorchMLPClassifier")


def torch_classifier_state(clf: Any) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The JSON fields and named arrays of a fitted torch classifier (weights, biases,
    standardisation; hyperparameters in the JSON)."""
    arrays = {"mean": np.asarray(clf.mean_), "scale": np.asarray(clf.scale_)}
    for i, (w, b) in enumerate(zip(clf.coefs_, clf.intercepts_, strict=True)):
        arrays[f"coef_{i}"] = np.asarray(w, dtype=np.float64)
        arrays[f"intercept_{i}"] = np.asarray(b, dtype=np.float64)
    node = {
        "class": type(clf).__name__,
        "params": _params(clf),
        "n_layers": len(clf.coefs_),
        "n_features_in": int(clf.n_features_in_),
        "classes": classes_record(clf.classes_),
    }
    return node, arrays


def torch_classifier_from(node: Mapping[str, Any], array: Callable[[str], np.ndarray]) -> Any:
    """The fitted torch classifier of :func:`torch_classifier_state`'s fields; ``array(name)``
    gives each array. A model saved on CUDA loads on the CPU when CUDA is not available."""
    from aldmp_torch.recognition import classifiers as clf_module

    if node.get("class") not in TORCH_CLASSIFIERS:
        raise ModelError(f"unknown torch classifier {node.get('class')!r} in the model")
    params = _cpu_if_no_cuda(dict(node.get("params") or {}))
    if isinstance(params.get("hidden_layer_sizes"), list):
        params["hidden_layer_sizes"] = tuple(params["hidden_layer_sizes"])
    try:
        est = getattr(clf_module, node["class"])(**params)
    except TypeError as exc:
        raise ModelError(
            f"the saved {node['class']} parameters do not fit this version of aldmp_torch ({exc})"
        ) from None
    n = int(node["n_layers"])
    est.coefs_ = [array(f"coef_{i}") for i in range(n)]
    est.intercepts_ = [array(f"intercept_{i}") for i in range(n)]
    est.mean_, est.scale_ = array("mean"), array("scale")
    est.classes_ = classes_from(node["classes"])
    est.n_features_in_ = int(node["n_features_in"])
    if node["class"] == "TorchLogisticRegression":
        est.coef_ = est.coefs_[0].T.copy()
        est.intercept_ = est.intercepts_[0].copy()
    return est


def _write_torch(est: Any, w: Writer) -> dict[str, Any]:
    node, arrays = torch_classifier_state(est)
    for name, value in arrays.items():
        w.array(name, value)
    return node


def _read_torch(node: Mapping[str, Any], r: Reader) -> Any:
    return torch_classifier_from(node, r.array)


# ---------------------------------------------------------------- feature transformers


def _is_feature_type(est: Any) -> bool:
    from aldmp_torch.features.registry import feature_type_name

    return feature_type_name(est) is not None


def _write_features(est: Any, w: Writer) -> dict[str, Any]:
    from aldmp_torch.recognition.trajectory_classifier import feature_spec

    return {"spec": feature_spec(est), "n_dims": int(est.n_dims_)}


def _read_features(node: Mapping[str, Any], r: Reader) -> Any:
    from aldmp_torch.recognition.trajectory_classifier import build_features

    saved = str((node["spec"].get("params") or {}).get("device", "cpu"))
    device = None
    if saved.startswith("cuda"):
        import torch

        device = saved if torch.cuda.is_available() else "cpu"
    est = build_features(node["spec"], device=device)
    est.n_dims_ = int(node["n_dims"])
    return est


# ---------------------------------------------------------------- scikit-learn estimators


def _is_sklearn(est: Any) -> bool:
    return type(est).__module__.startswith("sklearn.") and hasattr(est, "get_params")


def _write_skops(est: Any, w: Writer) -> dict[str, Any]:
    import skops.io as sio

    data = sio.dumps(est)
    extra = sorted(set(sio.get_untrusted_types(data=data)) - set(TRUSTED_SKOPS_TYPES))
    if extra:
        raise ConfigError(
            f"the {type(est).__name__} contains types {extra} that a saved model may not hold"
        )
    w.array("skops", np.frombuffer(data, dtype=np.uint8))
    return {"class": f"{type(est).__module__}.{type(est).__name__}"}


def _read_skops(node: Mapping[str, Any], r: Reader) -> Any:
    import skops.io as sio

    data = r.array("skops").astype(np.uint8).tobytes()
    untrusted = sio.get_untrusted_types(data=data)
    refused = sorted(set(untrusted) - set(TRUSTED_SKOPS_TYPES))
    if refused:
        raise ModelError(
            f"the model's {node.get('class')} holds types {refused} that aldmp_torch does not "
            "load; the model was not saved by aldmp_torch or was tampered with"
        )
    return sio.loads(data, trusted=list(untrusted))


def _register_builtins() -> None:
    """Register the components of the package (once, on first use: they import recognition)."""
    global _builtins_registered
    if _builtins_registered:
        return
    _builtins_registered = True
    from sklearn.pipeline import Pipeline

    from aldmp_torch.features.views import ArcLengthResampler
    from aldmp_torch.recognition.cnn import TorchCNN1DClassifier
    from aldmp_torch.recognition.ensemble import ViewEnsembleClassifier
    from aldmp_torch.recognition.peers import DTW1NNClassifier, MiniRocketClassifier
    from aldmp_torch.recognition.torch_classifiers import (
        TorchLogisticRegression,
        TorchMLPClassifier,
    )

    register_component("pipeline", Pipeline, write=_write_pipeline, read=_read_pipeline)
    register_component(
        "arc_length_resampler", ArcLengthResampler, write=_write_resampler, read=_read_resampler
    )
    register_component(
        "minirocket", MiniRocketClassifier, write=_write_minirocket, read=_read_minirocket
    )
    register_component("dtw_1nn", DTW1NNClassifier, write=_write_dtw, read=_read_dtw)
    register_component("cnn_1d", TorchCNN1DClassifier, write=_write_cnn, read=_read_cnn)
    register_component(
        "view_ensemble", ViewEnsembleClassifier, write=_write_ensemble, read=_read_ensemble
    )
    for kind, cls in (("torch_logreg", TorchLogisticRegression), ("torch_mlp", TorchMLPClassifier)):
        register_component(kind, cls, write=_write_torch, read=_read_torch)
    # families: any registered feature transformer (parameters + n_dims_, as in a feature
    # model), any scikit-learn estimator (skops bytes, trusted types only)
    register_component(
        "feature_transformer",
        object,
        write=_write_features,
        read=_read_features,
        match=_is_feature_type,
    )
    register_component("sklearn", object, write=_write_skops, read=_read_skops, match=_is_sklearn)
