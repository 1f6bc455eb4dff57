"""`AffordTrajScripted`: plays `{"names", "actions"}` rows from a JSON file as teleoperator actions."""

import json
import math
from pathlib import Path

from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from .config_affordtraj_scripted import AffordTrajScriptedConfig


def load_trajectory(path: str | Path) -> tuple[list[str], list[list[float]]]:
    """(names, rows) of a trajectory file, validated (every row as long as `names`, finite numbers)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"affordtraj_scripted: trajectory file {path} not found.")
    try:
        data = json.loads(path.read_text())
        names, rows = list(data["names"]), [list(map(float, r)) for r in data["actions"]]
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
        raise ValueError(
            f'affordtraj_scripted: {path} must be JSON {{"names": [...], "actions": [[...], ...]}} ({err}).'
        ) from err
    bad = [i for i, r in enumerate(rows) if len(r) != len(names) or not all(math.isfinite(v) for v in r)]
    if not rows or bad:
        raise ValueError(
            f"affordtraj_scripted: {path}: rows {bad[:5]} are not {len(names)} finite numbers (or no rows)."
        )
    return names, rows


class AffordTrajScripted(Teleoperator):
    """Plays the configured action sequence; one row per `get_action` call."""

    config_class = AffordTrajScriptedConfig
    name = "affordtraj_scripted"

    def __init__(self, config: AffordTrajScriptedConfig):
        super().__init__(config)
        self.config = config
        self.names, self.rows = load_trajectory(config.trajectory_path)
        self.index = 0
        self._connected = False

    @property
    def action_features(self) -> dict:
        return {name: float for name in self.names}

    @property
    def feedback_features(self) -> dict:
        return {}

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self, calibrate: bool = True) -> None:
        if self._connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected.")
        self._connected, self.index = True, 0

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """Nothing to calibrate."""

    def configure(self) -> None:
        """Nothing to configure."""

    def get_action(self) -> dict[str, float]:
        if not self._connected:
            raise DeviceNotConnectedError(f"{self} is not connected.")
        if self.index >= len(self.rows):
            self.index = 0 if self.config.loop else len(self.rows) - 1
        row = self.rows[self.index]
        self.index += 1
        return dict(zip(self.names, row, strict=True))

    def send_feedback(self, feedback: dict) -> None:
        """No feedback channel."""

    def disconnect(self) -> None:
        self._connected = False
