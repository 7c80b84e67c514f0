r"""``aldmp-export``: a folder that classifies trajectories with numpy + onnxruntime only.

The export holds the feature extractor as an ONNX graph, the classifier as a second ONNX graph
(skl2onnx for the SVM pipelines, the torch ONNX exporter for the torch classifiers), a JSON
manifest (classes, feature parameters, input dimension / coordinate names / units, package
versions, sha256 of every file and of its own content) and the runtime
:mod:`aldmp_torch.export.runtime`, copied as ``aldmp_runtime.py``.

Feature graph
-------------
The library's fits (:func:`~aldmp_torch.primitives.fit_aldmp` and friends) branch on the data
and solve the cubic-spline tangents of eq. (23)'s interpolant by a Thomas sweep, a Python loop
over the samples; tracing that loop would bake one trajectory length into a graph with
thousands of nodes. The graph here computes the same mathematics with shapes-only control flow:

- every branch is taken for all trajectories and the results selected (``torch.where``), bad
  trajectories get a status code instead of an exception;
- the tridiagonal spline system
  :math:`h_k m_{k-1} + 2(h_{k-1}+h_k) m_k + h_{k-1} m_{k+1} = r_k` is solved by parallel prefix
  scans: the forward elimination's :math:`c'_k = u_k / (d_k - l_k c'_{k-1})` is a linear
  fractional map of :math:`c'_{k-1}`, so the prefix products of the 2x2 matrices
  :math:`[[0, u_k], [-l_k, d_k]]` give all :math:`c'_k` (normalised after every step); the
  :math:`d'_k` and the back substitution are affine recurrences, scanned as pairs
  ``(a, b)``. ``log2`` steps instead of ``K``, any length ``K`` (up to :data:`SCAN_STEPS`);
- ``searchsorted`` is exported as a comparison count (ONNX has no such operator), and the ridge
  projections of eqs. (21)-(22), which depend only on the parameters, are constants;
- the speed fit (eq. 28) and the adaptive method's per-trajectory least squares use a batched
  Gauss-Jordan elimination unrolled over the basis size (SPD normal matrices, no pivoting).

Everything else calls the library's own functions. The result matches the library's features
within float round-off (tested, and checked again on every export: the manifest's ``parity``).
"""

from __future__ import annotations

import json
import shutil
import sys
import time
import warnings
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from aldmp_torch.errors import ALDMPError, ConfigError, ModelError
from aldmp_torch.export.runtime import (
    FORMAT,
    FORMAT_VERSION,
    MANIFEST,
    manifest_digest,
    per_class_scores,
    postprocess_scores,
    sha256_file,
)
from aldmp_torch.primitives._batch import (
    _gather_last,
    chord_arc_length,
    hermite_resample,
)
from aldmp_torch.primitives._spline import bessel_tangents, end_slopes
from aldmp_torch.primitives.aldmp import (
    ALDMPConfig,
    _chord_lengths,
    _compact_time,
    _moving_segments,
    amplitude_of,
)
from aldmp_torch.primitives.basis import normalized_basis, ridge_projection
from aldmp_torch.primitives.bspline import bspline_basis
from aldmp_torch.primitives.smoothing import gaussian_smooth
from aldmp_torch.problems import Problem, status_table, template_table
from aldmp_torch.recognition.trajectory_classifier import TrajectoryClassifier

__all__ = [
    "SCAN_STEPS",
    "OPSET",
    "STATUS_CODES",
    "FeatureGraph",
    "spline_tangents_scan",
    "tridiagonal_solve",
    "spd_solve",
    "export_features_onnx",
    "export_classifier_onnx",
    "export_standalone",
    "main",
]

#: Doubling steps of the prefix scans: trajectories up to ``2**SCAN_STEPS`` samples.
SCAN_STEPS = 20
#: ONNX opset of the exported graphs.
OPSET = 17
#: Status codes of the feature graph and what they mean (0: features computed), from the one
#: problem table (:mod:`aldmp_torch.problems`) with the export's constants filled in.
STATUS_CODES: dict[int, str] = status_table(min_samples=ALDMPConfig.min_samples)
_MIN_SAMPLES = ALDMPConfig.min_samples


# --------------------------------------------------------------------------------------------
# traceable linear algebra
# --------------------------------------------------------------------------------------------


def _earlier(x: Tensor, shift: int, dim: int) -> Tensor:
    """``x`` at index ``i - shift`` along ``dim`` (index clamped at 0)."""
    n = x.shape[dim]
    idx = (torch.arange(n, device=x.device) - shift).clamp_min(0)
    view = [1] * x.dim()
    view[dim] = -1
    return x.gather(dim, idx.view(view).expand(x.shape))


def _mobius_prefix(m: Tensor) -> Tensor:
    """Inclusive prefix products ``P_i = M_i M_{i-1} ... M_0`` of 2x2 matrices (B, n, 2, 2).

    Each product is rescaled by its largest entry (the maps are projective, so only ratios
    matter), which keeps long products finite.
    """
    n = m.shape[1]
    ar = torch.arange(n, device=m.device).view(1, -1, 1, 1)
    p = m
    for j in range(SCAN_STEPS):
        s = 1 << j
        comb = p @ _earlier(p, s, 1)
        comb = comb / comb.abs().amax(dim=(-2, -1), keepdim=True).clamp_min(1e-300)
        p = torch.where(ar >= s, comb, p)
    return p


def _affine_prefix(a: Tensor, b: Tensor) -> Tensor:
    """``x_i = a_i x_{i-1} + b_i`` with ``x_{-1} = 0`` for all i: a (B, n), b (B, d, n)."""
    n = a.shape[1]
    ar = torch.arange(n, device=a.device)
    for j in range(SCAN_STEPS):
        s = 1 << j
        on = ar >= s
        b = torch.where(on.view(1, 1, -1), a.unsqueeze(1) * _earlier(b, s, 2) + b, b)
        a = torch.where(on.view(1, -1), a * _earlier(a, s, 1), a)
    return b


