"""Teleoperators: `affordtraj_scripted` plays a recorded/scripted action sequence as if a person drove the arm
(`lerobot-record --teleop.type=affordtraj_scripted`): dry runs, scripted data collection, tests."""

from .affordtraj_scripted.config_affordtraj_scripted import AffordTrajScriptedConfig

__all__ = ["AffordTrajScriptedConfig"]
