"""lerobot-affordtraj: AffordTrajDP as a LeRobot policy plugin.

Importing this package (LeRobot's CLIs do it through the `lerobot_policy_affordtraj` shim) registers
the `affordtraj` policy config and its processor steps. It stays light: the model, simulators and
robot SDKs are imported only where they are used.
"""

from .configuration_affordtraj import AffordTrajConfig
from .processor_affordtraj import AffordTrajGeometryNormalizerStep, make_affordtraj_pre_post_processors

__all__ = ["AffordTrajConfig", "AffordTrajGeometryNormalizerStep", "make_affordtraj_pre_post_processors"]
__version__ = "0.1.0"
