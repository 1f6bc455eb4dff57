"""PlugCharger-v1: plug the charger into the receptacle (target frame: the receptacle). Base + hand camera;
the planner's own joint-position control (its insertion leaves millimetres). Motion-planned demos.
"""

from .spec import ManiSkillTaskSpec

SPEC = ManiSkillTaskSpec(
    env_id="PlugCharger-v1",
    description="Pick up the charger and plug it into the receptacle.",
    control_mode="pd_joint_pos",
    robot_uids="panda_wristcam",
    max_episode_steps=300,
    source_actor="charger",
    target_actor="receptacle",
    cloud_actors=("charger", "receptacle"),
    expected_segmentation_ids={"charger": 18, "receptacle": 19},
    contact_event="grasp",
    paper_demo_count=50,
    planner_yield=0.75,  # measured: docs/design/maniskill_tasks.md
    table_order=2,
)
