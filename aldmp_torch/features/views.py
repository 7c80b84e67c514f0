"""Views of multi-joint trajectories and arc-length reparametrisation, speed invariant by construction.

A *view* picks joints of a multi-joint trajectory ``(T, J * joint_dim)`` (joints side by side,
``joint_dim`` coordinates each, e.g. 20 Kinect joints x 3 = 60 columns), optionally expresses them
in body-centred coordinates, and resamples the result at ``n_samples`` points uniform in its own
arc length (the chord length of the polyline through the samples, the same length as
:func:`aldmp_torch.primitives.arc_length`). The output depends on the path only, not on how fast
it was travelled: any time-series classifier fed with it (MiniRocket, DTW 1-NN, a 1-D CNN) becomes
speed invariant.

Body-centred coordinates need no skeleton layout: the reference is the per-frame centroid of the
joints (``centre="centroid"``) or one chosen joint (``centre=<joint index>``); ``scale=True``
divides by the body size (root mean square distance of the joints from the reference, averaged
over the frames of the trajectory), ``keep_root=True`` appends the reference's own path (3 more
columns) so that the motion of the whole body is not lost.

Positions or unit tangents
--------------------------
``output="position"`` (default) gives the resampled path itself; ``output="tangent"`` gives its
unit tangent ``dx/ds`` (the direction of travel along the arc length) at the same number of
samples: the path is resampled at ``n_samples + 1`` points and every step is divided by its own
length. Tangents are invariant to re-timing like the positions, and also to where the path is
and how large it is; on MSR Action3D an ensemble of position and tangent views was 2 points
more accurate in subject-grouped cross-validation on the training subjects than positions alone
(issue 12, ``scripts/select_recognizer.py``).

Arc length in joint space versus per joint
------------------------------------------
``arc_length="joint"`` (default) uses one arc length for the whole view: the length of the path
in the ``J * joint_dim`` dimensional joint space, so all joints are resampled at the same instants
and their synchrony is kept. ``arc_length="per_joint"`` resamples every joint by its own arc
length: each joint's path is then invariant to its own timing, but the joints lose their common
clock (a joint that stands still is spread over its few moving samples). On MSR Action3D the
per-joint variant was no better (issue 12), so the joint-space arc length is the default.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted

from ..errors import ConfigError, InvalidTrajectoryError, ShapeError, TrajectoryProblem
from ..primitives import kernel_jit
from ._convert import to_padded_batch
from .registry import register_feature

__all__ = [
    "ARC_LENGTH_MODES",
    "VIEW_OUTPUTS",
    "ArcLengthResampler",
    "PackedTrajectories",
    "arc_length_resample",
    "body_centred",
    "most_moving_joints",
    "pack_trajectories",
    "select_joints",
    "trajectory_list",
    "unit_tangents",
]

#: Values of ``arc_length`` (see the module docstring).
ARC_LENGTH_MODES = ("joint", "per_joint")
#: Values of ``output`` (see the module docstring).
VIEW_OUTPUTS = ("position", "tangent")
_CENTRES = ("centroid",)


def trajectory_list(X: Any) -> list[np.ndarray]:
    """Float64 numpy trajectories ``(T_i, d)`` from any accepted input (list, (n, T, d), set).

    Uses the project's one input adapter (:func:`aldmp_torch.features.to_padded_batch`) and cuts
    the padding off again.
    """
    if hasattr(X, "positions") and hasattr(X, "to_padded"):
        return [np.asarray(p, dtype=np.float64) for p in X.positions]
    if isinstance(X, PackedTrajectories):
        return list(X)
    pos, _, lengths = to_padded_batch(X, dtype=torch.float64)
    arr = pos.numpy()
    if lengths is None:
        return list(arr)
    return [arr[i, : int(n)] for i, n in enumerate(lengths.tolist())]


class PackedTrajectories(Sequence):
    """Trajectories stored one after another, converted and checked once.

    ``rows`` (N, d) float64 holds trajectory ``i`` in rows ``offsets[i]:offsets[i + 1]``;
    ``finite`` says whether every value is finite. An ensemble of arc-length views builds it once
    and hands it to each view (:func:`pack_trajectories`): :meth:`ArcLengthResampler.transform`
    then skips its own conversion, copy and check. Anything else sees a sequence of ``(T_i, d)``
    arrays (views into ``rows``).
    """

    def __init__(self, rows: np.ndarray, lengths: np.ndarray):
        self.rows = rows
        self.lengths = lengths
        self.offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
        self.finite = bool(lengths.all() and np.isfinite(rows).all())

    def __len__(self) -> int:
        return int(self.lengths.shape[0])

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        i = range(len(self))[i]
        return self.rows[self.offsets[i] : self.offsets[i + 1]]


def pack_trajectories(X: Any) -> PackedTrajectories | None:
    """:class:`PackedTrajectories` of any accepted input, or None when the trajectories do not
    share one dimension (the caller then passes ``X`` on, and each view reports the problem)."""
    if isinstance(X, PackedTrajectories):
        return X
    try:
        trajectories = trajectory_list(X)
    except ShapeError:
        return None
    if not trajectories or any(x.ndim != 2 for x in trajectories):
        return None
    if len({x.shape[1] for x in trajectories}) != 1:
        return None
    lengths = np.asarray([x.shape[0] for x in trajectories], dtype=np.int64)
    return PackedTrajectories(np.concatenate(trajectories, axis=0), lengths)


def _n_joints(d: int, joint_dim: int) -> int:
    if joint_dim < 1 or d % joint_dim:
        raise ShapeError(
            f"trajectories have {d} dimensions, not a multiple of joint_dim={joint_dim}; set "
            "joint_dim to the number of coordinates of one joint (3 for 3-D skeletons)"
        )
    return d // joint_dim


def select_joints(x: np.ndarray, joints: Sequence[int], joint_dim: int = 3) -> np.ndarray:
    """Columns of ``joints`` (0-based joint indices), shape ``(..., T, len(joints) * joint_dim)``."""
    n = _n_joints(x.shape[-1], joint_dim)
    bad = [j for j in joints if not 0 <= int(j) < n]
    if bad:
        raise ConfigError(
            f"joints {bad} are out of range for {n} joints of {joint_dim} coordinates"
        )
    cols = [int(j) * joint_dim + k for j in joints for k in range(joint_dim)]
    return x[..., cols]


def body_centred(
    x: np.ndarray,
    joint_dim: int = 3,
    *,
    centre: str | int = "centroid",
    scale: bool = False,
    keep_root: bool = False,
    lengths: np.ndarray | None = None,
) -> np.ndarray:
    """Joints relative to a per-frame reference, without any skeleton layout.

    Parameters
    ----------
    x : ndarray, shape (T, J * joint_dim)
    joint_dim : int
        Coordinates of one joint.
    centre : "centroid" or int
        Reference of every frame: the mean of the ``J`` joints, or joint ``centre`` (0-based).
    scale : bool
        Divide the centred coordinates by the body size: the root mean square distance of the
        joints from the reference, averaged over the frames (one number per trajectory).
    keep_root : bool
        Append the reference's path (``joint_dim`` columns, not scaled) after the joints.
    lengths : ndarray of int, optional
        ``x`` holds several trajectories one after another (rows), of these lengths: the body
        size is then one number per trajectory. Default: ``x`` is one trajectory.

    Returns
    -------
    ndarray, shape (T, J * joint_dim) or (T, (J + 1) * joint_dim) with ``keep_root``
    """
    n = _n_joints(x.shape[1], joint_dim)
    joints = x.reshape(x.shape[0], n, joint_dim)
    if isinstance(centre, str):
        if centre not in _CENTRES:
            raise ConfigError(f"centre must be 'centroid' or a joint index, got {centre!r}")
        root = joints.mean(axis=1)
    else:
        if not 0 <= int(centre) < n:
            raise ConfigError(f"centre joint {centre} is out of range for {n} joints")
        root = joints[:, int(centre)]
    rel = joints - root[:, None, :]
    if scale:
        per_frame = (rel**2).sum(axis=2).mean(axis=1)  # (T,)
        counts = np.asarray([x.shape[0]] if lengths is None else lengths, dtype=np.int64)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        size = np.sqrt(np.add.reduceat(per_frame, starts) / counts) if x.shape[0] else counts
        size = np.repeat(np.where(size > 0, size, 1.0), counts)
        rel = rel / size[:, None, None]
    out = rel.reshape(x.shape[0], -1)
    return np.concatenate([out, root], axis=1) if keep_root else out


def most_moving_joints(
    trajectories: Sequence[np.ndarray], k: int, joint_dim: int = 3, *, centred: bool = False
) -> list[int]:
    """The ``k`` joints with the longest mean path (optionally relative to the centroid).

    A layout-free way to find the acting hand or the extremities of a skeleton from training
    data: on MSR Action3D the most moving joint is joint 12, the acting hand.

    Returns
    -------
    list of int, the joints in decreasing order of mean path length
    """
    totals = None
    for x in trajectories:
        n = _n_joints(x.shape[1], joint_dim)
        if centred:
            x = body_centred(x, joint_dim)
        steps = np.diff(x.reshape(x.shape[0], n, joint_dim), axis=0)
        length = np.linalg.norm(steps, axis=2).sum(axis=0)
        totals = length if totals is None else totals + length
    if totals is None:
        raise ShapeError("no trajectories to rank the joints on")
    order = np.argsort(-totals, kind="stable")
    return [int(j) for j in order[: max(1, int(k))]]


def arc_length_resample(
    x: np.ndarray, n_samples: int, *, arc_length: str = "joint", joint_dim: int = 3
) -> np.ndarray:
    """Resample one trajectory at ``n_samples`` points uniform in its own arc length.

    Linear interpolation of the samples at ``s_j = j L / (n_samples - 1)``, where ``s`` is the
    chord arc length of the polyline (eqs. 5-7 with the chord rule) and ``L`` its total; samples
    that do not move (zero chord) are merged. A trajectory that never moves is returned as its
    first sample repeated.

    Parameters
    ----------
    x : ndarray, shape (T, d), T >= 1
    n_samples : int, >= 2
    arc_length : {"joint", "per_joint"}
        One arc length in the ``d``-dimensional space, or one per block of ``joint_dim``
        columns (see the module docstring).
    joint_dim : int
        Block size for ``"per_joint"``.

    Returns
    -------
    ndarray, shape (n_samples, d)
    """
    if arc_length not in ARC_LENGTH_MODES:
        raise ConfigError(f"arc_length must be one of {ARC_LENGTH_MODES}, got {arc_length!r}")
    if arc_length == "per_joint":
        n = _n_joints(x.shape[1], joint_dim)
        blocks = [
            arc_length_resample(x[:, j * joint_dim : (j + 1) * joint_dim], n_samples)
            for j in range(n)
        ]
        return np.concatenate(blocks, axis=1)
    chords = np.linalg.norm(np.diff(x, axis=0), axis=1)
    moving = np.concatenate([[True], chords > 0])
    s = np.concatenate([[0.0], np.cumsum(chords)])[moving]
    pts = x[moving]
    if s.shape[0] < 2 or s[-1] <= 0:
        return np.repeat(x[:1], n_samples, axis=0)
    target = np.linspace(0.0, s[-1], n_samples)
    idx = np.clip(np.searchsorted(s, target, side="right") - 1, 0, s.shape[0] - 2)
    w = ((target - s[idx]) / (s[idx + 1] - s[idx]))[:, None]
    return pts[idx] * (1.0 - w) + pts[idx + 1] * w


def unit_tangents(path: np.ndarray, block: int | None = None) -> np.ndarray:
    """Unit tangents of a polyline: every step divided by its length (0 for a step of length 0).

    Parameters
    ----------
    path : ndarray, shape (..., n + 1, d)
        A path resampled uniformly in arc length (:func:`arc_length_resample`), or a batch.
    block : int, optional
        Normalise every block of ``block`` columns on its own (the per-joint arc length);
        default: the whole row.

    Returns
    -------
    ndarray, shape (..., n, d)
        ``dx/ds`` at the ``n`` steps: unit rows (or unit blocks).
    """
    steps = np.diff(path, axis=-2)
    if block is None or block >= steps.shape[-1]:
        norm = np.linalg.norm(steps, axis=-1, keepdims=True)
    else:
        shaped = steps.reshape(*steps.shape[:-1], -1, block)
        norm = np.repeat(np.linalg.norm(shaped, axis=-1), block, axis=-1)
    return steps / np.where(norm > 0, norm, 1.0)


def _resample_into_py(values, lo, count, n_samples, dst) -> None:
    """``dst`` (n_samples, d) = :func:`arc_length_resample` of ``values[lo : lo + count]``.

    The chord arc length, the last sample at or before every target (samples that do not move
    add nothing), linear interpolation; a path that never moves is its first sample repeated.
    """
    d = values.shape[1]
    s = np.zeros(max(count, 1))
    for t in range(1, count):
        acc = 0.0
        for k in range(d):
            step = values[lo + t, k] - values[lo + t - 1, k]
            acc += step * step
        s[t] = s[t - 1] + np.sqrt(acc)
    total = s[count - 1] if count > 0 else 0.0
    if count < 2 or total <= 0.0:
        for j in range(n_samples):
            for k in range(d):
                dst[j, k] = values[lo, k]
        return
    i = 0
    for j in range(n_samples):
        target = total if j == n_samples - 1 else total * (j / (n_samples - 1))
        while i < count - 2 and s[i + 1] <= target:
            i += 1
        span = s[i + 1] - s[i]
        w = (target - s[i]) / span if span > 0.0 else 0.0
        for k in range(d):
            dst[j, k] = values[lo + i, k] * (1.0 - w) + values[lo + i + 1, k] * w


_resample_into = kernel_jit(_resample_into_py)


def _resample_rows_py(
    values: np.ndarray, offsets: np.ndarray, n_samples: int, out: np.ndarray
) -> None:
    """:func:`arc_length_resample` of trajectories stored one after another (numba kernel).

    ``values`` (N, d): the rows of every trajectory, trajectory ``b`` in rows
    ``offsets[b]:offsets[b + 1]``; ``out`` (B, n_samples, d) receives the paths.
    ``tests/test_views.py`` checks it against :func:`arc_length_resample`.
    """
    for b in range(offsets.shape[0] - 1):
        _resample_into(values, offsets[b], offsets[b + 1] - offsets[b], n_samples, out[b])


_resample_rows_kernel = kernel_jit(_resample_rows_py)


def _resample_rows(values: np.ndarray, offsets: np.ndarray, n_samples: int) -> np.ndarray:
    out = np.empty((offsets.shape[0] - 1, n_samples, values.shape[1]))
    _resample_rows_kernel(
        np.ascontiguousarray(values, dtype=np.float64), offsets, int(n_samples), out
    )
    return out


def _view_paths_py(values, offsets, cols, centre, n_joints, jd, keep_root, tangent, start, out):
    """The whole transform of :class:`ArcLengthResampler` in one pass (joint arc length, no
    body-size scale): the view of each trajectory, resampled, as positions or unit tangents.

    ``values`` (N, J * jd): every trajectory's rows, trajectory ``b`` in rows
    ``offsets[b]:offsets[b + 1]``; ``cols``: the input columns of the view's joints;
    ``centre``: -2 none, -1 the centroid of the ``n_joints`` joints, else the reference joint;
    ``keep_root``: append the reference; ``out`` (B, n_out, d_view): ``n_out`` positions
    (minus the first one when ``start``) or ``n_out`` unit tangents of ``n_out + 1`` resampled
    points (``tangent``). The same arithmetic as :func:`body_centred` (the centroid is the sum
    of the joints in order divided by their number, as numpy's mean), :func:`select_joints`,
    :func:`arc_length_resample` and :func:`unit_tangents` (whose norm numpy may sum in another
    order: within an ulp); ``tests/test_views.py`` checks it against them.
    """
    n_out, dv = out.shape[1], out.shape[2]
    m = n_out + 1 if tangent else n_out
    n_cols = cols.shape[0]
    longest = 1
    for b in range(offsets.shape[0] - 1):
        longest = max(longest, offsets[b + 1] - offsets[b])
    view = np.empty((longest, dv))
    path = np.empty((m, dv))
    root = np.zeros(jd)
    for b in range(offsets.shape[0] - 1):
        lo = offsets[b]
        count = offsets[b + 1] - lo
        for t in range(count):
            row = lo + t
            if centre == -1:
                for k in range(jd):
                    acc = 0.0
                    for q in range(n_joints):
                        acc += values[row, q * jd + k]
                    root[k] = acc / n_joints
            elif centre >= 0:
                for k in range(jd):
                    root[k] = values[row, centre * jd + k]
            for q in range(n_cols):
                col = cols[q]
                value = values[row, col]
                view[t, q] = value - root[col % jd] if centre != -2 else value
            if keep_root:
                for k in range(jd):
                    view[t, n_cols + k] = root[k]
        _resample_into(view, 0, count, m, path)
        if tangent:
            for j in range(n_out):
                acc = 0.0
                for k in range(dv):
                    step = path[j + 1, k] - path[j, k]
                    acc += step * step
                norm = np.sqrt(acc)
                if not norm > 0.0:
                    norm = 1.0
                for k in range(dv):
                    out[b, j, k] = (path[j + 1, k] - path[j, k]) / norm
        else:
            for j in range(n_out):
                for k in range(dv):
                    out[b, j, k] = path[j, k] - path[0, k] if start else path[j, k]


_view_paths = kernel_jit(_view_paths_py)


@register_feature
class ArcLengthResampler(TransformerMixin, BaseEstimator):
    """A view of each trajectory resampled uniformly in arc length (speed invariant).

    Parameters
    ----------
    n_samples : int, default=64
        Samples of every output path.
    joints : None, sequence of int, or int, default=None
        Joints of the view (0-based, blocks of ``joint_dim`` columns): None for all, a list of
        indices, or an int ``k`` for the ``k`` joints (all of them if there are fewer) with the
        longest mean path in the training data (found in ``fit``; relative to the centroid when ``centre`` is set), a
        layout-free choice of the acting hand (``k=1``) or the extremities.
    joint_dim : int, default=3
        Coordinates of one joint. Trajectories whose dimension is not a multiple of it are one
        joint of all their dimensions (e.g. 2-D handwriting).
    centre : None, "centroid" or int, default=None
        Body-centred coordinates (see :func:`body_centred`); the reference is computed from all
        joints of the input before the view's joints are picked.
    scale : bool, default=False
        Divide body-centred coordinates by the body size.
    keep_root : bool, default=False
        Append the reference's path to the view (needs ``centre``).
    arc_length : {"joint", "per_joint"}, default="joint"
        One arc length over the view's joint space, or one per joint.
    normalize : {"none", "start"}, default="start"
        ``"start"`` translates every output path to start at the origin (positions only).
    output : {"position", "tangent"}, default="position"
        The resampled path, or its unit tangent ``dx/ds`` at ``n_samples`` points (see the
        module docstring; per joint with ``arc_length="per_joint"``).
    flatten : bool, default=False
        Return ``(n, n_samples * d_view)`` rows (sample-major) for feature-vector classifiers
        instead of the ``(n, n_samples, d_view)`` panel time-series classifiers take.

    Attributes
    ----------
    n_dims_ : int
        Input dimension.
    joints_ : list of int
        Joints of the view.
    n_dims_out_ : int
        Columns of one output sample.
    """

    def __init__(
        self,
        n_samples: int = 64,
        joints: Sequence[int] | int | None = None,
        joint_dim: int = 3,
        centre: str | int | None = None,
        scale: bool = False,
        keep_root: bool = False,
        arc_length: str = "joint",
        normalize: str = "start",
        flatten: bool = False,
        output: str = "position",
    ):
        self.n_samples = n_samples
        self.joints = joints
        self.joint_dim = joint_dim
        self.centre = centre
        self.scale = scale
        self.keep_root = keep_root
        self.arc_length = arc_length
        self.normalize = normalize
        self.flatten = flatten
        self.output = output

    def _check(self) -> None:
        if isinstance(self.n_samples, bool) or not isinstance(self.n_samples, int | np.integer):
            raise ConfigError(f"n_samples must be an integer >= 2, got {self.n_samples!r}")
        if self.n_samples < 2:
            raise ConfigError(f"n_samples must be an integer >= 2, got {self.n_samples!r}")
        if self.arc_length not in ARC_LENGTH_MODES:
            raise ConfigError(
                f"arc_length must be one of {ARC_LENGTH_MODES}, got {self.arc_length!r}"
            )
        if self.normalize not in ("none", "start"):
            raise ConfigError(f"normalize must be 'none' or 'start', got {self.normalize!r}")
        if self.output not in VIEW_OUTPUTS:
            raise ConfigError(f"output must be one of {VIEW_OUTPUTS}, got {self.output!r}")
        if self.keep_root and self.centre is None:
            raise ConfigError("keep_root=True needs a centre ('centroid' or a joint index)")

    def _joint_dim(self, d: int) -> int:
        jd = int(self.joint_dim)
        return jd if jd >= 1 and d % jd == 0 else d

    def fit(self, X, y=None):
        """Find the view's joints (and check the parameters); returns ``self``."""
        self._check()
        trajectories = trajectory_list(X)
        if not trajectories:
            raise ShapeError("X contains no trajectories")
        self.n_dims_ = int(trajectories[0].shape[1])
        jd = self._joint_dim(self.n_dims_)
        n = self.n_dims_ // jd
        if self.joints is None:
            self.joints_ = list(range(n))
        elif isinstance(self.joints, int | np.integer) and not isinstance(self.joints, bool):
            if int(self.joints) < 1:
                raise ConfigError(f"joints={self.joints} must be at least 1")
            self.joints_ = most_moving_joints(
                trajectories, min(int(self.joints), n), jd, centred=self.centre is not None
            )
        else:
            self.joints_ = [int(j) for j in self.joints]
            select_joints(trajectories[0][:1], self.joints_, jd)  # range check
        if self.centre is not None and not isinstance(self.centre, str):
            if not 0 <= int(self.centre) < n:
                raise ConfigError(f"centre joint {self.centre} is out of range for {n} joints")
        self.n_dims_out_ = len(self.joints_) * jd + (jd if self.keep_root else 0)
        return self

    def view(self, x: np.ndarray, lengths: np.ndarray | None = None) -> np.ndarray:
        """The view before resampling, (T, d) -> (T, n_dims_out_); ``lengths``: ``x`` holds
        several trajectories one after another, of these lengths (see :func:`body_centred`)."""
        jd = self._joint_dim(self.n_dims_)
        root = None
        if self.centre is not None:
            full = body_centred(
                x, jd, centre=self.centre, scale=self.scale, keep_root=True, lengths=lengths
            )
            x, root = full[:, :-jd], full[:, -jd:]
        out = select_joints(x, self.joints_, jd)
        return np.concatenate([out, root], axis=1) if self.keep_root else out

    def transform(self, X) -> np.ndarray:
        """Arc-length-resampled views, shape (n, n_samples, d_view) (or flattened).

        All trajectories at once: one compiled pass (``_view_paths``) computes the view of every
        trajectory, resamples it and takes its tangents; with ``scale=True`` or
        ``arc_length="per_joint"`` the views are computed row by row (:meth:`view`) and
        resampled in one compiled pass (``_resample_rows``). Both equal
        :func:`arc_length_resample` of every view (tests/test_views.py).
        """
        check_is_fitted(self, "joints_")
        self._check()
        packed = X if isinstance(X, PackedTrajectories) else None
        trajectories = trajectory_list(X) if packed is None else packed
        if packed is None or packed.rows.shape[1] != self.n_dims_:
            for i, x in enumerate(trajectories):
                if x.ndim != 2 or x.shape[1] != self.n_dims_:
                    raise ShapeError(
                        f"ArcLengthResampler was fitted on {self.n_dims_}-dimensional "
                        f"trajectories, trajectory {i} has shape {x.shape}"
                    )
        if packed is None:
            lengths = np.asarray([x.shape[0] for x in trajectories], dtype=np.int64)
            rows = np.concatenate(trajectories, axis=0) if trajectories else np.empty((0, 0))
            finite = bool(lengths.all() and np.isfinite(rows).all())
        else:
            rows, lengths, finite = packed.rows, packed.lengths, packed.finite
        if not finite:
            problems = [
                TrajectoryProblem(i, "empty, or NaN or Inf in positions")
                for i, x in enumerate(trajectories)
                if x.shape[0] < 1 or not np.isfinite(x).all()
            ]
            raise InvalidTrajectoryError(problems)
        jd = self._joint_dim(self.n_dims_)
        n = int(self.n_samples)
        tangent = self.output == "tangent"
        m = n + 1 if tangent else n
        block = jd if self.arc_length == "per_joint" else None
        offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
        if block is None and not self.scale:
            out = np.empty((lengths.shape[0], n, self.n_dims_out_))
            if isinstance(self.centre, str):
                centre = -1
            else:
                centre = -2 if self.centre is None else int(self.centre)
            cols = np.asarray([j * jd + k for j in self.joints_ for k in range(jd)], dtype=np.int64)
            _view_paths(
                np.ascontiguousarray(rows, dtype=np.float64),
                offsets,
                cols,
                centre,
                self.n_dims_ // jd,
                jd,
                bool(self.keep_root),
                tangent,
                self.normalize == "start",
                out,
            )
            return out.reshape(out.shape[0], -1) if self.flatten else out
        views = self.view(rows, lengths)
        if block is None:
            paths = _resample_rows(views, offsets, m)
        else:
            paths = np.concatenate(
                [
                    _resample_rows(views[:, j : j + jd], offsets, m)
                    for j in range(0, views.shape[1], jd)
                ],
                axis=-1,
            )
        if tangent:
            out = unit_tangents(paths, block)
        else:
            out = paths - paths[:, :1] if self.normalize == "start" else paths
        return out.reshape(out.shape[0], -1) if self.flatten else out

    def get_feature_names_out(self, input_features=None) -> np.ndarray:
        """``p<sample>_c<column>`` (``t...`` for tangents) for the flattened output (sample-major)."""
        check_is_fitted(self, "joints_")
        kind = "t" if self.output == "tangent" else "p"
        return np.asarray(
            [
                f"{kind}{k:03d}_c{c}"
                for k in range(int(self.n_samples))
                for c in range(self.n_dims_out_)
            ],
            dtype=object,
        )

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.three_d_array = True
        tags.input_tags.two_d_array = False
        tags.requires_fit = True
        return tags
