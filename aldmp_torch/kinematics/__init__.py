"""Robot arms from URDF with batched forward and inverse kinematics (pytorch-kinematics).

Two arms ship as package data: ``"planar_2dof"`` (the 2-DOF arm of the action-recognition
simulation, paper Sec. 6.1) and ``"arm_4dof"`` (a human-like shoulder + elbow arm of the
skill-learning simulation, Sec. 5.1). :func:`ik_trajectory` turns Cartesian trajectories into
smooth joint trajectories by warm-started damped least squares and reports its accuracy.

Notation: ``q`` joint angles (radians), shape ``(..., n_joints)``; hand positions ``p`` in the
arm's base frame (metres), shape ``(..., 3)``; trajectories ``(B, K, .)`` as in the core.
"""

from aldmp_torch.kinematics.arms import ARM_NAMES, Arm, load_arm, urdf_text
from aldmp_torch.kinematics.ik import IKResult, default_tolerance, ik_trajectory, intra_op_threads

__all__ = [
    "ARM_NAMES",
    "Arm",
    "IKResult",
    "default_tolerance",
    "ik_trajectory",
    "intra_op_threads",
    "load_arm",
    "urdf_text",
]
