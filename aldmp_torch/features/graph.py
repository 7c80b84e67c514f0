"""The features of a fitted transformer as one traceable module (the ONNX feature graph).

:class:`FeatureGraph` is the transformer's traceable fit (:mod:`aldmp_torch.primitives.traceable`,
which the transformer names with its ``_graph_core()``) followed by the transformer's own
normalisation and column assembly (its ``_normalized`` and ``_assemble``, the methods its
``transform`` uses), so the exported graph and the eager features share the code after the fit.
A registered feature type becomes exportable by implementing ``_graph_core()``; there is no list
of exportable classes.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from ..errors import ConfigError
from ..primitives import gaussian_smooth

__all__ = ["FeatureGraph"]

_DTYPES = {"float32": torch.float32, "float64": torch.float64}


class FeatureGraph(torch.nn.Module):
    """The features of a fitted transformer as a traceable module.

    ``forward(positions (B, K, d), timestamps (B, K), lengths (B,))`` returns ``features (B, F)``
    in float64 (the transformer's columns, NaN rows where ``status != 0``) and ``status (B,)``
    (:class:`~aldmp_torch.problems.Problem` codes). Samples ``k >= lengths[b]`` are padding.

    Parameters
    ----------
    transformer : a registered feature transformer with ``_graph_core()``
        Its parameters are read once; the ridge projections become constants.

    Raises
    ------
    ConfigError
        For a transformer that has no traceable fit.
    """

    def __init__(self, transformer: Any):
        super().__init__()
        make_core = getattr(transformer, "_graph_core", None)
        if make_core is None:
            raise ConfigError(f"no feature graph for {type(transformer).__name__}")
        self.core = make_core()
        self.transformer = transformer
        self.params = transformer.get_params(deep=False)
        self.dtype = _DTYPES[self.params["dtype"]]
        self.smoothing = float(self.params.get("smoothing") or 0.0)
        # the resampled points (the runtime sizes its chunks by them)
        self.register_buffer("u", self.core.u.clone())

    def forward(self, positions: Tensor, timestamps: Tensor, lengths: Tensor):
        pos = positions.to(self.dtype)
        t = timestamps.to(self.dtype)
        n = lengths.to(torch.long)
        if self.smoothing > 0:
            pos = gaussian_smooth(pos, self.smoothing, n)
        weights, blocks, status = self.core(pos, t, n)
        weights = self.transformer._normalized(weights, blocks["start"], blocks["length"])
        feats = self.transformer._assemble(weights, blocks).to(torch.float64)
        nan = torch.full_like(feats, float("nan"))
        return torch.where((status == 0).unsqueeze(1), feats, nan), status
