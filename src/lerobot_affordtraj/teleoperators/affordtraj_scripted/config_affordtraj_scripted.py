"""Config of the `affordtraj_scripted` teleoperator."""

from dataclasses import dataclass

from lerobot.teleoperators.config import TeleoperatorConfig


@TeleoperatorConfig.register_subclass("affordtraj_scripted")
@dataclass
class AffordTrajScriptedConfig(TeleoperatorConfig):
    """A teleoperator that plays an action sequence from a JSON file.

    Args:
        trajectory_path: JSON file `{"names": [action feature names], "actions": [[v, ...], ...]}`; every
            `get_action` returns the next row as `{name: value}`.
        loop: After the last row start again from the first (else keep returning the last row: the arm
            holds still).
    """

    trajectory_path: str = ""
    loop: bool = False

    def __post_init__(self):
        if not self.trajectory_path:
            raise ValueError("affordtraj_scripted: set --teleop.trajectory_path=<actions.json>.")
