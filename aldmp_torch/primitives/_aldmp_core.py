"""The AL-DMP fit of a prepared batch, branch-free: what the eager fit and the graph share.

:func:`~aldmp_torch.primitives.fit_aldmp` (its torch backend) and the ONNX feature graph
(:class:`~aldmp_torch.primitives.traceable.TraceableALDMP`) run these functions, in this order,
on a batch whose bad trajectories are already neutralised (``_batch.prepare_batch`` /
``traceable.prepare_status``):

1. :func:`moving_path`: chords, the pauses and thinning of eq. (18)'s moving samples, the
   duration, the pause time and the arc length ``s`` along the moving path;
2. :func:`path_codes`: the trajectories the fit cannot handle (no motion, start == goal under
   ``scaling="goal"``, too few moving samples), as problem codes; the eager fit turns them into
   reports and neutralises those trajectories, the graph returns the codes;
3. :func:`compacted_path`: the kept samples moved to the front, their chord parameter
   rescaled to ``L``;
4. :func:`uniform_weights` (the interpolants of ``method="uniform"``, eqs. 21-24) or
   :func:`adaptive_weights` (eq. 20), and :func:`speed_weights` (eqs. 19, 27-28);
   ``interpolation="penalized"`` skips step 3: :func:`path_ends` and :func:`penalized_weights`
   (the penalised least-squares spline through every moving sample).

Only shapes steer the control flow, so the functions trace; the linear solvers are an argument
(:data:`~._linalg.EAGER` or :data:`~._linalg.TRACEABLE`).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from ..problems import Problem
from ._batch import _gather_last, gather_time
from ._linalg import EAGER, Solvers, ridge_solve
from ._scaling import scaling_codes
from ._spline import bessel_tangents, spline_tangents
from .basis import basis_projection, design_matrix

__all__ = [
    "MovingPath",
    "chord_lengths",
    "moving_segments",
    "compact_time",
    "moving_path",
    "path_codes",
    "compacted_path",
    "uniform_projection",
    "project_targets",
    "project_uniform_targets",
    "forcing_targets",
    "uniform_weights",
    "adaptive_weights",
    "speed_weights",
    "path_ends",
    "penalized_constants",
    "penalized_weights",
]


def chord_lengths(diffs: Tensor) -> Tensor:
    """Euclidean norms over dim 1 of (B, d, K-1) chord vectors (faster than a strided norm)."""
    acc = diffs[:, 0] * diffs[:, 0]
    for j in range(1, diffs.shape[1]):
        acc = acc + diffs[:, j] * diffs[:, j]
    if acc.requires_grad:  # d sqrt(0) is infinite: zero chords (padding, pauses) get gradient 0
        tiny = torch.finfo(acc.dtype).tiny
        return torch.where(acc > 0, acc.clamp_min(tiny).sqrt(), torch.zeros_like(acc))
    return acc.sqrt()


def moving_segments(
    chords: Tensor, t: Tensor, lengths: Tensor, threshold: float, min_step: float = 0.0
):
    """Which samples the spatial fit keeps, and the time spent paused.

    A segment is stationary when its chord is shorter than ``threshold`` times the mean chord of
    its trajectory (pauses, the still ends of point-to-point movements); the sample it leads to
    is dropped. With ``min_step > 0`` the moving samples are also thinned to about one per
    ``min_step * L`` of arc length (the first sample in each such bin), so that densely sampled,
    slow stretches cannot amplify measurement noise in the second derivatives. The first and the
    last sample (``y0`` and ``g``) are always kept; the kept sample before the last is dropped
    when it is closer to it than the step. All tests are spatial, so re-timing a trajectory
    without moving its samples never changes which samples are kept.

    Returns
    -------
    keep : Tensor of bool, shape (B, K)
    n_moving : Tensor, shape (B,)
        Moving samples before thinning.
    duration, pause, total : Tensor, shape (B,)
        ``T``, the time in stationary segments, the chord length of all segments.
    s_mov : Tensor, shape (B, K)
        Arc length along the moving segments.
    """
    k = t.shape[1]
    dts = t[:, 1:] - t[:, :-1]
    idx = torch.arange(k, device=t.device).unsqueeze(0)
    pair = idx[:, 1:] < lengths.unsqueeze(1)
    chords = torch.where(pair, chords, torch.zeros_like(chords))
    duration = _gather_last(t, lengths) - t[:, 0]
    total = chords.sum(1)
    mean_chord = total / (lengths - 1).clamp_min(1).to(chords.dtype)
    moving = (chords > threshold * mean_chord.unsqueeze(1)) & pair
    keep = torch.cat([torch.ones_like(moving[:, :1]), moving], dim=1)
    pause = torch.where(pair & ~moving, dts, torch.zeros_like(dts)).sum(1)
    n_moving = keep.sum(1)
    s_mov = torch.cat(
        [torch.zeros_like(chords[:, :1]), torch.cumsum(torch.where(moving, chords, 0.0), 1)], 1
    )
    gap = threshold * mean_chord
    if min_step > 0:
        step = min_step * _gather_last(s_mov, lengths)
        # Bins are centred on multiples of the step: the ends (s = 0 and s = L, a multiple of
        # the step by construction) then never sit on a bin edge, where rounding would decide.
        bins = torch.floor(s_mov / step.clamp_min(torch.finfo(s_mov.dtype).tiny).unsqueeze(1) + 0.5)
        thin = torch.cat([torch.ones_like(keep[:, :1]), bins[:, 1:] != bins[:, :-1]], 1) & keep
        enough = thin.sum(1) >= 3
        keep = torch.where(enough.unsqueeze(1), thin, keep)
        gap = torch.where(enough, torch.maximum(gap, step), gap)
    last = (lengths - 1).clamp_min(0).unsqueeze(1)
    keep = keep | (idx == last)
    before = torch.where(keep & (idx < last), idx, torch.full_like(idx, -1)).amax(1, keepdim=True)
    close = (s_mov.gather(1, last) - s_mov.gather(1, before.clamp_min(0))) < gap.unsqueeze(1)
    drop = close & (before > 0) & (keep.sum(1, keepdim=True) > 3)
    keep = keep & ~((idx == before) & drop)
    return keep, n_moving, duration, pause, total, s_mov


def compact_time(keep: Tensor, lengths: Tensor, x: Tensor) -> Tensor:
    """Move kept samples (last dim of ``x``: time) to the front, pad with the last kept one.

    One gather of ``x``: the time index of each kept sample is scattered to its place first,
    integers of shape (B, K) rather than values of the shape of ``x``. ``keep`` holds at least
    one sample per row (the fits always keep the first).
    """
    b, k = keep.shape
    dest = torch.cumsum(keep, dim=1) - 1
    dest = torch.where(keep, dest, torch.full_like(dest, k))  # the dropped ones: slot k, cut off
    new_len = keep.sum(1, keepdim=True)
    ar = torch.arange(k, device=x.device)
    src = dest.new_zeros(b, k + 1).scatter_(1, dest, ar.expand(b, k))[:, :k]
    last = src.gather(1, (new_len - 1).clamp_min(0))
    src = torch.where(ar < new_len, src, last)
    return x.gather(-1, src.view(b, *([1] * (x.dim() - 2)), k).expand(x.shape))


class MovingPath(NamedTuple):
    """What :func:`moving_path` finds (shapes as in :func:`moving_segments`)."""

    pt: Tensor  # (B, d, K) the positions, time last
    chords: Tensor  # (B, K-1)
    keep: Tensor
    n_moving: Tensor
    duration: Tensor
    pause: Tensor
    total: Tensor
    s_mov: Tensor
    start: Tensor  # (B, d) first sample
    goal: Tensor  # (B, d) last sample


def moving_path(pos: Tensor, t: Tensor, n: Tensor, cfg) -> MovingPath:
    """Step 1: the moving samples of a prepared batch ``pos (B, K, d)``, ``t (B, K)``, ``n (B,)``.

    Works in a (B, d, K) layout: time last, so that gathers and the final projection are
    contiguous along time. The samples are thinned for the interpolants of the uniform method
    (``cfg.thinning_step``), not for eq. (20) nor the penalised spline.
    """
    pt = pos.transpose(1, 2)
    chords = chord_lengths(pt[:, :, 1:] - pt[:, :, :-1])
    thins = cfg.method == "uniform" and cfg.interpolation != "penalized"
    keep, n_moving, duration, pause, total, s_mov = moving_segments(
        chords, t, n, cfg.stationary_threshold, cfg.thinning_step if thins else 0.0
    )
    return MovingPath(
        pt, chords, keep, n_moving, duration, pause, total, s_mov, pos[:, 0], _gather_last(pos, n)
    )


def path_codes(ok: Tensor, path: MovingPath, cfg, eps: float):
    """Step 2: problem codes of the trajectories ``ok`` that the fit cannot handle.

    In this order: a path of zero length (:func:`~._scaling.scaling_codes`, the AL-DMP divides
    by L), start == goal in some dimension under ``scaling="goal"``, fewer than
    ``cfg.min_samples`` moving samples (:attr:`~Problem.FEW_MOVING`). ``eps``: the rounding of
    the dtype the data were given in.

    Returns
    -------
    codes : Tensor of int64, shape (B,)
    scale, coincide : Tensor
        As :func:`~._scaling.scaling_codes` returns them (for the reports).
    """
    codes, scale, coincide = scaling_codes(
        ok, path.total, path.start, path.goal, cfg.scaling, require_motion=True, eps=eps
    )
    few = ok & (codes == 0) & (path.n_moving < cfg.min_samples)
    codes = torch.where(few, int(Problem.FEW_MOVING), codes)
    return codes, scale, coincide


def compacted_path(path: MovingPath, n: Tensor):
    """Step 3: the kept samples at the front, their chord parameter and ``L`` (eq. 18).

    Returns
    -------
    pt : Tensor, shape (B, d, K)
        Kept samples, padded with the last one.
    clen : Tensor, shape (B,)
        Number of kept samples.
    diffs : Tensor, shape (B, d, K-1)
        Chord vectors ``y_{k+1} - y_k``.
    seg : Tensor, shape (B, K-1)
        Chord lengths (0 over the padding), rescaled so that they sum to ``L``.
    s : Tensor, shape (B, K)
        Their cumulative sum.
    L : Tensor, shape (B,)
        Length of the moving polyline through all samples.
    start, goal : Tensor, shape (B, d)
    """
    kept = path.keep & (torch.arange(path.keep.shape[1], device=n.device) < n.unsqueeze(1))
    clen = kept.sum(1)
    pt = compact_time(kept, n, path.pt)
    diffs = pt[:, :, 1:] - pt[:, :, :-1]
    seg = chord_lengths(diffs)
    pair = torch.arange(1, pt.shape[2], device=pt.device) < clen.unsqueeze(1)
    seg = torch.where(pair, seg, torch.zeros_like(seg))
    s = torch.cat([torch.zeros_like(seg[:, :1]), torch.cumsum(seg, dim=1)], dim=1)
    # L (eq. 18) is the length of the moving polyline through all samples; the kept samples'
    # chord parameter is rescaled to it (thinning shortens the polyline by a tiny fraction).
    L = _gather_last(path.s_mov, n)
    rescale = L / _gather_last(s, clen).clamp_min(torch.finfo(s.dtype).tiny)
    s = s * rescale.unsqueeze(1)
    seg = seg * rescale.unsqueeze(1)
    start = pt[:, :, 0]
    last = (clen - 1).clamp_min(0).view(-1, 1, 1).expand(-1, pt.shape[1], 1)
    goal = pt.gather(2, last).squeeze(2)
    return pt, clen, diffs, seg, s, L, start, goal


def uniform_projection(cfg, dtype: torch.dtype, device=None) -> tuple[Tensor, Tensor, Tensor]:
    """The grid shared by the whole batch, eqs. (21)-(24): ``u`` (J,) uniform in ``s / L``, its
    phase ``x = exp(-alpha_x u)`` and the projection ``P / x`` (J, N) (the ``1 / x_k`` of
    eq. 23 folded in), in ``dtype``. Also the DMP kernel's projection (same grid, same basis)."""
    u = torch.linspace(0.0, 1.0, cfg.resample_size, dtype=torch.float64, device=device).to(dtype)
    x = torch.exp(-cfg.alpha_x * u)  # eq. (24), shared by the whole batch
    proj = basis_projection(cfg.basis, x, cfg.n_basis, cfg.regularization, **cfg.basis_options)
    return u, x, proj / x.unsqueeze(1)


