"""PegInsertionSide-v1: insert the peg sideways into the box's hole (target frame: the box). Base + hand
camera (`panda_wristcam`): the arm can fill the whole base view. ManiSkill's motion planner demonstrates it.
"""

from .spec import ManiSkillTaskSpec

SPEC = ManiSkillTaskSpec(
    env_id="PegInsertionSide-v1",
    description="Insert the orange end of the peg sideways into the hole of the box.",
    control_mode="pd_ee_delta_pose",
    robot_uids="panda_wristcam",
    max_episode_steps=300,
    source_actor="peg",
    target_actor="box",
    cloud_actors=("peg", "box"),
    expected_segmentation_ids={"peg": 18, "box": 19},
    contact_event="grasp",
    paper_demo_count=50,
    planner_yield=0.8,  # measured: docs/design/maniskill_tasks.md
    table_order=1,
)
