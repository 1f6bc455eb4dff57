"""Feature keys and conventions shared by every part of lerobot-affordtraj (defined once, here).

Frames and conventions
----------------------
* All conditioning geometry (point cloud xyz, contact point, affordance trajectory, object poses) is
  expressed in one frame: the frame the point cloud is in (the robot base / world frame in ManiSkill3,
  the calibrated robot base frame on real arms).
* Poses are 7-vectors ``[x, y, z, qw, qx, qy, qz]``: translation then a unit quaternion in **wxyz**
  order (ManiSkill3's `raw_pose` convention). Quaternions are sign-canonical (qw >= 0).
* Point clouds are ``(N, 6)`` float32 rows ``[x, y, z, r, g, b]`` with rgb in [0, 1].
"""

from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

POLICY_TYPE = "affordtraj"

#: (N, 6) fused, cropped, farthest-point-sampled point cloud, [x y z r g b].
OBS_POINTCLOUD = "observation.pointcloud"
#: (S,) proprioception (joint positions, TCP pose, ... task dependent).
OBS_STATE = OBS_STATE  # noqa: PLW0127  (LeRobot's key, re-exported with its doc comment)
#: (3,) static anchor contact point c on the target object, point-cloud frame (+Contact, full).
OBS_CONTACT_POINT = "observation.contact_point"
#: (3,) centre of the target object, point-cloud frame (+Center baseline).
OBS_OBJECT_CENTER = "observation.object_center"
#: (H, 3) dynamic affordance trajectory tau = [T_{t+k} c~], k = 1..H, point-cloud frame. The policy
#: computes it itself (from the pose model at inference); datasets may carry it as a label.
OBS_AFFORDANCE_TRAJECTORY = "observation.affordance_trajectory"
#: (H, 7) ground-truth future object poses T_{t+k}, k = 1..H, point-cloud frame (training only).
OBS_OBJECT_POSE_TRAJECTORY = "observation.object_pose_trajectory"
#: (3,) the gripper's (TCP's) position, point-cloud frame: read from `observation.state` by the preprocessor
#: (`affordtraj_gripper_point`, `--policy.gripper_state_index`) for `--policy.pointcloud_frame=gripper`;
#: never a dataset feature.
OBS_GRIPPER_POINT = "observation.gripper_point"
#: (K, 3) points the state holds (e.g. PickCube's goal), point-cloud frame, read from the state by the same
#: step (`--policy.gripper_state_points`): the model gives them to the state MLP relative to the gripper.
OBS_STATE_POINTS = "observation.state_points"
#: (7,) current pose of the manipulated (source) object, point-cloud frame.
OBS_OBJECT_POSE = "observation.object_pose"
#: (7,) pose of the manipulated object at the episode's first frame, point-cloud frame: where AffordDP's
#: one-shot transfer happens (its contact is held there). Datasets carry it; at inference the anchor step
#: writes the first tracked pose.
OBS_INITIAL_OBJECT_POSE = "observation.initial_object_pose"
#: (7,) pose of the target-object frame, point-cloud frame (eq:src_in_tgt). Single-object tasks: the
#: object's pose at the episode's first frame; two-object tasks: the target object's current pose.
OBS_TARGET_POSE = "observation.target_pose"

#: (14,) privileged simulator state for reference learners (LeRobot's key): the source object's pose then the
#: target frame's (`OBS_OBJECT_POSE`, `OBS_TARGET_POSE`). No affordtraj method reads it.
OBS_ENV_STATE = OBS_ENV_STATE  # noqa: PLW0127

#: (1,) control steps since the episode started (0 at reset). Envs that hand it over let the
#: preprocessor see episode starts (`lerobot-eval` never resets processors).
OBS_EPISODE_STEP = "observation.episode_step"

ACTION = ACTION  # noqa: PLW0127  (LeRobot's key, re-exported with its doc comment)

#: Retrieval image encoders (`affordance.image_encoders.make_image_encoder`).
IMAGE_ENCODERS = ("color_shape", "clip")
#: Contact-transfer correspondence matchers (`affordance.transfer.make_matcher`).
MATCHERS = ("sift_ransac", "dinov2")

POSE_DIM = 7
#: Names of the 7 pose entries (dataset feature names).
POSE_NAMES = ["x", "y", "z", "qw", "qx", "qy", "qz"]
POINT_DIM = 6

#: Keys whose last dimension is an xyz point in the point-cloud frame.
POINT_KEYS = (
    OBS_CONTACT_POINT,
    OBS_OBJECT_CENTER,
    OBS_AFFORDANCE_TRAJECTORY,
    OBS_GRIPPER_POINT,
    OBS_STATE_POINTS,
)
#: Inputs the preprocessor derives from other inputs (never read from a dataset).
DERIVED_KEYS = (OBS_GRIPPER_POINT, OBS_STATE_POINTS)
#: Keys whose last dimension is a 7-D pose (xyz + wxyz quaternion).
POSE_KEYS = (OBS_OBJECT_POSE_TRAJECTORY, OBS_OBJECT_POSE, OBS_TARGET_POSE, OBS_INITIAL_OBJECT_POSE)


class CameraKeys:
    """Observation keys of one RGB-D camera named `name` (LeRobot's naming: `observation.images.<cam>`
    for colour, `<cam>_depth` next to it as LeRobot's robots do).

    Attributes:
        image: (3, H, W) float in [0, 1] (LeRobot's image layout after `preprocess_observation`).
        depth: (H, W) or (H, W, 1) metric depth in metres; 0 = no return. The processors' working key.
        image_depth: depth as LeRobot records and stores it (a robot's `<cam>_depth`, a dataset's depth-map
            feature, `info.is_depth_map`): (H, W, 1) uint16 millimetres in, (1, H, W) float millimetres out
            of a LeRobotDataset. Converted to `depth` (metres) where it enters a processor.
        segmentation: (H, W) integer actor/instance ids (simulation, or a segmentation model).
        mask: (H, W) target-object mask (bool or {0, 1}); used instead of `segmentation` when present.
        intrinsics: (3, 3) pinhole K.
        cam_to_world: (4, 4) camera-to-point-cloud-frame transform, OpenCV camera axes.
    """

    def __init__(self, name: str):
        self.name = name
        self.image = f"observation.images.{name}"
        self.depth = f"observation.{name}_depth"
        self.image_depth = f"observation.images.{name}_depth"
        self.segmentation = f"observation.{name}_segmentation"
        self.mask = f"observation.{name}_mask"
        self.intrinsics = f"observation.{name}_intrinsics"
        self.cam_to_world = f"observation.{name}_cam_to_world"
