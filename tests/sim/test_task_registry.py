"""One task registry: every list of tasks derives from `sim.maniskill.tasks.TASKS`, collected from one file
per task; a new file is a new task."""

import dataclasses
import importlib.util
import shutil
import sys
from pathlib import Path

import pytest

from lerobot_affordtraj import benchmark
from lerobot_affordtraj.cli import maniskill_demos
from lerobot_affordtraj.sim.maniskill import tasks
from lerobot_affordtraj.sim.maniskill.solutions import planned
from lerobot_affordtraj.sim.maniskill.tasks import TASKS, ManiSkillTaskSpec


def test_every_task_view_derives_from_the_one_registry():
    assert set(TASKS) == {
        "PickCube-v1",
        "StackCube-v1",
        "PegInsertionSide-v1",
        "PlugCharger-v1",
        "PushCube-v1",
        "PokeCube-v1",
    }
    assert tasks.ALL_TASKS == tuple(TASKS) == benchmark.TASK_ORDER == maniskill_demos.ALL_TASKS
    assert set(tasks.SCRIPTED_TASKS) | set(tasks.PLANNED_TASKS) == set(TASKS)
    assert not set(tasks.SCRIPTED_TASKS) & set(tasks.PLANNED_TASKS)
    assert planned.PLANNED_TASKS is tasks.PLANNED_TASKS
    assert benchmark.PAPER_DEMO_COUNTS is tasks.PAPER_DEMO_COUNTS
    assert tasks.PAPER_DEMO_COUNTS == {t: s.paper_demo_count for t, s in TASKS.items()}
    assert set(benchmark.CPU_STEPS) == set(TASKS)
    for method, row in benchmark.PAPER_RESULTS.items():
        assert set(row) == set(TASKS), method  # the paper's table: data keyed by the registry's ids
    for task, spec in TASKS.items():
        assert spec.env_id == task
        assert (spec.scripted_solution is None) == (task in tasks.PLANNED_TASKS)
    # The paper's table order, as each file's `table_order` gives it.
    assert tasks.ALL_TASKS == (
        "PickCube-v1",
        "PegInsertionSide-v1",
        "PlugCharger-v1",
        "StackCube-v1",
        "PokeCube-v1",
        "PushCube-v1",
    )


def test_a_new_file_is_a_new_task(tmp_path):
    """A copy of the registry package plus one file defining `SPEC` lists
    the new task everywhere it derives."""
    package = tmp_path / "copied_tasks"
    package.mkdir()
    source = Path(tasks.__file__).parent
    for name in ("__init__.py", "spec.py", "stack_cube.py"):
        shutil.copy(source / name, package / name)
    (package / "lift_peg.py").write_text(
        "from .spec import ManiSkillTaskSpec\n\n"
        "SPEC = ManiSkillTaskSpec(env_id='LiftPeg-v1', description='Lift the peg.', "
        "control_mode='pd_ee_delta_pos',\n"
        "    robot_uids='panda', max_episode_steps=100, source_actor='peg', target_actor=None,\n"
        "    cloud_actors=('peg',), expected_segmentation_ids={'peg': 18}, "
        "planner_yield=0.9, table_order=0)\n"
    )
    spec = importlib.util.spec_from_file_location(
        "copied_tasks", package / "__init__.py", submodule_search_locations=[str(package)]
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules["copied_tasks"] = module
    try:
        spec.loader.exec_module(module)
        assert module.ALL_TASKS == ("LiftPeg-v1", "StackCube-v1")
        assert module.PLANNED_TASKS == ("LiftPeg-v1", "StackCube-v1")
        assert module.PAPER_DEMO_COUNTS == {"LiftPeg-v1": 30, "StackCube-v1": 30}
        assert module.get_task_spec("LiftPeg-v1").contact_tool == "left finger pad"
    finally:
        for name in [m for m in sys.modules if m == "copied_tasks" or m.startswith("copied_tasks.")]:
            del sys.modules[name]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"contact_event": "slide"}, "contact_event='slide'"),
        ({"contact_event": "poke"}, "tool_actor"),
        ({"scripted_solution": object}, "exactly one demonstrator"),
        ({"planner_yield": None}, "exactly one demonstrator"),
        ({"control_mode": "pd_ee_target"}, "control_mode='pd_ee_target'"),
    ],
)
def test_a_wrong_task_definition_fails_when_its_file_is_imported(change, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(TASKS["StackCube-v1"], **change)
    assert isinstance(TASKS["StackCube-v1"], ManiSkillTaskSpec)
