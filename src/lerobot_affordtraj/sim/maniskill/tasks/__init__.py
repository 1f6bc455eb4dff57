"""The ManiSkill3 tasks: one file per task (`pick_cube.py`, ...), each defining `SPEC`, a `ManiSkillTaskSpec`
holding everything about it (env, robot, cameras, state, contact rule, demo count, demonstrator).

`TASKS` is the one registry, collected from the files of this package; every other view (`ALL_TASKS`,
`SCRIPTED_TASKS`, `PLANNED_TASKS`, `PAPER_DEMO_COUNTS`) derives from it. Adding a task is adding a file
(`docs/maniskill.md`, "Adding a task").
"""

import importlib
import pkgutil

from .spec import (  # noqa: F401  (the spec module's names are this package's interface)
    ACTION_DIMS,
    ACTION_NAMES,
    CONTACT_EVENTS,
    ENV_STATE_DIM,
    FRAME_ENV_STATE,
    FRAME_EPISODE_STEP,
    FRAME_OBJECT_CENTER,
    FRAME_OBJECT_POSE,
    FRAME_PIXELS,
    FRAME_POINTCLOUD,
    FRAME_STATE,
    FRAME_TARGET_POSE,
    GRIPPER_LINK_NAMES,
    QPOS_NAMES,
    TCP_POSE_NAMES,
    WORKSPACE_MAX,
    WORKSPACE_MIN,
    ManiSkillTaskSpec,
    frame_shapes,
    perception_shapes,
)


def _collect() -> dict[str, ManiSkillTaskSpec]:
    specs = []
    for module in pkgutil.iter_modules(__path__):
        if module.name == "spec" or module.name.startswith("_"):
            continue
        spec = getattr(importlib.import_module(f"{__name__}.{module.name}"), "SPEC", None)
        if not isinstance(spec, ManiSkillTaskSpec):
            raise TypeError(f"{__name__}.{module.name} defines no `SPEC = ManiSkillTaskSpec(...)`.")
        specs.append(spec)
    ids = [s.env_id for s in specs]
    if len(set(ids)) != len(ids):
        raise ValueError(f"two task files define the same env_id: {sorted(ids)}.")
    return {s.env_id: s for s in sorted(specs, key=lambda s: (s.table_order, s.env_id))}


#: env id -> spec, in the paper's table order.
TASKS: dict[str, ManiSkillTaskSpec] = _collect()
ALL_TASKS: tuple[str, ...] = tuple(TASKS)
SCRIPTED_TASKS: tuple[str, ...] = tuple(t for t, s in TASKS.items() if s.demonstrator == "scripted")
PLANNED_TASKS: tuple[str, ...] = tuple(t for t, s in TASKS.items() if s.demonstrator == "planned")
PAPER_DEMO_COUNTS: dict[str, int] = {t: s.paper_demo_count for t, s in TASKS.items()}


def get_task_spec(task: str) -> ManiSkillTaskSpec:
    """The spec of `task` (a ManiSkill env id); ValueError listing the supported ones otherwise."""
    if task not in TASKS:
        raise ValueError(f"Unknown ManiSkill task {task!r}: `task` must be one of {list(TASKS)}.")
    return TASKS[task]