def project_targets(f: Tensor, goal: Tensor, amp: Tensor, proj: Tensor, cfg) -> Tensor:
    """Weights (B, d, N) from forcing targets on the shared uniform grid, eqs. (21)-(24).

    ``f`` (B, d, J) holds ``L^2 y'' + a_z L y' + a_z b_z y`` at ``s / L = u_k``; the constant
    ``- a_z b_z g`` of eq. (23) and the division by ``amp x_k`` are folded into the projection
    ``proj`` (:func:`uniform_projection`).
    """
    b, d, n_out = f.shape
    w = (f.reshape(b * d, n_out) @ proj).reshape(b, d, -1)
    w = w - (cfg.alpha_z * cfg.beta) * goal.unsqueeze(-1) * proj.sum(0)
    return w / amp.unsqueeze(-1)


def project_uniform_targets(f: Tensor, goal: Tensor, amp: Tensor, cfg) -> Tensor:
    """:func:`project_targets` with the projection of :func:`uniform_projection` (the kernels'
    targets; any config with the fields of the forcing term, ALDMPConfig or DMPConfig)."""
    return project_targets(f, goal, amp, uniform_projection(cfg, f.dtype, f.device)[2], cfg)


def uniform_weights(
    pt, diffs, seg, s, clen, L, goal, amp, cfg, proj: Tensor, solvers: Solvers = EAGER
):
    """Step 4, ``method="uniform"``: weights from a cubic interpolant over arc length,
    resampled uniformly in ``s / L``.

    The interpolant is the C2 cubic spline through the samples over their chord-length parameter
    (``interpolation="spline"``) or the C1 Hermite spline with Bessel tangents (``"hermite"``).
    Its value and first two arc-length derivatives at the resampled points are linear in the
    sample, the chord and the two knot tangents around each point, so the forcing targets of
    eq. (23) are assembled from per-point scalar coefficients, and all trajectories share the phase
    grid (eq. 24) and the projection of eqs. (21)-(22).

    Parameters
    ----------
    pt, diffs, seg, s, clen, L, goal : Tensor
        From :func:`compacted_path`.
    amp : Tensor, shape (B, d)
        The forcing-term scaling (:func:`~._scaling.amplitude_of`).
    proj : Tensor, shape (J, N)
        From :func:`uniform_projection`.

    Returns
    -------
    weights : Tensor, shape (B, d, N)
    z0 : Tensor, shape (B, d)
        ``L y'(0)``.
    """
    b, d, k = pt.shape
    dtype, device = pt.dtype, pt.device
    n_out = proj.shape[0]
    hseg = seg.clamp_min(torch.finfo(dtype).tiny)
    if cfg.interpolation == "spline":
        tangents = spline_tangents(diffs, hseg, clen, solvers.tridiagonal)
    else:
        tangents = bessel_tangents(diffs, hseg, clen)
    # The position of each target inside its segment, (target - s0) / h0, is computed in
    # float64: for float32 input it would otherwise lose most of its digits on short segments.
    f64 = torch.float64
    s, L_in, L = s.to(f64), L, L.to(f64)
    u = torch.linspace(0.0, 1.0, n_out, dtype=f64, device=device)
    targets = u.unsqueeze(0) * L.unsqueeze(1)
    hi = (clen - 2).clamp_min(0).unsqueeze(1)
    idx = torch.searchsorted(s, targets, right=True) - 1
    idx = torch.minimum(idx.clamp_min(0), hi)  # segment [idx, idx + 1] holds each target
    h0 = hseg.gather(1, idx)
    h0_64 = h0.to(f64)
    tau = ((targets - s.gather(1, idx)) / h0_64).clamp_(0.0, 1.0).to(dtype)
    # Hermite form: y = y0 + h01 D0 + h10 h0 m0 + h11 h0 m1 and its derivatives in s, and
    # f = L^2 y'' + a_z L y' + a_z b_z y - a_z b_z g   (eq. 23 before the division) as scalar
    # weights of y0, D0, m0 and m1. The products that recur (3 t^2, 6 t, r0 = L / h0) are formed
    # once and the sums accumulate in place: the same operations, in the same order, as
    # h01 = -2 t^3 + 3 t^2, h10 = t^3 - 2 t^2 + t, h11 = t^3 - t^2, their derivatives
    # dh01 = -6 t^2 + 6 t, dh10 = 3 t^2 - 4 t + 1, dh11 = 3 t^2 - 2 t, d2h01 = -12 t + 6,
    # d2h10 = 6 t - 4, d2h11 = 6 t - 2, and c_d = r0 r0 d2h01 + a_z r0 dh01 + a_z b_z h01,
    # c_m = L (r0 d2h + a_z dh) + a_z b_z h h0.
    az, ab = cfg.alpha_z, cfg.alpha_z * cfg.beta
    Lc = L_in.unsqueeze(1)
    r0 = Lc / h0
    t2 = tau * tau
    t3 = t2 * tau
    t2x3, tx6 = 3 * t2, 6 * tau
    h01 = (-2 * t3).add_(t2x3)
    h10 = (t3 - 2 * t2).add_(tau)
    h11 = t3.sub_(t2)
    dh01 = (-6 * t2).add_(tx6)
    dh10 = (t2x3 - 4 * tau).add_(1)
    dh11 = t2x3.sub_(2 * tau)
    d2h01 = (-12 * tau).add_(6)
    d2h10, d2h11 = tx6 - 4, tx6.sub_(2)
    c_d = (r0 * r0).mul_(d2h01).add_((az * r0).mul_(dh01)).add_(h01.mul_(ab))
    c_m0 = (r0 * d2h10).add_(dh10.mul_(az)).mul_(Lc).add_(h10.mul_(ab).mul_(h0))
    c_m1 = d2h11.mul_(r0).add_(dh11.mul_(az)).mul_(Lc).add_(h11.mul_(ab).mul_(h0))
    # Accumulated in place into fresh gathers (the same products and sums, fewer temporaries).
    gi = idx.unsqueeze(1).expand(b, d, n_out)
    f = pt.gather(2, gi).mul_(ab)
    f += diffs.gather(2, gi).mul_(c_d.unsqueeze(1))
    f += tangents.gather(2, gi).mul_(c_m0.unsqueeze(1))
    f += tangents.gather(2, (idx + 1).unsqueeze(1).expand(b, d, n_out)).mul_(c_m1.unsqueeze(1))
    return project_targets(f, goal, amp, proj, cfg), L_in.unsqueeze(-1) * tangents[:, :, 0]


