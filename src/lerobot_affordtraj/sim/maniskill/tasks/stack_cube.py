"""StackCube-v1: stack cube A on cube B (target frame: cube B's current pose). ManiSkill's motion planner
demonstrates it; its demos need up to ~125 steps, so the step cap is 200.
"""

from .spec import ManiSkillTaskSpec

SPEC = ManiSkillTaskSpec(
    env_id="StackCube-v1",
    description="Pick up the red cube and stack it on top of the green cube.",
    control_mode="pd_ee_delta_pos",
    robot_uids="panda",
    max_episode_steps=200,
    source_actor="cubeA",
    target_actor="cubeB",
    cloud_actors=("cubeA", "cubeB"),
    expected_segmentation_ids={"cubeA": 18, "cubeB": 19},
    contact_event="grasp",
    paper_demo_count=30,
    planner_yield=0.85,  # measured: docs/design/maniskill_tasks.md
    table_order=3,
)
