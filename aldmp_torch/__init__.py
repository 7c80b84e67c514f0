"""aldmp_torch: arc-length dynamic movement primitives in PyTorch.

Batched estimation of AL-DMPs, standard DMPs and B-spline features, reproduction (Algorithm 1),
robot kinematics, action recognition and skill learning, after Gašpar et al. (AL-DMP paper).
"""

__version__ = "0.1.0"

import logging as _logging

# The library logs through module loggers under "aldmp_torch" and configures nothing: the
# command-line tools (aldmp_torch.cli, aldmp_torch.commands) send the records to stderr.
_logging.getLogger(__name__).addHandler(_logging.NullHandler())