def tridiagonal_solve(lower: Tensor, diag: Tensor, upper: Tensor, rhs: Tensor) -> Tensor:
    """Solve ``lower_i m_{i-1} + diag_i m_i + upper_i m_{i+1} = rhs_i`` by prefix scans.

    The same eliminations as the Thomas algorithm (``lower_0`` and ``upper_{n-1}`` unused),
    evaluated in ``O(log n)`` batched steps instead of a loop over the rows.

    Parameters
    ----------
    lower, diag, upper : Tensor, shape (B, n)
    rhs : Tensor, shape (B, d, n)

    Returns
    -------
    Tensor, shape (B, d, n)
    """
    zero = torch.zeros_like(diag)
    lower = torch.cat([zero[:, :1], lower[:, 1:]], dim=1)
    mats = torch.stack(
        [torch.stack([zero, upper], dim=-1), torch.stack([-lower, diag], dim=-1)], dim=-2
    )
    p = _mobius_prefix(mats)
    c = p[..., 0, 1] / p[..., 1, 1]  # c'_i applied to c'_{-1} = 0
    c_prev = torch.cat([zero[:, :1], c[:, :-1]], dim=1)
    denom = diag - lower * c_prev
    d_prime = _affine_prefix(-lower / denom, rhs / denom.unsqueeze(1))
    back = _affine_prefix((-c).flip(1), d_prime.flip(2))  # m_i = d'_i - c'_i m_{i+1}
    return back.flip(2)


def spline_tangents_scan(diffs: Tensor, h: Tensor, lengths: Tensor) -> Tensor:
    """Knot derivatives of the C2 cubic spline, as :func:`~aldmp_torch.primitives._spline.
    spline_tangents`, without a loop over the samples.

    Parameters
    ----------
    diffs : Tensor, shape (B, d, K-1)
        Chord vectors; ``h`` (B, K-1) their parameter steps; ``lengths`` (B,), all >= 3.

    Returns
    -------
    Tensor, shape (B, d, K), K >= 3
    """
    b, d, km1 = diffs.shape
    k = km1 + 1
    first, last = end_slopes(diffs, h, lengths)
    slopes = diffs / h.unsqueeze(1)
    n_last = (lengths - 1).view(-1, 1)
    ks = torch.arange(1, k - 1, device=h.device).view(1, -1)
    inside = ks < n_last
    hl, hr = h[:, :-1], h[:, 1:]
    lower = torch.where(inside, hr, torch.zeros_like(hr))
    diag = torch.where(inside, 2 * (hl + hr), torch.ones_like(hr))
    upper = torch.where(inside, hl, torch.zeros_like(hl))
    rhs = 3 * (hr.unsqueeze(1) * slopes[:, :, :-1] + hl.unsqueeze(1) * slopes[:, :, 1:])
    rhs = torch.where(inside.unsqueeze(1), rhs, last.unsqueeze(2))
    couples_last = ks + 1 == n_last
    rhs = rhs - torch.where(
        couples_last.unsqueeze(1), upper.unsqueeze(1) * last.unsqueeze(2), torch.zeros_like(rhs)
    )
    upper = torch.where(couples_last, torch.zeros_like(upper), upper)
    rhs = rhs - torch.where(
        (ks == 1).unsqueeze(1), lower.unsqueeze(1) * first.unsqueeze(2), torch.zeros_like(rhs)
    )
    inner = tridiagonal_solve(lower, diag, upper, rhs)
    m = torch.cat([first.unsqueeze(2), inner, last.unsqueeze(2)], dim=2)
    idx = (lengths - 1).view(-1, 1, 1).expand(-1, d, 1)
    spline = m.scatter(2, idx, last.unsqueeze(2))
    # The library falls back to Bessel tangents when the padded batch has K <= 3 samples.
    k_t = torch.ones_like(h[0]).sum() + 1
    return torch.where(k_t <= 3, bessel_tangents(diffs, h, lengths), spline)


def spd_solve(gram: Tensor, rhs: Tensor) -> Tensor:
    """Batched Gauss-Jordan solve of symmetric positive definite systems (no pivoting).

    Parameters
    ----------
    gram : Tensor, shape (B, N, N)
    rhs : Tensor, shape (B, N, R)

    Returns
    -------
    Tensor, shape (B, N, R)
    """
    n = int(gram.shape[-1])
    aug = torch.cat([gram, rhs], dim=-1)
    rows = torch.arange(n, device=gram.device).view(1, -1, 1)
    for i in range(n):
        pivot = aug[:, i : i + 1, :] / aug[:, i : i + 1, i : i + 1]
        aug = torch.where(rows == i, pivot, aug - aug[:, :, i : i + 1] * pivot)
    return aug[:, :, n:]


def ridge_solve(design: Tensor, targets: Tensor, row_mask: Tensor, regularization: float) -> Tensor:
    """:func:`~aldmp_torch.primitives._batch.masked_ridge_solve` with :func:`spd_solve`."""
    a = design.to(torch.float64) * row_mask.unsqueeze(-1)
    f = targets.to(torch.float64) * row_mask.unsqueeze(-1)
    gram = a.transpose(1, 2) @ a
    n = gram.shape[-1]
    eye = torch.eye(n, dtype=gram.dtype, device=gram.device)
    trace = (gram * eye).sum(dim=(1, 2))  # torch.diagonal exports to an ill-typed If
    lam = (regularization * trace / n).clamp_min(1e-12)
    gram = gram + lam.view(-1, 1, 1) * eye
    sol = spd_solve(gram, a.transpose(1, 2) @ f)
    return sol.transpose(1, 2).to(design.dtype)


