"""lerobot-affordtraj: AffordTrajDP as a LeRobot policy plugin.

Importing this package (LeRobot's CLIs do it through the `lerobot_policy_affordtraj` shim) registers
the `affordtraj` policy config, its processor steps (`affordtraj_anchor`,
`affordtraj_geometry_normalizer`) and the `affordtraj_synthetic` test env for `lerobot-eval`. It stays light: the model, simulators and
robot SDKs are imported only where they are used.
"""

from .configuration_affordtraj import AffordTrajConfig
from .processor_affordtraj import (
    AffordTrajAnchorStep,
    AffordTrajGeometryNormalizerStep,
    make_affordtraj_pre_post_processors,
)
from .sim.maniskill.config import ManiSkillEnvConfig  # noqa: F401  (registers --env.type=maniskill)
from .sim.synthetic_env import SyntheticEnvConfig
from .fast_dataset import maybe_enable_from_env

maybe_enable_from_env()  # AFFORDTRAJ_FAST_DATASET=1: faster lerobot-train data loading (see fast_dataset.py)

__all__ = [
    "AffordTrajAnchorStep",
    "AffordTrajConfig",
    "AffordTrajGeometryNormalizerStep",
    "SyntheticEnvConfig",
    "make_affordtraj_pre_post_processors",
]
__version__ = "0.1.0"
