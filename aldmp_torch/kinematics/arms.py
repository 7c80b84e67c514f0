"""Serial arms loaded from URDF and their batched forward kinematics (pytorch-kinematics).

Two arms ship with the package (``aldmp_torch/kinematics/urdf/``):

``"planar_2dof"``
    Shoulder and elbow about the base z axis, upper arm 0.30 m, forearm 0.30 m (reach
    0.60 m), elbow limited to ``[0, 2.7]`` rad so that every position has one solution. The
    arm of the action-recognition simulation (paper Sec. 6.1); its task space is the plane
    ``z = 0`` (targets are 2-D ``(x, y)``).
``"arm_4dof"``
    A human-like arm: spherical shoulder (flexion about x, abduction about -y, rotation about
    the upper-arm axis) and an elbow, upper arm 0.30 m, forearm 0.30 m. Base frame at the
    shoulder centre, x right, y forward, z up; at zero angles the arm hangs down. The arm of
    the skill-learning simulation (paper Sec. 5.1); targets are 3-D.

:class:`Arm` is thin: it holds the pytorch-kinematics chain, the joint limits and a home
configuration, all in one dtype and device fixed at construction (change them with
:meth:`Arm.to`). Inputs of any dtype/device are converted to the arm's; outputs are in the
arm's dtype and device. Forward kinematics always comes from pytorch-kinematics.

pytorch-kinematics parses the URDF offsets in float32, so in float64 a 0.30 m link measures
0.30000001192 m. FK and IK use the same chain, so this only shows when comparing with
hand-written formulas (differences below 1e-7 m).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np
import pytorch_kinematics as pk
import torch
from torch import Tensor

from aldmp_torch.errors import ConfigError, KinematicsError
from aldmp_torch.kinematics.ik import IKResult, ik_trajectory

__all__ = ["Arm", "ARM_NAMES", "load_arm", "urdf_text"]


@dataclass(frozen=True)
class _ArmSpec:
    file: str
    end_link: str
    planar: bool
    home: tuple[float, ...]


_ARMS: dict[str, _ArmSpec] = {
    "planar_2dof": _ArmSpec("planar_2dof.urdf", "hand", True, (0.5, 1.6)),
    "arm_4dof": _ArmSpec("arm_4dof.urdf", "hand", False, (0.6, 0.3, 0.0, 1.6)),
}
#: Names of the arms shipped with the package.
ARM_NAMES: tuple[str, ...] = tuple(_ARMS)


def urdf_text(name: str) -> str:
    """The URDF document of a packaged arm (``"planar_2dof"`` or ``"arm_4dof"``)."""
    if name not in _ARMS:
        raise ConfigError(f"unknown arm {name!r}; packaged arms: {list(ARM_NAMES)}")
    ref = resources.files("aldmp_torch.kinematics").joinpath("urdf", _ARMS[name].file)
    return ref.read_text(encoding="utf-8")


def _as_joint_tensor(q: Any, n_joints: int, dtype: torch.dtype, device: torch.device) -> Tensor:
    """Joint angles as a tensor of shape (..., n_joints) in the arm's dtype and device."""
    if isinstance(q, Tensor):
        q = q.detach().to(dtype=dtype, device=device)
    else:
        q = torch.as_tensor(np.asarray(q, dtype=np.float64), dtype=dtype, device=device)
    if q.ndim == 0 or q.shape[-1] != n_joints:
        raise KinematicsError(
            f"joint angles must have shape (..., {n_joints}), got {tuple(q.shape)}"
        )
    return q


