"""The LeRobotDataset features of an affordtraj dataset and of its memory dataset, defined once for every
converter (ManiSkill demos, real-arm enrichment)."""

from .constants import (
    ACTION,
    OBS_AFFORDANCE_TRAJECTORY,
    OBS_CONTACT_POINT,
    OBS_ENV_STATE,
    OBS_INITIAL_OBJECT_POSE,
    OBS_OBJECT_CENTER,
    OBS_OBJECT_POSE,
    OBS_OBJECT_POSE_TRAJECTORY,
    OBS_POINTCLOUD,
    OBS_STATE,
    OBS_TARGET_POSE,
    POSE_NAMES,
    CameraKeys,
)

XYZ = ["x", "y", "z"]


#: Names of `observation.environment_state`'s entries: the object's pose, then the target frame's.
ENV_STATE_NAMES = [f"object_{n}" for n in POSE_NAMES] + [f"target_{n}" for n in POSE_NAMES]


def affordtraj_features(
    num_points: int,
    state_names: list[str],
    action_names: list[str],
    horizon: int,
    privileged_state: bool = False,
) -> dict:
    """Point cloud (N, 6), state, object / target pose, object centre, contact point, the H future poses and
    contact points, action; with `privileged_state` also `observation.environment_state` (14,) for a
    reference learner."""
    features = {
        OBS_POINTCLOUD: {"dtype": "float32", "shape": (num_points, 6), "names": None},
        OBS_STATE: {"dtype": "float32", "shape": (len(state_names),), "names": list(state_names)},
        OBS_OBJECT_POSE: {"dtype": "float32", "shape": (7,), "names": POSE_NAMES},
        OBS_INITIAL_OBJECT_POSE: {"dtype": "float32", "shape": (7,), "names": POSE_NAMES},
        OBS_TARGET_POSE: {"dtype": "float32", "shape": (7,), "names": POSE_NAMES},
        OBS_OBJECT_CENTER: {"dtype": "float32", "shape": (3,), "names": XYZ},
        OBS_CONTACT_POINT: {"dtype": "float32", "shape": (3,), "names": XYZ},
        OBS_OBJECT_POSE_TRAJECTORY: {"dtype": "float32", "shape": (horizon, 7), "names": None},
        OBS_AFFORDANCE_TRAJECTORY: {"dtype": "float32", "shape": (horizon, 3), "names": None},
        ACTION: {"dtype": "float32", "shape": (len(action_names),), "names": list(action_names)},
    }
    if privileged_state:
        features[OBS_ENV_STATE] = {
            "dtype": "float32",
            "shape": (len(ENV_STATE_NAMES),),
            "names": ENV_STATE_NAMES,
        }
    return features


def memory_features(camera: str, height: int, width: int) -> dict:
    """One RGB-D frame per demo (image, depth, segmentation, K, extrinsics) + contact and pose: the input of
    `affordtraj-build-memory`. Depth is stored as LeRobot stores it (`CameraKeys.image_depth`: a lossless
    depth-map image in millimetres, written with `geometry.camera.depth_to_millimetres`)."""
    keys = CameraKeys(camera)
    return {
        keys.image: {"dtype": "image", "shape": (height, width, 3), "names": ["height", "width", "channels"]},
        keys.image_depth: {
            "dtype": "image",
            "shape": (height, width, 1),
            "names": ["height", "width", "channels"],
            "info": {"is_depth_map": True},
        },
        keys.segmentation: {"dtype": "float32", "shape": (height, width), "names": None},
        keys.intrinsics: {"dtype": "float32", "shape": (3, 3), "names": None},
        keys.cam_to_world: {"dtype": "float32", "shape": (4, 4), "names": None},
        OBS_CONTACT_POINT: {"dtype": "float32", "shape": (3,), "names": XYZ},
        OBS_OBJECT_POSE: {"dtype": "float32", "shape": (7,), "names": POSE_NAMES},
    }
