"""AffordTrajConfig: paper defaults, presets, validation, registration and a light plugin import."""

import subprocess
import sys

import pytest

from lerobot_affordtraj.configuration_affordtraj import CONDITIONING_MODES, AffordTrajConfig
from lerobot_affordtraj.processors.anchor_step import AffordTrajAnchorStep, AnchorSettings


def test_defaults_are_the_papers_implementation_details():
    cfg = AffordTrajConfig(device="cpu")
    assert (cfg.n_obs_steps, cfg.horizon, cfg.n_action_steps) == (2, 16, 8)
    assert cfg.down_dims == (512, 1024, 2048) and cfg.diffusion_step_embed_dim == 128
    assert (cfg.kernel_size, cfg.n_groups, cfg.use_film_scale_modulation) == (5, 8, True)
    assert (cfg.num_train_timesteps, cfg.beta_schedule, cfg.beta_start, cfg.beta_end) == (
        100,
        "squaredcos_cap_v2",
        1e-4,
        0.02,
    )
    assert cfg.num_inference_steps == 10 and cfg.prediction_type == "epsilon"
    assert cfg.pointcloud_encoder_dims == (64, 128, 256) and cfg.pointcloud_feature_dim == 64
    assert cfg.static_affordance_hidden_dim == 256 and cfg.affordance_horizon == 4
    assert (
        cfg.trajectory_num_layers,
        cfg.trajectory_num_heads,
        cfg.trajectory_d_model,
        cfg.trajectory_ff_dim,
        cfg.trajectory_dropout,
    ) == (2, 2, 64, 256, 0.1)
    assert cfg.push_to_hub is False and cfg.conditioning == "full"
    assert cfg.type == "affordtraj"


def test_small_preset_fills_only_unset_fields():
    small = AffordTrajConfig(preset="small", device="cpu")
    assert small.down_dims == (64, 128, 256) and small.diffusion_step_embed_dim == 64
    explicit = AffordTrajConfig(preset="small", down_dims=(32, 64), diffusion_step_embed_dim=32, device="cpu")
    assert explicit.down_dims == (32, 64) and explicit.diffusion_step_embed_dim == 32


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"preset": "huge"}, "`preset` must be one of"),
        ({"conditioning": "center+traj"}, "`conditioning` must be one of"),
        ({"prediction_type": "v_prediction"}, "`prediction_type`"),
        ({"horizon": 10}, "multiple of 2 \\*\\* \\(len\\(down_dims\\) - 1\\)"),
        ({"n_action_steps": 16}, "`n_action_steps`"),
        ({"num_inference_steps": 0}, "`num_inference_steps`"),
        ({"trajectory_num_heads": 0}, "`trajectory_num_heads` must be >= 1"),
        ({"pose_velocity_divisor": 0.0}, "`pose_velocity_divisor` must be > 0"),
        ({"anchor_matcher": "sift"}, "`anchor_matcher` must be one of"),
        ({"anchor_image_encoder": "resnet"}, "`anchor_image_encoder` must be one of"),
        ({"anchor_image_encoder": "clip"}, "needs `anchor_image_encoder_path`"),
        ({"anchor_matcher": "dinov2"}, "needs `anchor_matcher_path`"),
        ({"anchor_mode": "oracle"}, "`anchor_mode`"),
        ({"anchor_transfer_fallback": "skip"}, "`anchor_transfer_fallback`"),
        ({"affordance_memory_path": "m.safetensors"}, "needs `anchor_camera`.*anchor_camera=base_camera"),
    ],
)
def test_bad_config_values_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AffordTrajConfig(device="cpu", **kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"episode_start_jump": -1.0}, "`anchor_episode_start_jump` must be >= 0"),
        (
            {"camera_intrinsics": [[1.0, 0.0], [0.0, 1.0]]},
            "`anchor_camera_intrinsics` must be a \\(3, 3\\) matrix",
        ),
        ({"mode": "oracle"}, "`anchor_mode` must be one of"),
    ],
)
def test_bad_anchor_settings_raise(kwargs, match):
    """The anchor options are validated in one place, `AnchorSettings`, for the config and the step alike."""
    with pytest.raises(ValueError, match=match):
        AnchorSettings(**kwargs)
    with pytest.raises(ValueError, match=match):
        AffordTrajAnchorStep(**kwargs)  # flat, as in a step JSON saved before the settings were grouped