class Arm:
    """A serial arm: pytorch-kinematics chain, joint limits and home configuration.

    Parameters
    ----------
    urdf : str
        URDF document (text, not a path).
    end_link : str
        Link whose origin is the end effector (the hand centre).
    planar : bool
        The arm moves in the plane ``z = plane_z`` of its base frame; its task space is then
        2-D ``(x, y)``.
    plane_z : float
        Height of the plane of a planar arm.
    home : sequence of float, shape (n_joints,), optional
        Configuration that starts an inverse-kinematics solve when no initial guess is given
        (default: the middle of the joint limits, 0 for unlimited joints).
    name : str
        Name used in messages.
    dtype, device
        Of the chain and of every output.

    Attributes
    ----------
    chain : pytorch_kinematics.SerialChain
    joint_names : list of str, shape (n_joints,)
    lower, upper : Tensor, shape (n_joints,)
        Joint limits (``-inf`` / ``inf`` where the URDF gives none).
    home : Tensor, shape (n_joints,)
    origin : Tensor, shape (3,)
        Position of the first joint in the base frame (the shoulder).
    reach : float
        Upper bound of the distance between the first joint and the end effector: the sum of
        the distances between consecutive joint origins and the hand (at zero angles).
    """

    def __init__(
        self,
        urdf: str,
        end_link: str,
        *,
        planar: bool = False,
        plane_z: float = 0.0,
        home: Sequence[float] | None = None,
        name: str = "",
        dtype: torch.dtype = torch.float64,
        device: torch.device | str = "cpu",
    ) -> None:
        try:
            chain = pk.build_serial_chain_from_urdf(urdf, end_link)
        except Exception as exc:  # the URDF parser raises many exception types
            try:
                links = pk.build_chain_from_urdf(urdf).get_link_names()
            except Exception:  # only for the message
                links = "unknown (the URDF does not parse)"
            raise KinematicsError(
                f"cannot build a serial chain ending at link {end_link!r} from the URDF of "
                f"arm {name!r} ({type(exc).__name__}: {exc}); links: {links}"
            ) from exc
        self.name = name
        self.planar = bool(planar)
        self.plane_z = float(plane_z)
        self.end_link = end_link
        self.dtype = dtype
        self.device = torch.device(device)
        self.chain = chain.to(dtype=dtype, device=self.device)
        self.joint_names: list[str] = list(chain.get_joint_parameter_names())
        low, high = chain.get_joint_limits()
        self.lower = torch.tensor(low, dtype=dtype, device=self.device)
        self.upper = torch.tensor(high, dtype=dtype, device=self.device)
        if home is None:
            mid = np.where(
                np.isfinite(low) & np.isfinite(high), 0.5 * (np.array(low) + np.array(high)), 0.0
            )
            home = mid.tolist()
        if len(home) != self.n_joints:
            raise KinematicsError(
                f"arm {name!r}: home must have {self.n_joints} joint angles, got {len(home)}"
            )
        self.home = torch.clamp(
            torch.tensor(list(home), dtype=dtype, device=self.device), self.lower, self.upper
        )
        self.reach = self._compute_reach()

    @classmethod
    def from_package(
        cls,
        name: str,
        *,
        dtype: torch.dtype = torch.float64,
        device: torch.device | str = "cpu",
    ) -> Arm:
        """One of the arms shipped with the package (see :data:`ARM_NAMES`)."""
        text = urdf_text(name)
        spec = _ARMS[name]
        return cls(
            text,
            spec.end_link,
            planar=spec.planar,
            home=spec.home,
            name=name,
            dtype=dtype,
            device=device,
        )

    # ------------------------------------------------------------------ properties

    @property
    def n_joints(self) -> int:
        """Number of actuated joints."""
        return len(self.joint_names)

    @property
    def task_dim(self) -> int:
        """Dimension of a position target: 2 for a planar arm, else 3."""
        return 2 if self.planar else 3

    def __repr__(self) -> str:
        return (
            f"Arm(name={self.name!r}, joints={self.joint_names}, planar={self.planar}, "
            f"reach={self.reach:.3f}, dtype={self.dtype}, device={self.device})"
        )

    def to(self, dtype: torch.dtype | None = None, device: torch.device | str | None = None) -> Arm:
        """Move the chain and every tensor to ``dtype`` / ``device``; returns self."""
        if dtype is not None:
            self.dtype = dtype
        if device is not None:
            self.device = torch.device(device)
        self.chain = self.chain.to(dtype=self.dtype, device=self.device)
        for attr in ("lower", "upper", "home", "origin"):
            setattr(self, attr, getattr(self, attr).to(dtype=self.dtype, device=self.device))
        return self

    # ------------------------------------------------------------------ kinematics

    def as_joints(self, q: Any) -> Tensor:
        """Joint angles as a tensor (..., n_joints) in the arm's dtype and device."""
        return _as_joint_tensor(q, self.n_joints, self.dtype, self.device)

    def fk_pose(self, q: Any) -> Tensor:
        """Homogeneous transform of the end effector in the base frame.

        Parameters
        ----------
        q : Tensor or array-like, shape (..., n_joints)

        Returns
        -------
        Tensor, shape (..., 4, 4)
        """
        q = self.as_joints(q)
        lead = q.shape[:-1]
        flat = q.reshape(-1, self.n_joints)
        if flat.shape[0] == 0:
            return torch.zeros((*lead, 4, 4), dtype=self.dtype, device=self.device)
        with torch.no_grad():
            mat = self.chain.forward_kinematics(flat, end_only=True).get_matrix()
        return mat.reshape(*lead, 4, 4)

    def fk(self, q: Any) -> Tensor:
        """End-effector positions (batched forward kinematics).

        Parameters
        ----------
        q : Tensor or array-like, shape (..., n_joints)
            Joint angles in radians, any number of leading batch dimensions.

        Returns
        -------
        Tensor, shape (..., 3)
            Hand position in the base frame (metres), in the arm's dtype and device.
        """
        return self.fk_pose(q)[..., :3, 3]

    def position_jacobian(self, q: Any) -> tuple[Tensor, Tensor]:
        """Positional Jacobian and end-effector position.

        Parameters
        ----------
        q : Tensor or array-like, shape (B, n_joints)

        Returns
        -------
        jacobian : Tensor, shape (B, 3, n_joints)
            ``d p / d q`` in the base frame (from pytorch-kinematics' geometric Jacobian).
        position : Tensor, shape (B, 3)
        """
        q = self.as_joints(q).reshape(-1, self.n_joints)
        with torch.no_grad():
            jac, pose = self.chain.jacobian(q, ret_eef_pose=True)
        return jac[:, :3, :], pose[:, :3, 3]

    def within_limits(self, q: Any, *, atol: float = 1e-9) -> Tensor:
        """Whether each configuration respects the joint limits, shape (...,) bool."""
        q = self.as_joints(q)
        return ((q >= self.lower - atol) & (q <= self.upper + atol)).all(dim=-1)

    def clamp(self, q: Any) -> Tensor:
        """Joint angles clamped into the limits, shape (..., n_joints)."""
        q = self.as_joints(q)
        return torch.maximum(torch.minimum(q, self.upper), self.lower)

    def ik_trajectory(self, targets: Any, q_init: Any = None, **kwargs: Any) -> IKResult:
        """Inverse kinematics of Cartesian trajectories; see
        :func:`aldmp_torch.kinematics.ik.ik_trajectory` (same keyword arguments)."""
        return ik_trajectory(self, targets, q_init, **kwargs)

    # ------------------------------------------------------------------ helpers

    def _compute_reach(self) -> float:
        zero = torch.zeros(1, self.n_joints, dtype=self.dtype, device=self.device)
        with torch.no_grad():
            frames = self.chain.forward_kinematics(zero, end_only=False)
        moving = self.chain.get_joint_parent_frame_names(exclude_fixed=True)
        names = [*moving, self.chain.get_frame_names(exclude_fixed=False)[-1]]
        points = torch.stack([frames[n].get_matrix()[0, :3, 3] for n in names]).double()
        self.origin = points[0].to(dtype=self.dtype)
        return float(torch.linalg.vector_norm(points[1:] - points[:-1], dim=-1).sum())


def load_arm(
    name: str, *, dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu"
) -> Arm:
    """One of the packaged arms (:data:`ARM_NAMES`) in ``dtype`` on ``device``."""
    return Arm.from_package(name, dtype=dtype, device=device)
