"""Teleoperators.

* `affordtraj_scripted` plays a recorded/scripted action sequence as if a person drove the arm
  (`lerobot-record --teleop.type=affordtraj_scripted`): dry runs, scripted data collection, tests.
* `affordtraj_a1_leader` is the published Galaxea A1 SO-leader arm with its readings in `affordtraj_a1`
  units (`--teleop.type=affordtraj_a1_leader --teleop.port=/dev/...`; needs the `robots` extra).
* `affordtraj_ur7e_freedrive` records a hand-guided UR7e (with `--robot.freedrive=true`): the action is the
  arm's measured joints, the gripper is typed in the terminal.
"""

from .affordtraj_a1_leader.config_affordtraj_a1_leader import AffordTrajA1LeaderConfig
from .affordtraj_scripted.config_affordtraj_scripted import AffordTrajScriptedConfig
from .affordtraj_ur7e_freedrive.config_affordtraj_ur7e_freedrive import AffordTrajUR7eFreedriveConfig

__all__ = ["AffordTrajA1LeaderConfig", "AffordTrajScriptedConfig", "AffordTrajUR7eFreedriveConfig"]