def forcing_targets(y, dy, d2y, L, goal, amp, x, cfg) -> Tensor:
    """Right-hand side of eq. (23): ``(L^2 y'' - a_z (b_z (g - y) - L y')) / (amp x)``."""
    Lb = L.view(-1, 1, 1)
    f = Lb * Lb * d2y - cfg.alpha_z * (cfg.beta * (goal.unsqueeze(1) - y) - Lb * dy)
    return f / (amp.unsqueeze(1) * x.unsqueeze(-1))


def adaptive_weights(pt, clen, s, L, goal, amp, cfg, solvers: Solvers = EAGER):
    """Step 4, ``method="adaptive"``: eq. (20)'s differences at the kept samples and a ridge
    least-squares solve per trajectory (eqs. 21-22). Arguments from :func:`compacted_path`.

    Returns
    -------
    weights : Tensor, shape (B, d, N)
    z0 : Tensor, shape (B, d)
    """
    cpos = pt.transpose(1, 2)
    b, k, d = cpos.shape
    ks = torch.arange(k, device=cpos.device).unsqueeze(0).expand(b, k)
    mask = ks < clen.unsqueeze(1)
    delta = cfg.delta * L.unsqueeze(1)
    s_search = torch.where(mask, s, torch.full_like(s, float("inf"))).contiguous()
    fwd = torch.searchsorted(s_search, (s + delta).contiguous(), right=False)
    bwd = torch.searchsorted(s_search, (s - delta).contiguous(), right=True) - 1
    fwd_ok = fwd < clen.unsqueeze(1)
    bwd_ok = bwd >= 0
    use_fwd = fwd_ok & (~bwd_ok | ((fwd - ks) <= (ks - bwd)))
    j = torch.where(use_fwd, fwd, bwd.clamp_min(0))
    j = torch.where(fwd_ok | bwd_ok, j, torch.where(ks + 1 < clen.unsqueeze(1), ks + 1, ks - 1))
    j = j.clamp(0, k - 1)
    ds = gather_time(s, j) - s  # signed arc-length step of eq. (20)
    ds = torch.where(ds.abs() > 0, ds, torch.ones_like(ds))
    dy = (gather_time(cpos, j) - cpos) / ds.unsqueeze(-1)
    d2y = (gather_time(dy, j) - dy) / ds.unsqueeze(-1)
    x = torch.exp(-cfg.alpha_x * (s / L.unsqueeze(1)))  # eq. (24)
    f = forcing_targets(cpos, dy, d2y, L, goal, amp, x, cfg)
    design = design_matrix(cfg.basis, x, cfg.n_basis, **cfg.basis_options)  # (B, K, N), eq. (22)
    w = ridge_solve(design, f, mask, cfg.regularization, solvers.spd)
    return w, L.unsqueeze(-1) * dy[:, 0]


