"""lerobot-affordtraj: AffordTrajDP as a LeRobot policy plugin.

Importing this package (LeRobot's CLIs do it through the `lerobot_policy_affordtraj` shim) registers
the `affordtraj` policy config, its processor steps (`affordtraj_anchor`,
`affordtraj_geometry_normalizer`), the `maniskill` and `affordtraj_synthetic` envs for `lerobot-eval`, the
`affordtraj_realsense` RGB-D camera and the `affordtraj_a1` / `affordtraj_ur7e` followers. It stays light:
the model, simulators and robot / camera SDKs are imported only where they are used.
"""

from . import cameras  # noqa: F401  (registers --robot.cameras.<name>.type=affordtraj_realsense)
from .configuration_affordtraj import AffordTrajConfig
from .fast_dataset import maybe_enable_from_env
from .processor_affordtraj import make_affordtraj_pre_post_processors
from .processors.anchor_step import AffordTrajAnchorStep
from .processors.geometry_normalizer import AffordTrajGeometryNormalizerStep
from .processors.rgbd_perception_step import AffordTrajRgbdPerceptionStep  # noqa: F401  (registers the rollout step)
from .progress import configure_log_level_from_env
from .robots.affordtraj_a1 import AffordTrajA1Config  # noqa: F401  (registers --robot.type=affordtraj_a1)
from .robots.affordtraj_ur7e import AffordTrajUR7eConfig  # noqa: F401  (registers --robot.type=affordtraj_ur7e)
from .sim.maniskill.config import ManiSkillEnvConfig  # noqa: F401  (registers --env.type=maniskill)
from .sim.synthetic_env import SyntheticEnvConfig
from .teleoperators import (  # noqa: F401  (registers the --teleop.type=affordtraj_* teleoperators)
    AffordTrajA1LeaderConfig,
    AffordTrajScriptedConfig,
    AffordTrajUR7eFreedriveConfig,
)

configure_log_level_from_env()  # AFFORDTRAJ_LOG_LEVEL=DEBUG: per-episode detail (see progress.py)
maybe_enable_from_env()  # AFFORDTRAJ_FAST_DATASET=1: faster lerobot-train data loading (see fast_dataset.py)

__all__ = [
    "AffordTrajAnchorStep",
    "AffordTrajConfig",
    "AffordTrajGeometryNormalizerStep",
    "SyntheticEnvConfig",
    "make_affordtraj_pre_post_processors",
]
__version__ = "0.1.0"
