"""Traceable (branch-free) fits of AL-DMPs, DMPs and B-splines: status codes, no exceptions.

The library's fits (:func:`~aldmp_torch.primitives.fit_aldmp` and friends) branch on the data
and solve the cubic-spline tangents of eq. (23)'s interpolant by a Thomas sweep, a Python loop
over the samples; tracing that loop would bake one trajectory length into a graph with
thousands of nodes. The modules here compute the same mathematics with shapes-only control
flow, so that they trace and export (the ONNX feature graph of ``aldmp-export`` is one of them
plus the feature transformer's normalisation, :mod:`aldmp_torch.features.graph`):

- every branch is taken for all trajectories and the results selected (``torch.where``), bad
  trajectories get a :class:`~aldmp_torch.problems.Problem` code instead of an exception;
- the tridiagonal spline system
  :math:`h_k m_{k-1} + 2(h_{k-1}+h_k) m_k + h_{k-1} m_{k+1} = r_k` is solved by parallel prefix
  scans: the forward elimination's :math:`c'_k = u_k / (d_k - l_k c'_{k-1})` is a linear
  fractional map of :math:`c'_{k-1}`, so the prefix products of the 2x2 matrices
  :math:`[[0, u_k], [-l_k, d_k]]` give all :math:`c'_k` (normalised after every step); the
  :math:`d'_k` and the back substitution are affine recurrences, scanned as pairs
  ``(a, b)``. ``log2`` steps instead of ``K``, any length ``K`` (up to :data:`SCAN_STEPS`);
- the ridge projections of eqs. (21)-(22), which depend only on the parameters, are constants;
- the speed fit (eq. 28) and the adaptive method's per-trajectory least squares use a batched
  Gauss-Jordan elimination unrolled over the basis size (SPD normal matrices, no pivoting).

Everything else calls the library's own functions. Each module's ``forward(positions (B, K, d),
timestamps (B, K), lengths (B,))`` returns ``(weights, blocks, status)``: the weights (or control
points) ``(B, d, N)``, a dict of the per-trajectory quantities (``length``, ``duration``,
``start``, ``goal``, ``displacement``, ``speed``) and the status ``(B,)`` (0: fitted). The
results match the library's fits within float round-off (tests/test_export_standalone.py).
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..errors import ConfigError
from ..problems import Problem
from ._batch import _gather_last, chord_arc_length
from ._linalg import SCAN_STEPS, TRACEABLE, ridge_solve, spd_solve, tridiagonal_solve
from ._scaling import scaling_codes
from ._spline import bessel_tangents, spline_tangents
from .aldmp import ALDMPConfig, _chord_lengths, _compact_time, _moving_segments, amplitude_of
from .basis import normalized_basis, ridge_projection
from .bspline import BSplineConfig, bspline_core, bspline_projection
from .dmp import DMPConfig, dmp_core, dmp_path, dmp_projection

__all__ = [
    "SCAN_STEPS",
    "tridiagonal_solve",
    "spline_tangents_scan",
    "spd_solve",
    "ridge_solve",
    "prepare_status",
    "TraceableALDMP",
    "TraceableDMP",
    "TraceableBSpline",
]


def spline_tangents_scan(diffs: Tensor, h: Tensor, lengths: Tensor) -> Tensor:
    """:func:`~aldmp_torch.primitives._spline.spline_tangents` solved by prefix scans
    (:func:`~aldmp_torch.primitives._linalg.tridiagonal_solve`), without a loop over the
    samples.

    Parameters
    ----------
    diffs : Tensor, shape (B, d, K-1)
        Chord vectors; ``h`` (B, K-1) their parameter steps; ``lengths`` (B,), all >= 3.

    Returns
    -------
    Tensor, shape (B, d, K), K >= 3
    """
    return spline_tangents(diffs, h, lengths, TRACEABLE.tridiagonal)


# --------------------------------------------------------------------------------------------
# the traceable fits
# --------------------------------------------------------------------------------------------


def prepare_status(pos: Tensor, t: Tensor, n: Tensor, min_samples: int = 3):
    """:func:`~aldmp_torch.primitives._batch.prepare_batch` as masks and status codes.

    Returns ``positions, timestamps, lengths, mask, status``: the bad trajectories (status
    :class:`~aldmp_torch.problems.Problem` codes > 0) replaced by a harmless straight line,
    the padding filled with the last sample.
    """
    b, k, d = pos.shape
    ar = torch.arange(k, device=pos.device).unsqueeze(0)
    mask = ar < n.unsqueeze(1)
    status = torch.zeros_like(n)
    few = n < min_samples
    finite = torch.isfinite(pos).all(-1) & torch.isfinite(t)
    nonfinite = ((~finite) & mask).any(1) & ~few
    steps = torch.nan_to_num(t[:, 1:] - t[:, :-1], nan=1.0)
    non_increasing = ((steps <= 0) & mask[:, 1:]).any(1) & ~few & ~nonfinite
    status = torch.where(few, torch.full_like(status, Problem.TOO_FEW_SAMPLES), status)
    status = torch.where(nonfinite, torch.full_like(status, Problem.NON_FINITE), status)
    status = torch.where(non_increasing, torch.full_like(status, Problem.NOT_INCREASING), status)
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


class TraceableALDMP(torch.nn.Module):
    """Branch-free :func:`~aldmp_torch.primitives.fit_aldmp` (weights, L, T, y0, g, speed).

    Parameters
    ----------
    config : ALDMPConfig
    dtype : torch.dtype
        Working precision (that of the transformer).
    want_speed : bool
        Also fit the speed profile (eq. 28).
    """

    def __init__(self, config: ALDMPConfig, dtype: torch.dtype, want_speed: bool = False):
        super().__init__()
        cfg = config.check()
        if getattr(cfg, "interpolation", None) == "penalized":
            raise ConfigError(
                "no feature graph for ALDMPFeatures(interpolation='penalized') (the graph "
                "implements the interpolants only); export a model with interpolation='spline'"
            )
        self.config, self.dtype, self.want_speed = cfg, dtype, bool(want_speed)
        u = torch.linspace(0.0, 1.0, cfg.resample_size, dtype=dtype)
        x = torch.exp(-cfg.alpha_x * u)
        proj = ridge_projection(normalized_basis(x, cfg.n_basis, cfg.alpha_x), cfg.regularization)
        self.register_buffer("u", u)
        self.register_buffer("x", x)
        self.register_buffer("proj", proj / x.unsqueeze(1))

    def forward(self, positions: Tensor, t: Tensor, n: Tensor):
        cfg = self.config
        pos, t, n, mask, status = prepare_status(positions, t, n, cfg.min_samples)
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
        blocks = {
            "length": L,
            "duration": duration,
            "start": start,
            "goal": goal,
            "displacement": goal - start,
        }
        if self.want_speed:
            blocks["speed"] = self._speed(s_mov, t, n, L)
        return w, blocks, status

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
        return ridge_solve(design, f, mask, cfg.regularization, TRACEABLE.spd)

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
        return ridge_solve(design, target, mask, cfg.regularization, TRACEABLE.spd)[:, 0]


class TraceableDMP(torch.nn.Module):
    """Branch-free :func:`~aldmp_torch.primitives.fit_dmp` (weights, L, tau, y0, g):
    :func:`prepare_status`, :func:`~aldmp_torch.primitives._scaling.scaling_codes` and the fit's
    own :func:`~aldmp_torch.primitives.dmp.dmp_core`."""

    def __init__(self, config: DMPConfig, dtype: torch.dtype):
        super().__init__()
        cfg = config.check()
        self.config, self.dtype = cfg, dtype
        u, x, proj = dmp_projection(cfg)  # fit_dmp works in float64 whatever the input dtype
        self.register_buffer("u", u)
        self.register_buffer("x", x)
        self.register_buffer("proj", proj)

    def forward(self, positions: Tensor, t: Tensor, n: Tensor):
        # As fit_dmp: time relative to the first sample in the input's precision, then float64.
        cfg = self.config
        eps = torch.finfo(positions.dtype).eps  # the rounding of the input dtype
        t = t - torch.where(torch.isfinite(t[:, :1]), t[:, :1], torch.zeros_like(t[:, :1]))
        positions, t = positions.to(torch.float64), t.to(torch.float64)
        pos, t, n, _, status = prepare_status(positions, t, n, cfg.min_samples)
        L, start, goal = dmp_path(pos, n)
        codes, _, _ = scaling_codes(
            status == 0,
            L,
            start,
            goal,
            cfg.scaling,
            require_motion=cfg.scaling == "length",
            eps=eps,
        )
        status = torch.where(codes > 0, codes, status)
        w, _, tau, _ = dmp_core(
            pos, t, n, L, start, goal, cfg, self.u, self.x, self.proj, TRACEABLE
        )
        blocks = {
            "length": L,
            "duration": tau,
            "start": start,
            "goal": goal,
            "displacement": goal - start,
        }
        return w, blocks, status


class TraceableBSpline(torch.nn.Module):
    """Branch-free :func:`~aldmp_torch.primitives.fit_bspline` (control points, T, L, y0):
    :func:`prepare_status` and the fit's own :func:`~aldmp_torch.primitives.bspline.bspline_core`.
    """

    def __init__(self, config: BSplineConfig, dtype: torch.dtype):
        super().__init__()
        cfg = config.check()
        self.config, self.dtype = cfg, dtype
        u, proj = bspline_projection(cfg, dtype)
        self.register_buffer("u", u)
        self.register_buffer("x", torch.ones_like(u))
        self.register_buffer("proj", proj)

    def forward(self, positions: Tensor, t: Tensor, n_in: Tensor):
        pos, t, n, _, status = prepare_status(positions, t, n_in, self.config.min_samples)
        cp, _, duration = bspline_core(pos, t, n, self.u, self.proj)
        _, length = chord_arc_length(pos, n)
        return cp, {"duration": duration, "length": length, "start": pos[:, 0]}, status
