"""MSR Action3D: Kinect v1 skeletons of 20 actions by 10 subjects (Li, Zhang and Liu, 2010).

Each file ``aAA_sSS_eEE_skeleton3D.txt`` holds action AA, subject SS, repetition EE: 4 numbers a
line (x, y, z in metres and a tracking confidence), 20 lines (joints) per frame, about 15 frames a
second and no timestamps. The joint order is the data set's own. Measured on the copy in
``../shared/data/msr-action3d`` (path length summed over the one-arm actions a01-a09), 0-based
joint 12 moves most (the acting hand), then 10 (its wrist) and 8 (its elbow); the mean distances
12-10, 10-8 and 8-1 are 0.07 m, 0.28 m and 0.26 m, a hand, a forearm and an upper arm.

Frames where tracking was lost are stored as all-zero skeletons; ``lost_frames`` decides what
happens to them.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from aldmp_torch.datasets._paths import resolve_data_path
from aldmp_torch.datasets._report import Candidate, build_set
from aldmp_torch.datasets.trajectory_set import GAP_MODES, TrajectorySet, repair_gaps
from aldmp_torch.errors import ConfigError, TrajectoryProblem, check_on_error

__all__ = [
    "load_msr_action3d",
    "joint_path_lengths",
    "ACTION_NAMES",
    "HAND_JOINT",
    "N_JOINTS",
    "FOLDER",
]

FOLDER = "msr-action3d"
SOURCE = (
    "the MSR Action3D data set of Microsoft Research (Li, Zhang and Liu, CVPR workshops 2010; "
    "skeleton files aAA_sSS_eEE_skeleton3D.txt)"
)
N_JOINTS = 20
#: 0-based joint that moves most in the one-arm actions: the acting hand (verified on the data).
HAND_JOINT = 12
#: Action names in the order a01..a20.
ACTION_NAMES = (
    "high arm wave",
    "horizontal arm wave",
    "hammer",
    "hand catch",
    "forward punch",
    "high throw",
    "draw x",
    "draw tick",
    "draw circle",
    "hand clap",
    "two hand wave",
    "side-boxing",
    "bend",
    "forward kick",
    "side kick",
    "jogging",
    "tennis swing",
    "tennis serve",
    "golf swing",
    "pick up & throw",
)
_NAME_RE = re.compile(r"^a(\d{2})_s(\d{2})_e(\d{2})_skeleton3D\.txt$")
_CLEAN_LIST = "files_used_in_cvpr12_paper.txt"


def _as_int_list(
    values: int | Sequence[int] | None, what: str, lo: int, hi: int
) -> list[int] | None:
    if values is None:
        return None
    if isinstance(values, int | np.integer):
        values = [int(values)]
    out = [int(v) for v in values]
    bad = [v for v in out if not lo <= v <= hi]
    if bad or not out:
        raise ConfigError(f"{what} must be integers in [{lo}, {hi}], got {list(values)}")
    return out


def load_msr_action3d(
    path: str | os.PathLike | None = None,
    *,
    joints: int | Sequence[int] | str = (HAND_JOINT,),
    actions: int | Sequence[int] | None = None,
    subjects: int | Sequence[int] | None = None,
    cvpr12_only: bool = False,
    fps: float = 15.0,
    label_names: bool = False,
    lost_frames: str = "interpolate",
    min_samples: int = 2,
    on_error: str = "raise",
    centre: str | int | None = None,
    scale: bool = False,
    keep_root: bool = False,
) -> TrajectorySet:
    """Load MSR Action3D joint trajectories.

    Parameters
    ----------
    path : path-like, optional
        Folder with the skeleton files; ``None`` looks for ``msr-action3d`` under
        ``$ALDMP_DATA_DIR`` or ``<repo root>/../shared/data``.
    joints : int, sequence of int, or "all"
        0-based joints (0-19) whose x, y, z become the dimensions, concatenated in this order
        (``d = 3 * len(joints)``); ``"all"`` is the 20 joints as one 60-dimensional path (the
        choice for recognition). Default: joint 12, the acting hand (the paper's experiments).
    actions, subjects : int or sequence of int, optional
        Keep only these actions (1-20) / subjects (1-10).
    cvpr12_only : bool
        Keep only the sequences listed in ``files_used_in_cvpr12_paper.txt`` (557 sequences the
        data set's authors considered clean).
    fps : float
        Frame rate for the timestamps ``k / fps`` (not stored in the files; about 15).
    label_names : bool
        Labels are action names (``"high arm wave"``, ...) instead of action numbers 1-20.
    lost_frames : {"interpolate", "trim", "problem"}
        A frame is lost when one of the chosen joints is exactly (0, 0, 0) (Kinect's lost
        tracking). ``"interpolate"``: lost frames at both ends are cut, inner runs filled
        linearly in time; ``"trim"``: ends cut, inner runs reported; ``"problem"``: every run is
        reported. A sequence without any tracked frame is always reported.
    on_error : {"raise", "skip"}
    centre : None, "centroid" or int
        Body-centred coordinates, without any skeleton layout
        (:func:`aldmp_torch.features.views.body_centred`): subtract from every chosen joint the
        per-frame centroid of the chosen joints, or joint ``centre`` (0-19, one of ``joints``).
        None keeps the camera coordinates.
    scale : bool
        With ``centre``: divide by the body size (the root mean square distance of the joints
        from the reference, averaged over the frames of the sequence).
    keep_root : bool
        With ``centre``: append the reference's own path (3 more dimensions, ``root_x`` ...), so
        that the movement of the whole body is kept.

    Returns
    -------
    TrajectorySet
        Ids ``"a01_s01_e01"``; labels action numbers (int) or names; groups subject numbers
        (int); coordinates ``"j12_x", "j12_y", "j12_z"``, ...; metadata with ``fps``,
        ``joints``, ``action_names``, ``lost_frames`` and per-id counts of cut and filled frames.
        Problems name the file and its line (``20 * frame + joint + 1``).
    """
    check_on_error(on_error)
    if isinstance(joints, str):
        if joints != "all":
            raise ConfigError(f"joints must be joint indices 0-19 or 'all', got {joints!r}")
        joints = range(N_JOINTS)
    joint_list = _as_int_list(joints, "joints", 0, N_JOINTS - 1)
    if (scale or keep_root) and centre is None:
        raise ConfigError("scale and keep_root need centre ('centroid' or a joint index)")
    reference = centre
    if centre is not None and not isinstance(centre, str):
        if int(centre) not in joint_list:
            raise ConfigError(f"centre joint {centre} must be one of joints={joint_list}")
        reference = joint_list.index(int(centre))
    elif centre is not None and centre != "centroid":
        raise ConfigError(f"centre must be None, 'centroid' or a joint index, got {centre!r}")
    action_list = _as_int_list(actions, "actions", 1, 20)
    subject_list = _as_int_list(subjects, "subjects", 1, 10)
    if lost_frames not in GAP_MODES:
        raise ConfigError(f"lost_frames must be one of {GAP_MODES}, got {lost_frames!r}")
    if not float(fps) > 0:
        raise ConfigError(f"fps must be positive, got {fps}")
    root = resolve_data_path(path, FOLDER, dataset="MSR Action3D", source=SOURCE)
    if root.is_file():
        root = root.parent
    entries = []
    for f in sorted(root.iterdir()):
        m = _NAME_RE.match(f.name)
        if m:
            entries.append((f, *(int(g) for g in m.groups())))
    if not entries:
        from aldmp_torch.errors import DatasetNotFoundError

        raise DatasetNotFoundError(
            f"MSR Action3D: no aAA_sSS_eEE_skeleton3D.txt files in {root}. Get them from {SOURCE}."
        )
    file_problems: list[TrajectoryProblem] = []
    if cvpr12_only:
        listing = root / _CLEAN_LIST
        if not listing.exists():
            raise ConfigError(
                f"cvpr12_only=True but {listing} does not exist; it ships with the data set"
            )
        clean = {line.strip() for line in listing.read_text().splitlines() if line.strip()}
        entries = [e for e in entries if e[0].name.replace("_skeleton3D.txt", "") in clean]
    entries = [
        e
        for e in entries
        if (action_list is None or e[1] in action_list)
        and (subject_list is None or e[2] in subject_list)
    ]
    candidates: list[Candidate] = []
    cut: dict[str, int] = {}
    filled: dict[str, int] = {}
    for f, action, subject, _rep in entries:
        tid = f.name.replace("_skeleton3D.txt", "")
        try:
            raw = np.loadtxt(f, dtype=np.float64, ndmin=2)
        except (OSError, ValueError) as exc:
            file_problems.append(
                TrajectoryProblem(None, f"cannot read: {exc}", trajectory_id=tid, source=str(f))
            )
            continue
        if raw.shape[1] != 4 or raw.shape[0] % N_JOINTS:
            file_problems.append(
                TrajectoryProblem(
                    None,
                    f"expected 4 numbers a line and 20 lines a frame, got {raw.shape[0]} lines "
                    f"of {raw.shape[1]} numbers",
                    trajectory_id=tid,
                    source=str(f),
                )
            )
            continue
        skel = raw.reshape(-1, N_JOINTS, 4)[:, joint_list, :3]  # (F, J, 3)
        n_frames = skel.shape[0]
        positions = skel.reshape(n_frames, -1)
        t = np.arange(n_frames, dtype=np.float64) / float(fps)
        lost = (skel == 0).all(axis=2).any(axis=1)
        pos, tim, kept, n_filled, problems = repair_gaps(positions, t, lost, lost_frames)
        if lost.all():
            problems = [(None, "no tracked frame: the chosen joints are (0, 0, 0) throughout")]
        cut[tid] = int(n_frames - kept.size)
        filled[tid] = n_filled
        candidates.append(
            Candidate(
                trajectory_id=tid,
                positions=pos,
                timestamps=tim,
                label=ACTION_NAMES[action - 1] if label_names else action,
                group=subject,
                source=str(f),
                rows=kept * N_JOINTS + joint_list[0] + 1,
                problems=problems,
            )
        )
    coord_names = [f"j{j}_{ax}" for j in joint_list for ax in "xyz"]
    if centre is not None:
        from aldmp_torch.features.views import body_centred

        for c in candidates:
            if c.positions.shape[0]:
                c.positions = body_centred(
                    c.positions, 3, centre=reference, scale=scale, keep_root=keep_root
                )
        if keep_root:
            coord_names += [f"root_{ax}" for ax in "xyz"]
    ts = build_set(
        "msr_action3d",
        candidates,
        file_problems,
        on_error,
        coord_names=coord_names,
        metadata={
            "source": str(root),
            "fps": float(fps),
            "joints": joint_list,
            "units": "m",
            "action_names": list(ACTION_NAMES),
            "cvpr12_only": bool(cvpr12_only),
            "lost_frames": lost_frames,
            "centre": centre,
            "scale": bool(scale),
            "keep_root": bool(keep_root),
        },
        min_samples=min_samples,
        has_labels=True,
        has_groups=True,
        has_queries=False,
    )
    ids = ts.ids.tolist()
    ts.metadata["frames_cut"] = {i: cut[i] for i in ids if cut[i]}
    ts.metadata["frames_interpolated"] = {i: filled[i] for i in ids if filled[i]}
    return ts


def joint_path_lengths(
    path: str | os.PathLike | None = None, actions: Sequence[int] = range(1, 10)
) -> np.ndarray:
    """Mean path length (m) of each of the 20 joints over the sequences of ``actions``.

    Frames with a lost skeleton are left out. Used to verify which joint is the acting hand
    (the largest value for the one-arm actions a01-a09 is joint 12).

    Returns
    -------
    lengths : array, shape (20,)
    """
    root = resolve_data_path(path, FOLDER, dataset="MSR Action3D", source=SOURCE)
    total = np.zeros(N_JOINTS)
    count = 0
    for f in sorted(Path(root).glob("a*_s*_e*_skeleton3D.txt")):
        m = _NAME_RE.match(f.name)
        if not m or int(m.group(1)) not in set(actions):
            continue
        skel = np.loadtxt(f).reshape(-1, N_JOINTS, 4)[:, :, :3]
        skel = skel[~(skel == 0).all(axis=(1, 2))]
        if skel.shape[0] < 2:
            continue
        total += np.linalg.norm(np.diff(skel, axis=0), axis=2).sum(axis=0)
        count += 1
    return total / max(count, 1)
