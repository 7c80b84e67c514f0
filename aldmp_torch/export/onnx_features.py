"""The ONNX feature graph of a fitted transformer (:func:`export_features_onnx`).

The graph is :class:`~aldmp_torch.features.graph.FeatureGraph`, exported from the code that runs
by the current torch exporter (``torch.onnx.export(..., dynamo=True)``: :func:`torch.export.export`
with dynamic batch and sample axes, translated by onnxscript). Three operators get their own
translation: ``searchsorted`` becomes a count of comparisons (ONNX has no such operator),
``where`` between booleans selects through ``uint8`` (onnxruntime's ``Where`` has no boolean
kernel), and ``scalar_tensor`` is a constant of its own dtype (the operator library's rounds
float64 scalars to float32). Its manifest entry records the status codes and the problem
templates of :mod:`aldmp_torch.problems`.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from aldmp_torch.features.graph import FeatureGraph
from aldmp_torch.problems import status_table, template_table

__all__ = ["OPSET", "export_features_onnx"]

#: ONNX opset of the exported graphs (that of the exporter's operator library).
OPSET = 18


def _searchsorted(sorted_sequence, self, out_int32=False, right=False, side=None, sorter=None):
    """ONNX for ``torch.searchsorted`` on a sorted last axis: count of ``sorted <(=) value``."""
    import onnx
    from onnxscript import opset18 as op

    seq = op.Unsqueeze(sorted_sequence, op.Constant(value_ints=[-2]))
    val = op.Unsqueeze(self, op.Constant(value_ints=[-1]))
    hit = op.LessOrEqual(seq, val) if (right or side == "right") else op.Less(seq, val)
    count = op.ReduceSum(
        op.Cast(hit, to=onnx.TensorProto.INT64), op.Constant(value_ints=[-1]), keepdims=0
    )
    return op.Cast(count, to=onnx.TensorProto.INT32) if out_int32 else count


def _where(condition, self, other):
    """``torch.where``, also between booleans (selected as ``uint8``)."""
    import onnx
    import onnx_ir as ir
    from onnxscript import opset18 as op

    if self.dtype == ir.DataType.BOOL and other.dtype == ir.DataType.BOOL:
        u8 = onnx.TensorProto.UINT8
        picked = op.Where(condition, op.Cast(self, to=u8), op.Cast(other, to=u8))
        return op.Cast(picked, to=onnx.TensorProto.BOOL)
    return op.Where(condition, self, other)


def _scalar_tensor(s, dtype=None, layout=None, device=None, pin_memory=None):
    """``torch.scalar_tensor`` as a constant of its own dtype (the operator library's builds a
    float32 constant and casts it, which rounds a float64 scalar to float32)."""
    import onnx_ir as ir
    from onnxscript import opset18 as op

    dtype = ir.DataType.FLOAT if dtype is None else ir.DataType(dtype)
    if isinstance(s, bool | int | float):
        return op.Constant(value=ir.tensor(s, dtype=dtype))
    return op.Cast(s, to=dtype)


@contextmanager
def _quiet_exporter() -> Iterator[None]:
    """Two messages of the exporter's internals that name nothing of the model: its note that
    torchvision's operators are not registered, and torch.export's own use of a deprecated
    pytree name (torch 2.13)."""
    registration = logging.getLogger("torch.onnx._internal.exporter._registration")
    level = registration.level
    registration.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings(
                "ignore",
                message=r"`isinstance\(treespec, LeafSpec\)` is deprecated",
                category=FutureWarning,
            )
            yield
    finally:
        registration.setLevel(level)


def _onnx_export(
    module: torch.nn.Module,
    args: tuple,
    path: Path,
    *,
    input_names: Sequence[str],
    output_names: Sequence[str],
    dynamic_axes: dict[str, dict[int, str]],
) -> None:
    """Export ``module`` with the torch exporter (``dynamo=True``) to ``path``.

    ``dynamic_axes`` names the dynamic axes of the inputs (``{input: {axis: name}}``). They are
    ``Dim.DYNAMIC``: the exporter derives their relations and ranges from the code (it assumes
    sizes of at least 2 where a size of 1 would broadcast differently; ONNX has no such guards,
    and the tests run batches of one trajectory and of 3 and 4 samples). The nodes' metadata
    (source file and line of every operation, paths of the exporting machine) is dropped, so an
    export depends on the model only.
    """
    from torch.export import Dim

    shapes = {
        name: {axis: Dim.DYNAMIC for axis in axes}
        for name, axes in dynamic_axes.items()
        if name in input_names
    }
    translations = {
        torch.ops.aten.searchsorted.Tensor: _searchsorted,
        torch.ops.aten.where.self: _where,
        torch.ops.aten.scalar_tensor.default: _scalar_tensor,
    }
    with _quiet_exporter():
        # torch.export first, with its own guards (torch.onnx.export would defer them to runtime
        # asserts, which leaves the sizes of the end-slope slices unsimplified and fails)
        exported = torch.export.export(
            module,
            args,
            dynamic_shapes={name: shapes.get(name) for name in input_names},
            strict=False,
        )
        program = torch.onnx.export(
            exported,
            args,
            dynamo=True,
            input_names=list(input_names),
            output_names=list(output_names),
            custom_translation_table=translations,
            opset_version=OPSET,
            optimize=False,  # onnxruntime optimises the graph itself when it loads it
            verbose=False,
        )
    for node in program.model.graph.all_nodes():
        node.metadata_props.clear()
    program.save(str(path))


def _example_batch(n_dims: int, dtype: torch.dtype) -> tuple[Tensor, Tensor, Tensor]:
    g = torch.Generator().manual_seed(0)
    pos = torch.cumsum(torch.rand(3, 12, n_dims, generator=g, dtype=torch.float64), dim=1)
    t = torch.cumsum(0.5 + torch.rand(3, 12, generator=g, dtype=torch.float64), dim=1)
    return pos.to(dtype), t.to(dtype), torch.tensor([12, 9, 7])


def export_features_onnx(transformer: Any, path: str | Path) -> dict[str, Any]:
    """Write the feature graph of a fitted transformer to ``path``; returns its manifest entry.

    Raises
    ------
    ConfigError
        For transformers without a graph, or a device other than the CPU in the parameters
        (the graph always runs where onnxruntime runs).
    """
    graph = FeatureGraph(transformer).eval()
    dtype = graph.dtype
    n_dims = int(transformer.n_dims_)
    args = _example_batch(n_dims, dtype)
    path = Path(path)
    _onnx_export(
        graph,
        args,
        path,
        input_names=["positions", "timestamps", "lengths"],
        output_names=["features", "status"],
        dynamic_axes={
            "positions": {0: "batch", 1: "samples"},
            "timestamps": {0: "batch", 1: "samples"},
            "lengths": {0: "batch"},
            "features": {0: "batch"},
            "status": {0: "batch"},
        },
    )
    params = {k: _json_value(v) for k, v in transformer.get_params(deep=False).items()}
    min_samples = int(graph.core.config.min_samples)
    return {
        "file": path.name,
        "class": type(transformer).__name__,
        "params": params,
        "names": [str(c) for c in transformer.get_feature_names_out()],
        "n_features": len(transformer.get_feature_names_out()),
        "dtype": str(transformer.dtype),
        "dt": float(transformer.dt),
        "min_samples": min_samples,
        "n_resample_points": int(graph.u.shape[0]),
        "status_codes": {str(k): v for k, v in status_table(min_samples=min_samples).items()},
        "problems": template_table(),
        "inputs": {
            "positions": f"(batch, samples, {n_dims}) {transformer.dtype}",
            "timestamps": f"(batch, samples) {transformer.dtype}",
            "lengths": "(batch,) int64: valid samples per row, the rest is padding",
        },
        "outputs": {"features": "(batch, n_features) float64", "status": "(batch,) int64"},
    }


def _json_value(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [_json_value(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