def speed_weights(s, ct, clen, L, cfg, solvers: Solvers = EAGER) -> Tensor:
    """Speed weights ``v`` by eq. (28) at the measurement times, shape (B, M).

    As in the paper the regression runs over the samples in time, which puts more weight on the
    slow parts of the movement than a grid uniform in arc length would; the phase of each sample
    is that of its arc length (eq. 24) and its speed the forward difference of eq. (19).
    ``s``: the arc length along the moving path (:attr:`MovingPath.s_mov`), ``ct`` the
    timestamps, ``clen`` the lengths of the (uncompacted) batch.
    """
    b, k = s.shape
    ar = torch.arange(k, device=s.device).unsqueeze(0)
    mask = ar < clen.unsqueeze(1)
    x = torch.exp(-cfg.alpha_x * s / L.unsqueeze(1))
    seg_speed = (s[:, 1:] - s[:, :-1]) / (ct[:, 1:] - ct[:, :-1]).clamp_min(1e-300)
    seg_idx = torch.minimum(ar.expand(b, k), (clen - 2).clamp_min(0).unsqueeze(1))
    speed = seg_speed.gather(1, seg_idx)  # eq. (19); the last sample repeats the last segment
    design = design_matrix(cfg.basis, x, cfg.n_speed_basis, **cfg.basis_options)
    target = ((speed - 1.0) / x).unsqueeze(-1)
    return ridge_solve(design, target, mask, cfg.regularization, solvers.spd)[:, 0]