def test_config_anchor_fields_are_the_anchor_settings():
    """Every `anchor_<name>` config field is an `AnchorSettings` field with the same default, and
    `config.anchor` carries the values the step gets."""
    from dataclasses import MISSING, fields

    defaults = {f.name: f.default for f in fields(AnchorSettings)}
    config_fields = {
        f.name.removeprefix("anchor_"): f for f in fields(AffordTrajConfig) if f.name.startswith("anchor_")
    }
    assert config_fields and set(config_fields) <= set(defaults)
    for name, f in config_fields.items():
        assert f.default is not MISSING and f.default == defaults[name], name
    cfg = AffordTrajConfig(
        device="cpu", anchor_mode="privileged", anchor_camera="top", anchor_target_segmentation_ids=(18,)
    )
    assert cfg.anchor == AnchorSettings(mode="privileged", camera="top", target_segmentation_ids=(18,))
    from lerobot_affordtraj.processor_affordtraj import make_anchor_step

    assert make_anchor_step(cfg).settings == cfg.anchor


def test_anchor_step_json_round_trip_and_flat_legacy_json():
    """The step's JSON holds its settings as one dict; JSON saved before that (flat `mode`, `camera`, ...)
    loads into the same settings."""
    import json

    step = AffordTrajAnchorStep(
        settings=AnchorSettings(mode="privileged", camera="top", target_segmentation_ids=(18,)),
        replay_horizon=8,
    )
    config = json.loads(json.dumps(step.get_config()))
    assert config["settings"]["mode"] == "privileged" and "mode" not in config
    assert AffordTrajAnchorStep(**config).settings == step.settings
    legacy = {k: v for k, v in config.items() if k != "settings"} | config["settings"]
    loaded = AffordTrajAnchorStep(**legacy)
    assert loaded.settings == step.settings and loaded.replay_horizon == 8


def test_conditioning_modes_cover_the_papers_baselines():
    assert set(CONDITIONING_MODES) == {"dp3", "center", "contact", "traj", "spot", "afforddp", "full"}
    assert CONDITIONING_MODES["afforddp"].static_held and not CONDITIONING_MODES["afforddp"].has_pose_model
    # +Traj carries the object centre, AffordTrajDP the contact point; SPOT sees the poses themselves
    assert CONDITIONING_MODES["traj"].anchor_key == "observation.object_center"
    assert CONDITIONING_MODES["full"].anchor_key == "observation.contact_point"
    assert CONDITIONING_MODES["spot"].trajectory == "pose" and CONDITIONING_MODES["spot"].anchor_key is None


def test_cli_parses_preset_and_conditioning():
    import draccus
    from lerobot.configs.train import TrainPipelineConfig

    train = draccus.parse(
        TrainPipelineConfig,
        args=[
            "--dataset.repo_id=x/y",
            "--policy.type=affordtraj",
            "--policy.preset=small",
            "--policy.conditioning=dp3",
            "--policy.device=cpu",
        ],
    )
    cfg = train.policy
    assert isinstance(cfg, AffordTrajConfig) and cfg.down_dims == (64, 128, 256) and cfg.conditioning == "dp3"


def test_plugin_import_is_light_and_registers():
    """The plugin adds no heavy module to what LeRobot's CLIs import anyway (lerobot itself may pull
    transformers in when it is installed)."""
    code = (
        "import sys\n"
        "import lerobot.configs.policies, lerobot.processor, lerobot.optim\n"
        "before = set(sys.modules)\n"
        "import lerobot_policy_affordtraj\n"
        "from lerobot.configs.policies import PreTrainedConfig\n"
        "from lerobot.processor import ProcessorStepRegistry\n"
        "assert 'affordtraj' in PreTrainedConfig.get_known_choices()\n"
        "assert 'affordtraj_geometry_normalizer' in ProcessorStepRegistry.list()\n"
        "added = {m.split('.')[0] for m in set(sys.modules) - before}\n"
        "heavy = added & {'mani_skill', 'sapien', 'transformers', 'pyrealsense2', 'rtde_control',"
        " 'rtde_receive', 'grpc', 'open3d', 'cv2',"
        " 'diffusers'}\n"
        "assert not heavy, heavy\n"
        "assert 'lerobot_affordtraj.modeling_affordtraj' not in sys.modules\n"
        "print(sorted(added))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    assert "lerobot_affordtraj" in out
