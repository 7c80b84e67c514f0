"""aldmp_torch: arc-length dynamic movement primitives in PyTorch.

Batched estimation of AL-DMPs, standard DMPs and B-spline features, reproduction (Algorithm 1),
robot kinematics, action recognition and skill learning, after Gašpar et al. (AL-DMP paper).
"""

__version__ = "0.1.0"
