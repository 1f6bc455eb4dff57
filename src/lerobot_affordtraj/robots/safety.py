"""Action safety shared by the followers: validate, clamp to limits, cap the per-step change.

Every follower's `send_action` goes through `SafeJointCommand.apply`, so the rules are the same on every arm:

* the action must name exactly the robot's action features (a missing or an unknown key is an error, not a
  silent zero or a silent drop), every value finite; only the robot's observation-only `.pos` features
  (`ignored`, e.g. the TCP pose) may also be present and are dropped: `lerobot-rollout` sends every `.pos`
  observation back as the action when it returns the arm to its initial position;
* each target is clamped to `[lower, upper]`;
* each target is then limited to `current ± max_step` (the arm never jumps, whatever the policy says).

`apply` returns the array really sent, so `send_action` can return it (LeRobot records what was sent).
"""

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np


class ActionRejectedError(ValueError):
    """An action that must not be executed (wrong keys, wrong length, NaN/inf)."""


@dataclass(frozen=True)
class SafeJointCommand:
    """Limits of one arm's action vector.

    Args:
        robot: Robot name used in error messages.
        names: Action feature names, in order (e.g. `joint_1.pos` … `gripper.pos`).
        lower: (D,) lower limits, same units as the action.
        upper: (D,) upper limits.
        max_step: (D,) largest change allowed per `send_action` call relative to the measured position;
            `inf` disables the cap for that entry.
        ignored: Observation-only feature names that an action may carry and that are dropped.
    """

    robot: str
    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    max_step: tuple[float, ...]
    ignored: tuple[str, ...] = ()

    def __post_init__(self):
        d = len(self.names)
        for field_name in ("lower", "upper", "max_step"):
            value = getattr(self, field_name)
            if len(value) != d:
                raise ValueError(
                    f"{self.robot}: `{field_name}` has {len(value)} entries but there are {d} action names "
                    f"{list(self.names)}; give one value per joint."
                )
        lo, hi, step = (np.asarray(v, dtype=np.float64) for v in (self.lower, self.upper, self.max_step))
        if np.any(~np.isfinite(lo)) or np.any(~np.isfinite(hi)) or np.any(lo >= hi):
            raise ValueError(
                f"{self.robot}: joint limits need finite lower < upper, got lower={lo}, upper={hi}."
            )
        if np.any(np.isnan(step)) or np.any(step <= 0):
            raise ValueError(f"{self.robot}: `max_step` must be > 0 (inf for no cap), got {step}.")

    def to_vector(self, action: Mapping[str, float] | Sequence[float] | np.ndarray) -> np.ndarray:
        """Action dict (or vector in `names` order) → (D,) float64, rejecting anything malformed."""
        if isinstance(action, Mapping):
            missing = [n for n in self.names if n not in action]
            unknown = [k for k in action if k not in self.names and k not in self.ignored]
            if missing or unknown:
                raise ActionRejectedError(
                    f"{self.robot}: action keys must be exactly {list(self.names)}; missing {missing}, "
                    f"unknown {unknown}. Nothing was sent."
                )
            values = [action[n] for n in self.names]
        else:
            values = action
        try:
            vec = np.asarray([float(np.asarray(v).reshape(())) for v in values], dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ActionRejectedError(
                f"{self.robot}: every action entry must be one number; "
                f"got {action!r} ({err}). Nothing was sent."
            ) from err
        if vec.shape != (len(self.names),):
            raise ActionRejectedError(
                f"{self.robot}: action has {vec.size} values, expected {len(self.names)} "
                f"({list(self.names)}). Nothing was sent."
            )
        bad = [n for n, v in zip(self.names, vec, strict=True) if not np.isfinite(v)]
        if bad:
            raise ActionRejectedError(f"{self.robot}: non-finite action for {bad}: {vec}. Nothing was sent.")
        return vec

    def apply(self, action, current: Sequence[float] | np.ndarray) -> np.ndarray:
        """Validated, clamped and rate-limited (D,) target for the measured `current` (D,) positions."""
        target = self.to_vector(action)
        current = np.asarray(current, dtype=np.float64).reshape(-1)
        if current.shape != target.shape or not np.all(np.isfinite(current)):
            raise ActionRejectedError(
                f"{self.robot}: measured position {current} is not a finite ({len(self.names)},) vector; "
                "refusing to command the arm."
            )
        target = np.clip(target, self.lower, self.upper)
        step = np.asarray(self.max_step, dtype=np.float64)
        return np.clip(target, current - step, current + step)

    def as_dict(self, vector: np.ndarray) -> dict[str, float]:
        """(D,) vector → `{name: value}` in the robot's action-feature order."""
        return {n: float(v) for n, v in zip(self.names, vector, strict=True)}