# --------------------------------------------------------------------------------------------
# the feature graph
# --------------------------------------------------------------------------------------------


class FeatureGraph(torch.nn.Module):
    """The features of a fitted transformer as a traceable module.

    ``forward(positions (B, K, d), timestamps (B, K), lengths (B,))`` returns ``features (B, F)``
    in float64 (the transformer's columns, NaN rows where ``status != 0``) and ``status (B,)``
    (:data:`STATUS_CODES`). Samples ``k >= lengths[b]`` are padding.

    Parameters
    ----------
    transformer : ALDMPFeatures, DMPFeatures or BSplineFeatures
        Its parameters are read once; the ridge projections become constants.
    """

    def __init__(self, transformer: Any):
        super().__init__()
        name = type(transformer).__name__
        if name not in ("ALDMPFeatures", "DMPFeatures", "BSplineFeatures"):
            raise ConfigError(f"no feature graph for {name}")
        self.kind = name
        self.params = transformer.get_params(deep=False)
        self.dtype = {"float32": torch.float32, "float64": torch.float64}[self.params["dtype"]]
        self.extra = tuple(self.params.get("extra") or ())
        self.config = transformer._config()
        cfg, dt = self.config, self.dtype
        if name == "ALDMPFeatures" and getattr(cfg, "interpolation", None) == "penalized":
            raise ConfigError(
                "no feature graph for ALDMPFeatures(interpolation='penalized') (its batched "
                "Cholesky solve has no ONNX operator); export a model with interpolation='spline'"
            )
        if name == "ALDMPFeatures":
            u = torch.linspace(0.0, 1.0, cfg.resample_size, dtype=dt)
            x = torch.exp(-cfg.alpha_x * u)
            proj = ridge_projection(
                normalized_basis(x, cfg.n_basis, cfg.alpha_x), cfg.regularization
            )
            proj = proj / x.unsqueeze(1)
        elif name == "DMPFeatures":  # fit_dmp works in float64 whatever the input dtype
            n_out = cfg.n_resample or max(100, 5 * cfg.n_basis)
            u = torch.linspace(0.0, 1.0, n_out, dtype=torch.float64)
            x = torch.exp(-cfg.alpha_x * u)
            proj = ridge_projection(
                normalized_basis(x, cfg.n_basis, cfg.alpha_x), cfg.regularization
            )
        else:
            n_out = cfg.n_resample or max(100, 5 * cfg.n_basis)
            u = torch.linspace(0.0, 1.0, n_out, dtype=dt)
            x = torch.ones_like(u)
            proj = ridge_projection(bspline_basis(u, cfg.n_basis, cfg.degree), cfg.regularization)
        self.register_buffer("u", u)
        self.register_buffer("x", x)
        self.register_buffer("proj", proj)

    # ---------------------------------------------------------------- shared steps

    def _prepare(self, pos: Tensor, t: Tensor, n: Tensor):
        """:func:`~aldmp_torch.primitives._batch.prepare_batch` as masks and status codes."""
        b, k, d = pos.shape
        ar = torch.arange(k, device=pos.device).unsqueeze(0)
        mask = ar < n.unsqueeze(1)
        status = torch.zeros_like(n)
        few = n < _MIN_SAMPLES
        finite = torch.isfinite(pos).all(-1) & torch.isfinite(t)
        nonfinite = ((~finite) & mask).any(1) & ~few
        steps = torch.nan_to_num(t[:, 1:] - t[:, :-1], nan=1.0)
        non_increasing = ((steps <= 0) & mask[:, 1:]).any(1) & ~few & ~nonfinite
        status = torch.where(few, torch.full_like(status, Problem.TOO_FEW_SAMPLES), status)
        status = torch.where(nonfinite, torch.full_like(status, Problem.NON_FINITE), status)
        status = torch.where(
            non_increasing, torch.full_like(status, Problem.NOT_INCREASING), status
        )
        bad = status > 0
        # bad trajectories become a harmless straight line over all K samples
        ramp = ar[0].to(pos.dtype)
        line = ramp / ramp.amax(dim=0).clamp_min(1.0)  # linspace(0, 1, K) with K from the input
        dummy = line.view(1, -1, 1) + torch.arange(d, dtype=pos.dtype).view(1, 1, -1)
        pos = torch.where(bad.view(-1, 1, 1), dummy.expand_as(pos), pos)
        t = torch.where(bad.view(-1, 1), ar.to(t.dtype).expand_as(t), t)
        n = torch.where(bad, torch.zeros_like(n) + pos.shape[1], n)
        mask = ar < n.unsqueeze(1)
        last = _gather_last(pos, n)
        pos = torch.where(mask.unsqueeze(-1), pos, last.unsqueeze(1))
        t_last = _gather_last(t, n)
        fill = (ar - n.unsqueeze(1) + 1).to(t.dtype)
        t = torch.where(mask, t, t_last.unsqueeze(1) + fill)
        return pos, t, n, mask, status

    def _finish(self, feats: Tensor, status: Tensor) -> tuple[Tensor, Tensor]:
        feats = feats.to(torch.float64)
        nan = torch.full_like(feats, float("nan"))
        return torch.where((status == 0).unsqueeze(1), feats, nan), status

    def _assemble(self, weights: Tensor, blocks: dict[str, Tensor]) -> Tensor:
        cols = [weights.reshape(weights.shape[0], -1)]
        for name in self.extra:
            block = blocks[name]
            cols.append(block.reshape(block.shape[0], -1))
        return torch.cat(cols, dim=1)

    def _normalized(self, w: Tensor, start: Tensor, length: Tensor, translates: bool) -> Tensor:
        norm = self.params["normalize"]
        if norm in ("translation", "translation+length") and translates:
            w = w - start.unsqueeze(-1)
        if norm in ("length", "translation+length"):
            w = w / length.view(-1, 1, 1)
        return w

    def forward(self, positions: Tensor, timestamps: Tensor, lengths: Tensor):
        pos = positions.to(self.dtype)
        t = timestamps.to(self.dtype)
        n = lengths.to(torch.long)
        sigma = float(self.params.get("smoothing") or 0.0)
        if sigma > 0:
            pos = gaussian_smooth(pos, sigma, n)
        if self.kind == "ALDMPFeatures":
            return self._aldmp(pos, t, n)
        if self.kind == "DMPFeatures":
            return self._dmp(pos, t, n)
        return self._bspline(pos, t, n)

    # ---------------------------------------------------------------- AL-DMP (eqs. 18-28)

    def _aldmp(self, positions: Tensor, t: Tensor, n: Tensor):
        cfg = self.config
        pos, t, n, mask, status = self._prepare(positions, t, n)
        dtype = pos.dtype
        pt = pos.transpose(1, 2)
        chords = _chord_lengths(pt[:, :, 1:] - pt[:, :, :-1])
        keep, n_moving, duration, _, L_raw, s_mov = _moving_segments(
            chords,
            t,
            n,
            cfg.stationary_threshold,
            cfg.thinning_step if cfg.method == "uniform" else 0.0,
        )
        start0, goal0 = pos[:, 0], _gather_last(pos, n)
        scale = torch.maximum(start0.abs().amax(-1), goal0.abs().amax(-1)).clamp_min(1e-30)
        eps = torch.finfo(dtype).eps
        ok = status == 0
        zero = ok & (L_raw <= 100 * eps * scale)
        few = ok & ~zero & (n_moving < cfg.min_samples)
        zero_code = torch.where(
            L_raw > 0,
            torch.full_like(status, Problem.BELOW_ROUNDING),
            torch.full_like(status, Problem.NEVER_MOVES),
        )
        status = torch.where(zero, zero_code, status)
        status = torch.where(few, torch.full_like(status, Problem.FEW_MOVING), status)
        if cfg.scaling == "goal":
            amp0 = (goal0 - start0).abs()
            degenerate = (status == 0) & (amp0 <= 1e-6 * L_raw.unsqueeze(-1)).any(-1)
            status = torch.where(degenerate, torch.full_like(status, Problem.START_IS_GOAL), status)

        kept = keep & mask
        clen = kept.sum(1)
        pt = _compact_time(kept, n, pt)
        diffs = pt[:, :, 1:] - pt[:, :, :-1]
        seg = _chord_lengths(diffs)
        pair = torch.arange(1, pt.shape[2], device=pt.device) < clen.unsqueeze(1)
        seg = torch.where(pair, seg, torch.zeros_like(seg))
        s = torch.cat([torch.zeros_like(seg[:, :1]), torch.cumsum(seg, dim=1)], dim=1)
        # L (eq. 18): length of the moving polyline; the kept samples' parameter is rescaled to it
        L = _gather_last(s_mov, n)
        rescale = L / _gather_last(s, clen).clamp_min(torch.finfo(s.dtype).tiny)
        s = s * rescale.unsqueeze(1)
        seg = seg * rescale.unsqueeze(1)
        start = pt[:, :, 0]
        goal = pt.gather(2, (clen - 1).clamp_min(0).view(-1, 1, 1).expand(-1, pt.shape[1], 1))
        goal = goal[:, :, 0]
        amp = amplitude_of(cfg.scaling, start, goal, L)
        if cfg.method == "uniform":
            w = self._aldmp_uniform(pt, diffs, seg, s, clen, L, goal, amp)
        else:
            w = self._aldmp_adaptive(pt.transpose(1, 2), clen, s, L, goal, amp)
        w = self._normalized(w, start, L, translates=False)
        blocks = {
            "length": L,
            "duration": duration,
            "start": start,
            "goal": goal,
            "displacement": goal - start,
        }
        if "speed" in self.extra:
            blocks["speed"] = self._speed(s_mov, t, n, L)
        return self._finish(self._assemble(w, blocks), status)

    def _aldmp_uniform(self, pt, diffs, seg, s, clen, L, goal, amp) -> Tensor:
        """:func:`~aldmp_torch.primitives.aldmp._fit_uniform` (weights only)."""
        cfg = self.config
        b, d, k = pt.shape
        dtype = pt.dtype
        n_out = cfg.resample_size
        hseg = seg.clamp_min(torch.finfo(dtype).tiny)
        if cfg.interpolation == "spline":
            tangents = spline_tangents_scan(diffs, hseg, clen)
        else:
            tangents = bessel_tangents(diffs, hseg, clen)
        f64 = torch.float64
        s, L = s.to(f64), L.to(f64)
        u = self.u.to(f64)
        targets = u.unsqueeze(0) * L.unsqueeze(1)
        hi = (clen - 2).clamp_min(0).unsqueeze(1)
        idx = torch.searchsorted(s, targets, right=True) - 1
        idx = torch.minimum(idx.clamp_min(0), hi)
        h0 = hseg.to(f64).gather(1, idx)
        tau = ((targets - s.gather(1, idx)) / h0).clamp(0.0, 1.0)
        t2 = tau * tau
        t3 = t2 * tau
        h01, h10, h11 = -2 * t3 + 3 * t2, t3 - 2 * t2 + tau, t3 - t2
        dh01, dh10, dh11 = -6 * t2 + 6 * tau, 3 * t2 - 4 * tau + 1, 3 * t2 - 2 * tau
        d2h01, d2h10, d2h11 = -12 * tau + 6, 6 * tau - 4, 6 * tau - 2
        Lc = L.unsqueeze(1)
        az, ab = cfg.alpha_z, cfg.alpha_z * cfg.beta
        c_d = (Lc * Lc * d2h01 / (h0 * h0) + az * Lc * dh01 / h0 + ab * h01).to(dtype)
        c_m0 = (Lc * Lc * d2h10 / h0 + az * Lc * dh10 + ab * h10 * h0).to(dtype)
        c_m1 = (Lc * Lc * d2h11 / h0 + az * Lc * dh11 + ab * h11 * h0).to(dtype)
        gi = idx.unsqueeze(1).expand(b, d, n_out)
        f = ab * pt.gather(2, gi)
        f = f + c_d.unsqueeze(1) * diffs.gather(2, gi)
        f = f + c_m0.unsqueeze(1) * tangents.gather(2, gi)
        f = f + c_m1.unsqueeze(1) * tangents.gather(2, gi + 1)
        proj = self.proj
        w = (f.reshape(b * d, n_out) @ proj).reshape(b, d, -1)
        w = w - ab * goal.unsqueeze(-1) * proj.sum(0)
        return w / amp.unsqueeze(-1)

    def _aldmp_adaptive(self, cpos, clen, s, L, goal, amp) -> Tensor:
        """:func:`~aldmp_torch.primitives.aldmp._fit_adaptive` (weights only), eq. (20)."""
        cfg = self.config
        b, k, d = cpos.shape
        ks = torch.arange(k, device=cpos.device).unsqueeze(0).expand(b, k)
        mask = ks < clen.unsqueeze(1)
        delta = cfg.delta * L.unsqueeze(1)
        s_search = torch.where(mask, s, torch.full_like(s, float("inf")))
        fwd = torch.searchsorted(s_search, s + delta, right=False)
        bwd = torch.searchsorted(s_search, s - delta, right=True) - 1
        fwd_ok = fwd < clen.unsqueeze(1)
        bwd_ok = bwd >= 0
        use_fwd = fwd_ok & (~bwd_ok | ((fwd - ks) <= (ks - bwd)))
        j = torch.where(use_fwd, fwd, bwd.clamp_min(0))
        nxt = torch.where(ks + 1 < clen.unsqueeze(1), ks + 1, ks - 1)
        j = torch.where(fwd_ok | bwd_ok, j, nxt).clamp(0, k - 1)
        ds = s.gather(1, j) - s
        ds = torch.where(ds.abs() > 0, ds, torch.ones_like(ds))
        jd = j.unsqueeze(-1).expand(-1, -1, d)
        dy = (cpos.gather(1, jd) - cpos) / ds.unsqueeze(-1)
        d2y = (dy.gather(1, jd) - dy) / ds.unsqueeze(-1)
        x = torch.exp(-cfg.alpha_x * (s / L.unsqueeze(1)))
        Lb = L.view(-1, 1, 1)
        f = Lb * Lb * d2y - cfg.alpha_z * (cfg.beta * (goal.unsqueeze(1) - cpos) - Lb * dy)
        f = f / (amp.unsqueeze(1) * x.unsqueeze(-1))
        design = normalized_basis(x, cfg.n_basis, cfg.alpha_x)
        return ridge_solve(design, f, mask, cfg.regularization)

    def _speed(self, s: Tensor, ct: Tensor, clen: Tensor, L: Tensor) -> Tensor:
        """:func:`~aldmp_torch.primitives.aldmp._fit_speed`, eqs. (19), (27)-(28)."""
        cfg = self.config
        b, k = s.shape
        ar = torch.arange(k, device=s.device).unsqueeze(0)
        mask = ar < clen.unsqueeze(1)
        x = torch.exp(-cfg.alpha_x * s / L.unsqueeze(1))
        seg_speed = (s[:, 1:] - s[:, :-1]) / (ct[:, 1:] - ct[:, :-1]).clamp_min(1e-300)
        seg_idx = torch.minimum(ar.expand(b, k), (clen - 2).clamp_min(0).unsqueeze(1))
        speed = seg_speed.gather(1, seg_idx)
        design = normalized_basis(x, cfg.n_speed_basis, cfg.alpha_x)
        target = ((speed - 1.0) / x).unsqueeze(-1)
        return ridge_solve(design, target, mask, cfg.regularization)[:, 0]

    # ---------------------------------------------------------------- DMP (eqs. 1-4)

    def _dmp(self, positions: Tensor, t: Tensor, n: Tensor):
        # As fit_dmp: time relative to the first sample, everything in float64, the C2 spline
        # over normalised time u = (t - t0) / tau (tau cancels from the targets).
        cfg = self.config
        in_eps = torch.finfo(positions.dtype).eps
        t = t - torch.where(torch.isfinite(t[:, :1]), t[:, :1], torch.zeros_like(t[:, :1]))
        positions, t = positions.to(torch.float64), t.to(torch.float64)
        pos, t, n, _, status = self._prepare(positions, t, n)
        _, L = chord_arc_length(pos, n)
        start, goal = pos[:, 0], _gather_last(pos, n)
        # the scale of primitives.aldmp.scaling_problems, shared with the AL-DMP fit
        scale = torch.maximum(start.abs().amax(-1), goal.abs().amax(-1)).clamp_min(1e-30)
        eps = in_eps  # the rounding of the input dtype
        ok = status == 0
        if cfg.scaling == "length":
            zero = ok & (L <= 100 * eps * scale)
            zero_code = torch.where(
                L > 0,
                torch.full_like(status, Problem.BELOW_ROUNDING),
                torch.full_like(status, Problem.NEVER_MOVES),
            )
            status = torch.where(zero, zero_code, status)
        elif cfg.scaling == "goal":
            amp0 = (goal - start).abs()
            bad = ok & (amp0 <= 1e-6 * L.clamp_min(scale * eps).unsqueeze(-1)).any(-1)
            status = torch.where(bad, torch.full_like(status, Problem.START_IS_GOAL), status)
        t0 = t[:, :1]
        tau = _gather_last(t, n) - t0.squeeze(1)
        u_s = (t - t0) / tau.unsqueeze(1)
        h = (u_s[:, 1:] - u_s[:, :-1]).clamp_min(torch.finfo(torch.float64).tiny)
        pt = pos.transpose(1, 2)
        tangents = spline_tangents_scan(pt[:, :, 1:] - pt[:, :, :-1], h, n).transpose(1, 2)
        u, x = self.u.to(torch.float64), self.x.to(torch.float64)
        y, yu, yuu = hermite_resample(pos, u_s, n, u.expand(pos.shape[0], -1), tangents)
        amp = amplitude_of(cfg.scaling, start, goal, L)
        f = yuu - cfg.alpha_z * (cfg.beta * (goal.unsqueeze(1) - y) - yu)
        f = f / (amp.unsqueeze(1) * x.view(1, -1, 1))
        w = torch.einsum("bjd,jn->bdn", f, self.proj.to(torch.float64))
        w = self._normalized(w, start, L, translates=False)
        blocks = {
            "length": L,
            "duration": tau,
            "start": start,
            "goal": goal,
            "displacement": goal - start,
        }
        return self._finish(self._assemble(w, blocks), status)

    # ---------------------------------------------------------------- B-spline

    def _bspline(self, positions: Tensor, t: Tensor, n_in: Tensor):
        pos, t, n, _, status = self._prepare(positions, t, n_in)
        t0 = t[:, 0]
        duration = _gather_last(t, n) - t0
        y, _, _ = hermite_resample(
            pos, t, n, t0.unsqueeze(1) + self.u.unsqueeze(0) * duration.unsqueeze(1)
        )
        cp = torch.einsum("bjd,jn->bdn", y, self.proj)
        _, length = chord_arc_length(pos, n)
        cp = self._normalized(cp, pos[:, 0], length, translates=True)
        return self._finish(self._assemble(cp, {"duration": duration, "length": length}), status)


