"""rposelib: Residual Pose, depth-based multi-person 3D human pose estimation.

Importing it sets ``OMP_WAIT_POLICY=PASSIVE`` unless the variable is set (see
:mod:`rposelib.config`): torch's OpenMP threads then sleep rather than spin while
they wait, which keeps 2 threads from collapsing when another process shares the
cores. It must happen before torch starts its OpenMP runtime, so import rposelib
before torch.
"""

from rposelib.config import set_default_wait_policy

set_default_wait_policy()

__version__ = "0.1.0"
