"""AffordTrajConfig: paper defaults, presets, validation, registration and a light plugin import."""

import subprocess
import sys

import pytest

from lerobot_affordtraj.configuration_affordtraj import CONDITIONING_MODES, AffordTrajConfig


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
        "heavy = added & {'mani_skill', 'sapien', 'transformers', 'pyrealsense2', 'rtde_control', 'rtde_receive', 'grpc', 'open3d', 'cv2',"
        " 'diffusers'}\n"
        "assert not heavy, heavy\n"
        "assert 'lerobot_affordtraj.modeling_affordtraj' not in sys.modules\n"
        "print(sorted(added))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    assert "lerobot_affordtraj" in out