# --------------------------------------------------------------------------------------------
# ONNX export
# --------------------------------------------------------------------------------------------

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
    return {
        "file": path.name,
        "class": type(transformer).__name__,
        "params": params,
        "names": [str(c) for c in transformer.get_feature_names_out()],
        "n_features": len(transformer.get_feature_names_out()),
        "dtype": str(transformer.dtype),
        "dt": float(transformer.dt),
        "min_samples": _MIN_SAMPLES,
        "n_resample_points": int(graph.u.shape[0]),
        "status_codes": {str(k): v for k, v in STATUS_CODES.items()},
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


class _Logits(torch.nn.Module):
    """Forward pass of a fitted torch classifier (:func:`~aldmp_torch.recognition.classifiers.
    mlp_logits` on standardised features) with its weights as constants."""

    def __init__(self, clf: Any):
        super().__init__()
        self.n_layers = len(clf.coefs_)
        self.register_buffer("mean", torch.as_tensor(np.asarray(clf.mean_, dtype=np.float64)))
        self.register_buffer("scale", torch.as_tensor(np.asarray(clf.scale_, dtype=np.float64)))
        for i, (w, b) in enumerate(zip(clf.coefs_, clf.intercepts_, strict=True)):
            self.register_buffer(f"w{i}", torch.as_tensor(np.asarray(w, dtype=np.float64)))
            self.register_buffer(f"b{i}", torch.as_tensor(np.asarray(b, dtype=np.float64)))

    def forward(self, features: Tensor) -> Tensor:
        from aldmp_torch.recognition.classifiers import mlp_logits

        x = (features - self.mean) / self.scale
        weights = [getattr(self, f"w{i}") for i in range(self.n_layers)]
        biases = [getattr(self, f"b{i}") for i in range(self.n_layers)]
        return mlp_logits(x, weights, biases)


def _unwrap(clf: Any) -> tuple[Any, str]:
    """The estimator to convert and the post-processing of its scores."""
    from aldmp_torch.export.model_file import _strip_grid_search
    from aldmp_torch.recognition.classifiers import SafeCalibratedClassifierCV, SafeGridSearchCV

    post = "none"
    while True:
        if isinstance(clf, SafeGridSearchCV):
            clf = clf.estimator_
        elif isinstance(clf, SafeCalibratedClassifierCV):
            if not clf.calibrated_:
                post = "softmax_half" if len(clf.classes_) == 2 else "softmax"
            clf = clf.estimator_
        else:
            return _strip_grid_search(clf), post


def export_classifier_onnx(
    model: TrajectoryClassifier, path: str | Path, sample: np.ndarray
) -> dict[str, Any]:
    """Write the classifier of a fitted model to ``path``; returns its manifest entry.

    The layout of the ONNX scores is found by comparing them with the in-process classifier on
    ``sample`` (feature rows); an export whose labels or scores differ raises.

    Raises
    ------
    ModelError
        When the classifier cannot be converted or the converted one does not agree.
    """
    import onnxruntime as ort

    path = Path(path)
    est, post = _unwrap(model.classifier_)
    n_features = model.n_features_
    name = type(est).__name__
    if name in ("TorchLogisticRegression", "TorchMLPClassifier"):
        module = _Logits(est).eval()
        _onnx_export(
            module,
            (torch.zeros(2, n_features, dtype=torch.float64),),
            path,
            input_names=["features"],
            output_names=["logits"],
            dynamic_axes={"features": {0: "batch"}, "logits": {0: "batch"}},
        )
        entry = {
            "file": path.name,
            "converter": "torch.onnx",
            "input_name": "features",
            "input_dtype": "float64",
            "score_output": "logits",
            "label_output": None,
            "score_layout": "per_class",
            "score_postprocess": "softmax",
        }
    else:
        from skl2onnx import convert_sklearn
        from skl2onnx.common.data_types import DoubleTensorType
        from sklearn.calibration import CalibratedClassifierCV

        if isinstance(est, CalibratedClassifierCV) and len(model.classes_) == 2:
            raise ModelError(
                "skl2onnx converts calibrated two-class SVMs with the wrong sign (its "
                "probabilities do not match scikit-learn's), so they cannot be exported; for "
                "two classes train with with_proba=false (decision scores) or a torch "
                "classifier, or use the MLflow model"
            )

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FutureWarning)  # skl2onnx reads SVC.probA_
                onx = convert_sklearn(
                    est,
                    initial_types=[("features", DoubleTensorType([None, n_features]))],
                    options={id(est): {"zipmap": False}},
                    target_opset={"": OPSET, "ai.onnx.ml": 3},
                )
        except Exception as exc:  # noqa: BLE001 - skl2onnx raises many types
            raise ModelError(
                f"skl2onnx cannot convert {name} ({type(exc).__name__}: {exc}); the standalone "
                "export supports SVM pipelines (with or without calibration) and the torch "
                "classifiers"
            ) from None
        path.write_bytes(onx.SerializeToString())
        entry = {
            "file": path.name,
            "converter": "skl2onnx",
            "input_name": "features",
            "input_dtype": "float64",
            "score_output": "probabilities",
            "label_output": "label",
            "score_postprocess": post,
        }
    options = ort.SessionOptions()
    options.log_severity_level = 3  # as the runtime's sessions: errors only
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    outputs = dict(
        zip(
            [o.name for o in session.get_outputs()],
            session.run(None, {"features": np.ascontiguousarray(sample, dtype=np.float64)}),
            strict=True,
        )
    )
    expected = model._class_scores(sample)
    raw = outputs[entry["score_output"]]
    post = entry["score_postprocess"]
    k = len(model.classes_)
    if model.score_kind_ == "proba" and post == "none":
        layouts = ["per_class"]  # probabilities, or logits turned into them
    else:  # decision values: which of the known layouts the converter produced
        layouts = ["per_class", "pairwise", "binary_negated", "binary"]
    chosen = None
    tol = 1e-4 * (1.0 + float(np.abs(expected).max(initial=0.0)))
    for layout in layouts:
        try:
            got = postprocess_scores(per_class_scores(raw, k, layout), post)
        except (ValueError, IndexError, ModelError):
            continue
        if got.shape == expected.shape and np.allclose(got, expected, rtol=1e-4, atol=tol):
            chosen = layout
            break
    if chosen is None:
        raise ModelError(
            f"the ONNX {name} gives scores that match none of the known layouts of the "
            "in-process classifier; the export is refused"
        )
    entry["score_layout"] = chosen
    entry["score_kind"] = model.score_kind_
    if entry["label_output"]:
        onnx_labels = np.asarray(outputs["label"]).astype(str)
        ref = np.asarray(model.classifier_.predict(sample)).astype(str)
        if not np.array_equal(onnx_labels, ref):
            raise ModelError(f"the ONNX {name} predicts other labels than the model; refused")
    return entry


