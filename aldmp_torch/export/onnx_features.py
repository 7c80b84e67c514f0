"""The ONNX feature graph of a fitted transformer (:func:`export_features_onnx`).

The graph is :class:`~aldmp_torch.features.graph.FeatureGraph`, traced with the TorchScript-based
ONNX exporter (``searchsorted`` becomes a comparison count, booleans are counted and selected
through integers: ONNX and onnxruntime have no operator for them). Its manifest entry records
the status codes and the problem templates of :mod:`aldmp_torch.problems`.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from aldmp_torch.features.graph import FeatureGraph
from aldmp_torch.problems import status_table, template_table

__all__ = ["OPSET", "export_features_onnx"]

#: ONNX opset of the exported graphs.
OPSET = 17

_SYMBOLICS_REGISTERED = False


def _searchsorted_symbolic(g, sorted_seq, values, out_int32, right, side, sorter):
    """ONNX for ``torch.searchsorted`` on a sorted last axis: count of ``sorted <(=) value``."""
    from torch.onnx import symbolic_helper

    right_v = symbolic_helper._maybe_get_const(right, "b")
    side_v = symbolic_helper._maybe_get_const(side, "s")
    use_right = right_v is True or side_v == "right"
    seq = g.op("Unsqueeze", sorted_seq, g.op("Constant", value_t=torch.tensor([-2])))
    val = g.op("Unsqueeze", values, g.op("Constant", value_t=torch.tensor([-1])))
    hit = g.op("LessOrEqual", seq, val) if use_right else g.op("Less", seq, val)
    count = g.op("Cast", hit, to_i=7)  # int64
    return g.op("ReduceSum", count, g.op("Constant", value_t=torch.tensor([-1])), keepdims_i=0)


def _cumsum_symbolic(g, values, dim, dtype):
    """``torch.cumsum`` also on booleans (ONNX CumSum takes numbers only: count in int64)."""
    from torch.onnx import symbolic_opset11

    if values.type().scalarType() == "Bool":
        values = g.op("Cast", values, to_i=7)
    return symbolic_opset11.cumsum(g, values, dim, dtype)


def _where_symbolic(g, condition, self=None, other=None, _outputs=None):
    """``torch.where`` also between booleans (onnxruntime's Where has no bool kernel)."""
    from torch.onnx import symbolic_opset9

    boolean = self is not None and all(
        v.type().scalarType() == "Bool" for v in (self, other) if hasattr(v, "type")
    )
    if not boolean:
        return symbolic_opset9.where(g, condition, self, other, _outputs)
    if condition.type().scalarType() != "Bool":
        condition = g.op("Cast", condition, to_i=9)
    picked = g.op(
        "Where", condition, g.op("Cast", self, to_i=2), g.op("Cast", other, to_i=2)
    )  # uint8
    return g.op("Cast", picked, to_i=9)


def _register_symbolics() -> None:
    global _SYMBOLICS_REGISTERED
    if not _SYMBOLICS_REGISTERED:
        torch.onnx.register_custom_op_symbolic("aten::searchsorted", _searchsorted_symbolic, OPSET)
        torch.onnx.register_custom_op_symbolic("aten::cumsum", _cumsum_symbolic, OPSET)
        torch.onnx.register_custom_op_symbolic("aten::where", _where_symbolic, OPSET)
        _SYMBOLICS_REGISTERED = True


def _onnx_export(module: torch.nn.Module, args: tuple, path: Path, **kwargs: Any) -> None:
    """The TorchScript-based ONNX exporter (dynamic shapes without onnxscript), quietly."""
    _register_symbolics()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module,
            args,
            str(path),
            dynamo=False,
            opset_version=OPSET,
            do_constant_folding=True,
            **kwargs,
        )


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