def path_ends(path: MovingPath, n: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """``L`` (eq. 18, the moving path), start ``y0`` and goal ``g`` without compaction (the
    penalised spline uses every sample)."""
    return _gather_last(path.s_mov, n), path.start, path.goal


def penalized_constants(cfg, device=None) -> tuple[Tensor, Tensor, Tensor]:
    """What the penalised spline fit shares across the batch (float64): ``q`` (J, M + 3), the
    map from coefficients to ``y_pp + a_z y_p + a_z b_z y`` at the grid ``u``, the row ``e1_0``
    (M + 3,) giving ``y_p(0)``, and the penalty band (:func:`~._smoothing_spline.penalty_band`)."""
    from ._smoothing_spline import basis_matrices, penalty_band

    m = cfg.intervals
    u = torch.linspace(0.0, 1.0, cfg.resample_size, dtype=torch.float64, device=device)
    e0, e1, e2 = basis_matrices(u, m)
    q = e2 + cfg.alpha_z * e1 + (cfg.alpha_z * cfg.beta) * e0
    return q, e1[0], penalty_band(m, cfg.spline_bandwidth**4, device)


def penalized_weights(
    path: MovingPath,
    n: Tensor,
    L: Tensor,
    goal: Tensor,
    amp: Tensor,
    cfg,
    constants=None,
    proj: Tensor | None = None,
):
    """Step 4, ``interpolation="penalized"``: weights from the penalised least-squares spline
    over ``p = s / L`` (all samples).

    Every valid sample is used at the arc length of the moving path, with the quadrature weight
    ``(c_{k-1} + c_k) / 2`` of its two chords (pauses weigh almost nothing); see
    :mod:`._smoothing_spline`. ``f = y_pp + a_z y_p + a_z b_z y`` on the uniform grid in ``p``,
    where ``y_p = L y'`` and ``y_pp = L^2 y''``, then the projection of eqs. (21)-(24).
    ``constants``: :func:`penalized_constants`, ``proj``: that of :func:`uniform_projection`
    (each computed here when None; the feature graph passes both, as constants of its module).

    Returns
    -------
    weights : Tensor, shape (B, d, N)
    z0 : Tensor, shape (B, d)
    """
    from ._smoothing_spline import fit_penalized_spline

    pos = path.pt.transpose(1, 2)
    b, k, d = pos.shape
    f64 = torch.float64
    q, e1_0, band = constants if constants is not None else penalized_constants(cfg, pos.device)
    pair = torch.arange(1, k, device=pos.device).unsqueeze(0) < n.unsqueeze(1)
    c = torch.where(pair, path.chords, torch.zeros_like(path.chords)).to(f64)
    zero = torch.zeros_like(c[:, :1])
    omega = 0.5 * (torch.cat([zero, c], 1) + torch.cat([c, zero], 1))
    p = path.s_mov.to(f64) / L.to(f64).clamp_min(torch.finfo(f64).tiny).unsqueeze(1)
    coef = fit_penalized_spline(pos, p, omega, cfg.intervals, cfg.spline_bandwidth**4, band)
    f = torch.einsum("jc,bcd->bdj", q, coef).to(pos.dtype)
    z0 = (e1_0 @ coef).to(pos.dtype)  # y_p(0) = L y'(0)
    if proj is None:
        return project_uniform_targets(f, goal, amp, cfg), z0
    return project_targets(f, goal, amp, proj, cfg), z0
