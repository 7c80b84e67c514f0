"""Traceable (branch-free) fits of AL-DMPs, DMPs and B-splines: status codes, no exceptions.

The feature mathematics exists once: each fit's core (``_aldmp_core.py``, ``dmp.dmp_core``,
``bspline.bspline_core``) has shapes-only control flow and takes its linear solvers as an
argument. The library's fits (:func:`~aldmp_torch.primitives.fit_aldmp` and friends) run it
eagerly, with the Thomas sweep and LU (:data:`~._linalg.EAGER`), between their validation with
problem reports and their ``on_error`` policy. The modules here run the same core with the
traceable solvers (:data:`~._linalg.TRACEABLE`: prefix scans instead of the loop over the
samples, an unrolled Gauss-Jordan elimination instead of LU), so that they trace and export
(the ONNX feature graph of ``aldmp-export`` is one of them plus the feature transformer's
normalisation, :mod:`aldmp_torch.features.graph`):

- validation is :func:`prepare_status`: bad trajectories get a
  :class:`~aldmp_torch.problems.Problem` code instead of a report, and are replaced by a
  harmless straight line; the degeneracies found later (no motion, start == goal, too few
  moving samples) are the cores' own problem codes, returned as the status;
- the ridge projections of eqs. (21)-(22), which depend only on the parameters, are buffers
  (computed by the fits' own functions).

Each module's ``forward(positions (B, K, d), timestamps (B, K), lengths (B,))`` returns
``(weights, blocks, status)``: the weights (or control points) ``(B, d, N)``, a dict of the
per-trajectory quantities (``length``, ``duration``, ``start``, ``goal``, ``displacement``,
``speed``) and the status ``(B,)`` (0: fitted). The results match the library's fits within
float round-off (tests/test_export_standalone.py).
"""

from __future__ import annotations

import torch
from torch import Tensor

from ._aldmp_config import ALDMPConfig
from ._aldmp_core import (
    adaptive_weights,
    compacted_path,
    moving_path,
    path_codes,
    path_ends,
    penalized_constants,
    penalized_weights,
    speed_weights,
    uniform_projection,
    uniform_weights,
)
from ._batch import chord_arc_length, fill_padding, neutralise, validation_codes
from ._linalg import SCAN_STEPS, TRACEABLE, ridge_solve, spd_solve, tridiagonal_solve
from ._scaling import amplitude_of, scaling_codes
from ._spline import spline_tangents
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
    """:func:`~aldmp_torch.primitives._batch.prepare_batch` as masks and status codes: the same
    checks (:func:`~aldmp_torch.primitives._batch.validation_codes`), neutralisation and
    padding, without the reports.

    Returns ``positions, timestamps, lengths, mask, status``: the bad trajectories (status
    :class:`~aldmp_torch.problems.Problem` codes > 0) replaced by a harmless straight line,
    the padding filled with the last sample.
    """
    status, _, _ = validation_codes(pos, t, n, min_samples)
    pos, t, n = neutralise(pos, t, n, status > 0)
    pos, t = fill_padding(pos, t, n)
    mask = torch.arange(pos.shape[1], device=pos.device).unsqueeze(0) < n.unsqueeze(1)
    return pos, t, n, mask, status


class TraceableALDMP(torch.nn.Module):
    """Branch-free :func:`~aldmp_torch.primitives.fit_aldmp` (weights, L, T, y0, g, speed):
    :func:`prepare_status` and the fit's own core (:mod:`aldmp_torch.primitives._aldmp_core`)
    with the traceable solvers.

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
        self.config, self.dtype, self.want_speed = cfg, dtype, bool(want_speed)
        u, x, proj = uniform_projection(cfg, dtype)
        self.register_buffer("u", u)
        self.register_buffer("x", x)
        self.register_buffer("proj", proj)
        self.penalized = cfg.method == "uniform" and cfg.interpolation == "penalized"
        if self.penalized:  # the spline's constants (the roughness band, the grid's basis)
            for name, value in zip(
                ("pen_q", "pen_e1", "pen_band"), penalized_constants(cfg), strict=True
            ):
                self.register_buffer(name, value)

    def forward(self, positions: Tensor, t: Tensor, n: Tensor):
        cfg = self.config
        pos, t, n, _, status = prepare_status(positions, t, n, cfg.min_samples)
        path = moving_path(pos, t, n, cfg)
        codes, _, _ = path_codes(status == 0, path, cfg, torch.finfo(pos.dtype).eps)
        status = torch.where(codes > 0, codes, status)
        if self.penalized:
            L, start, goal = path_ends(path, n)
            amp = amplitude_of(cfg.scaling, start, goal, L)
            consts = (self.pen_q, self.pen_e1, self.pen_band)
            w, _ = penalized_weights(path, n, L, goal, amp, cfg, consts, self.proj)
            return w, self._blocks(path, t, n, L, start, goal), status
        pt, clen, diffs, seg, s, L, start, goal = compacted_path(path, n)
        amp = amplitude_of(cfg.scaling, start, goal, L)
        if cfg.method == "uniform":
            w, _ = uniform_weights(pt, diffs, seg, s, clen, L, goal, amp, cfg, self.proj, TRACEABLE)
        else:
            w, _ = adaptive_weights(pt, clen, s, L, goal, amp, cfg, TRACEABLE)
        return w, self._blocks(path, t, n, L, start, goal), status

    def _blocks(self, path, t, n, L, start, goal) -> dict:
        blocks = {
            "length": L,
            "duration": path.duration,
            "start": start,
            "goal": goal,
            "displacement": goal - start,
        }
        if self.want_speed:
            blocks["speed"] = speed_weights(path.s_mov, t, n, L, self.config, TRACEABLE)
        return blocks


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