# --------------------------------------------------------------------------------------------
# the export folder
# --------------------------------------------------------------------------------------------


def synthetic_trajectories(
    n_dims: int, n: int = 12, seed: int = 0
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Smooth random curves of various lengths with jittered timestamps (for parity checks)."""
    rng = np.random.default_rng(seed)
    positions, times = [], []
    for i in range(n):
        k = int(rng.integers(8, 160))
        u = np.linspace(0.0, 1.0, k)[:, None]
        freq = rng.uniform(0.3, 2.0, (1, n_dims))
        phase = rng.uniform(0, 2 * np.pi, (1, n_dims))
        p = np.sin(2 * np.pi * freq * u + phase) + rng.normal(0, 0.2, (1, n_dims)) * u
        if i % 4 == 3:  # a pause in the middle
            p = np.concatenate([p[: k // 2], np.repeat(p[k // 2 : k // 2 + 1], 5, 0), p[k // 2 :]])
        positions.append(p)
        times.append(np.cumsum(rng.uniform(0.5, 1.5, p.shape[0])))
    return positions, times


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in (
        "aldmp_torch",
        "torch",
        "numpy",
        "scikit-learn",
        "onnx",
        "onnxruntime",
        "skl2onnx",
    ):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            pass
    return out


def _write_manifest(folder: Path, manifest: dict[str, Any]) -> None:
    manifest["files"] = {
        p.name: sha256_file(p)
        for p in sorted(folder.iterdir())
        if p.is_file() and p.name != MANIFEST
    }
    manifest.pop("content_sha256", None)
    manifest["content_sha256"] = manifest_digest(manifest)
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True))


def export_standalone(
    model: TrajectoryClassifier,
    out: str | Path,
    *,
    example: Any = None,
    archive: bool = False,
    metadata: dict[str, Any] | None = None,
) -> Path:
    """Export a fitted model to a folder needing only numpy + onnxruntime at inference.

    Parameters
    ----------
    model : TrajectoryClassifier
    out : path-like
        New (or empty) folder.
    example : TrajectorySet or sequence of (T_i, d) arrays, optional
        Trajectories for the parity check (default: synthetic smooth curves of the model's
        dimension, with timestamps and with pauses).
    archive : bool
        Also write ``<out>.zip`` (which :func:`aldmp_torch.export.runtime.load` reads).
    metadata : dict, optional
        Stored in the manifest (e.g. the source run and model URI).

    Returns
    -------
    Path
        The folder (or the zip archive when ``archive``).

    Raises
    ------
    ModelError
        When a part cannot be converted, or the exported model disagrees with the in-process
        one on the parity check (labels must be identical, scores within 1e-4 relative).
    """
    from aldmp_torch.export.runtime import ExportedClassifier

    folder = Path(out)
    if folder.exists() and any(folder.iterdir()):
        raise ConfigError(f"{folder} exists and is not empty; choose a new folder")
    folder.mkdir(parents=True, exist_ok=True)
    try:
        feature_entry = export_features_onnx(model.features_, folder / "features.onnx")
        if example is None:
            positions, times = synthetic_trajectories(model.n_dims_)
            from aldmp_torch.datasets import TrajectorySet

            example = TrajectorySet(positions, timestamps=times)
        reference = model.predict_trajectories(example)
        F, ok, _ = model.features_.extract(example)
        sample = F[ok & np.isfinite(F).all(axis=1)]
        if sample.shape[0] == 0:
            raise ModelError("no example trajectory could be encoded; pass example=...")
        classifier_entry = export_classifier_onnx(model, folder / "classifier.onnx", sample)
        shutil.copyfile(Path(__file__).with_name("runtime.py"), folder / "aldmp_runtime.py")
        from aldmp_torch.export.model_file import _classes_record

        manifest: dict[str, Any] = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "package": {"name": "aldmp_torch", "version": _versions().get("aldmp_torch")},
            "versions": _versions(),
            "feature": feature_entry,
            "classifier": classifier_entry,
            "classes": _classes_record(model.classes_),
            "input": {
                "n_dims": model.n_dims_,
                "coord_names": list(model.coord_names_),
                "units": model.input_units_,
                "timestamps": "optional, strictly increasing, in the unit of the training "
                "data; absent: uniform with step feature.dt",
            },
            "runtime": {"module": "aldmp_runtime.py", "requires": ["numpy", "onnxruntime"]},
            "metadata": _json_safe(metadata or {}),
        }
        _write_manifest(folder, manifest)
        exported = ExportedClassifier(folder).predict(
            *_as_lists(example), ids=[str(i) for i in reference.ids]
        )
        parity = _parity(reference, exported, model, example)
        manifest["parity"] = parity
        _write_manifest(folder, manifest)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    if archive:
        target = folder.with_suffix(".zip")
        with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zf:
            for p in sorted(folder.iterdir()):
                zf.write(p, f"{folder.name}/{p.name}")
        return target
    return folder


def _json_safe(value: Any) -> Any:
    return json.loads(json.dumps(value, default=str))


def _as_lists(example: Any) -> tuple[list[np.ndarray], list[np.ndarray] | None]:
    if hasattr(example, "positions") and hasattr(example, "timestamps"):
        times = None if example.timestamps is None else list(example.timestamps)
        return list(example.positions), times
    return [np.asarray(p) for p in example], None


def _parity(reference, exported, model, example) -> dict[str, Any]:
    F_ref, ok, _ = model.features_.extract(example)
    ref_valid = np.asarray(reference.valid)
    exp_valid = np.asarray(exported.valid)
    if not np.array_equal(ref_valid, exp_valid):
        raise ModelError(
            "the export and the model disagree on which example trajectories can be classified; "
            "refused"
        )
    labels_ref = np.asarray(reference.labels[ref_valid]).astype(str)
    labels_exp = np.asarray([exported.labels[i] for i in np.flatnonzero(exp_valid)]).astype(str)
    if not np.array_equal(labels_ref, labels_exp):
        raise ModelError("the export predicts other labels than the model on the examples")
    s_ref, s_exp = reference.scores[ref_valid], exported.scores[exp_valid]
    diff = float(np.abs(s_ref - s_exp).max(initial=0.0))
    scale = float(np.abs(s_ref).max(initial=0.0))
    if diff > 1e-4 * (1.0 + scale):
        raise ModelError(f"the export's scores differ from the model's by {diff:.3g}; refused")
    return {
        "n_examples": int(ref_valid.shape[0]),
        "n_classified": int(ref_valid.sum()),
        "labels_identical": True,
        "max_score_abs_diff": diff,
    }


# --------------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------------


def _load_source(source: str, tracking_uri: str | None, model_name: str) -> TrajectoryClassifier:
    from aldmp_torch.export.mlflow_model import load_model, resolve_model_uri

    if Path(source).exists():
        return load_model(source)
    return load_model(
        resolve_model_uri(source, tracking_uri=tracking_uri, name=model_name),
        tracking_uri=tracking_uri,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``aldmp-export``."""
    from aldmp_torch.commands import export_parser

    parser = export_parser()
    args = parser.parse_args(argv)
    try:
        model = _load_source(args.model, args.tracking_uri, args.model_name)
        example = None
        if args.example:
            from aldmp_torch.datasets import load_long

            example = load_long(args.example, coords=model.coord_names_, on_error="skip")
        path = export_standalone(
            model,
            args.output,
            example=example,
            archive=args.archive,
            metadata={"source": args.model},
        )
    except ALDMPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    folder = path if path.is_dir() else Path(args.output)
    manifest = json.loads((folder / MANIFEST).read_text())
    parity = manifest.get("parity", {})
    print(f"exported to {path}")
    print(
        f"export verified: {parity.get('n_classified', '?')} example trajectories give the "
        "same labels as the model in this process; pin this export with --expect-sha256 "
        f"{manifest['content_sha256']}"
    )
    return 0
