"""Checkpoints: exact round trip of policy + processors, strict state-dict keys, the Hub push file list."""

import fnmatch
import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import huggingface_hub
import pytest
import torch
from lerobot.configs.default import DatasetConfig
from lerobot.configs.train import TrainPipelineConfig
from lerobot.policies.factory import make_pre_post_processors
from safetensors.torch import load_file, save_file

from lerobot_affordtraj.modeling_affordtraj import AffordTrajPolicy

from .helpers import (
    INFERENCE_FILES,
    assert_state_dict_keys_match,
    frame_observation,
    make_tiny_policy,
    training_batch,
)


def actions_for(policy, pre, post, dataset, seed=7, steps=10):
    policy.reset()
    gen = torch.Generator().manual_seed(seed)
    out = []
    for i in range(steps):
        noise = torch.randn(1, policy.config.horizon, 4, generator=gen)
        out.append(post(policy.select_action(pre(frame_observation(dataset, i)), noise=noise)))
    return torch.cat(out)


def trained_tiny_policy(dataset, steps=3):
    torch.manual_seed(0)
    policy, pre, post = make_tiny_policy(dataset)
    batch = pre(training_batch(dataset, policy))
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    for _ in range(steps):
        opt.zero_grad()
        policy.forward(batch)[0].backward()
        opt.step()
    return policy, pre, post


def test_round_trip_reproduces_actions_exactly(synthetic_dataset, tmp_path):
    policy, pre, post = trained_tiny_policy(synthetic_dataset)
    policy.save_pretrained(tmp_path)
    pre.save_pretrained(tmp_path)
    post.save_pretrained(tmp_path)
    assert INFERENCE_FILES <= {p.name for p in tmp_path.iterdir()}
    assert_state_dict_keys_match(policy, tmp_path)

    loaded = AffordTrajPolicy.from_pretrained(tmp_path, strict=True)
    pre2, post2 = make_pre_post_processors(loaded.config, pretrained_path=str(tmp_path))
    assert loaded.config.conditioning == policy.config.conditioning
    assert tuple(loaded.config.down_dims) == tuple(policy.config.down_dims)
    a = actions_for(policy, pre, post, synthetic_dataset)
    b = actions_for(loaded, pre2, post2, synthetic_dataset)
    assert torch.equal(a, b)
    # Same seed, same actions; another seed gives other actions (the comparison is not vacuous).
    assert not torch.equal(a, actions_for(policy, pre, post, synthetic_dataset, seed=8))


def test_key_check_catches_missing_and_unexpected_keys(synthetic_dataset, tmp_path):
    policy, _, _ = make_tiny_policy(synthetic_dataset)
    policy.save_pretrained(tmp_path)
    tensors = load_file(str(tmp_path / "model.safetensors"))
    dropped = next(iter(tensors))
    tensors.pop(dropped)
    tensors["model.not_a_parameter"] = torch.zeros(1)
    save_file(tensors, str(tmp_path / "model.safetensors"))
    with pytest.raises(AssertionError, match="missing keys"):
        assert_state_dict_keys_match(policy, tmp_path)
    with pytest.raises(RuntimeError):
        AffordTrajPolicy.from_pretrained(tmp_path, strict=True)


def test_push_uploads_every_file_inference_needs(synthetic_dataset, tmp_path, monkeypatch):
    policy, pre, post = trained_tiny_policy(synthetic_dataset, steps=1)
    policy.config.repo_id = "someone/affordtraj-test"
    uploads: list[dict] = []
    mirror = tmp_path / "hub"

    def fake_create_repo(self, repo_id, **kwargs):
        return SimpleNamespace(repo_id=repo_id)

    def fake_upload_folder(
        self, *, repo_id, folder_path, allow_patterns=None, ignore_patterns=None, **kwargs
    ):
        allow = [allow_patterns] if isinstance(allow_patterns, str) else allow_patterns
        ignore = [ignore_patterns] if isinstance(ignore_patterns, str) else (ignore_patterns or [])
        files = []
        for path in Path(folder_path).rglob("*"):
            rel = path.relative_to(folder_path).as_posix()
            if (
                path.is_file()
                and (allow is None or any(fnmatch.fnmatch(rel, p) for p in allow))
                and not any(fnmatch.fnmatch(rel, p) for p in ignore)
            ):
                files.append(rel)
                (mirror / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy(path, mirror / rel)
        uploads.append({"repo_id": repo_id, "files": sorted(files)})
        return SimpleNamespace(repo_url=SimpleNamespace(url=f"https://huggingface.co/{repo_id}"))

    monkeypatch.setattr(huggingface_hub.HfApi, "create_repo", fake_create_repo)
    monkeypatch.setattr(huggingface_hub.HfApi, "upload_folder", fake_upload_folder)
    # Model-card validation is a Hub request too (it POSTs the card to the Hub's validator).
    validated = []
    monkeypatch.setattr(huggingface_hub.RepoCard, "validate", lambda self, **kw: validated.append(self))

    cfg = TrainPipelineConfig(
        dataset=DatasetConfig(repo_id=synthetic_dataset.repo_id, root=str(synthetic_dataset.root)),
        policy=policy.config,
    )
    policy.push_model_to_hub(cfg, dataset_meta=synthetic_dataset.meta)
    pre.push_to_hub(policy.config.repo_id)
    post.push_to_hub(policy.config.repo_id)

    assert len(validated) == 1 and "affordtraj" in str(validated[0])
    # Our card (through LeRobot's generate_model_card hook), not LeRobot's generic one.
    card = (mirror / "README.md").read_text()
    assert 'pip install "lerobot_policy_affordtraj==' in card and "import lerobot_policy_affordtraj" in card
    assert "lerobot-eval --policy.path=someone/affordtraj-test" in card
    assert f"`{synthetic_dataset.repo_id}`" in card and "| conditioning | `full` |" in card
    assert "AffordTrajDP: Dynamic Affordance-Guided Visuomotor Policy Learning" in card and "@article" in card
    assert "python lerobot/scripts/train.py" not in card  # LeRobot's generic template
    assert [u["repo_id"] for u in uploads] == ["someone/affordtraj-test"] * 3
    pushed = {f for u in uploads for f in u["files"]}
    assert INFERENCE_FILES | {"train_config.json", "README.md"} <= pushed, sorted(pushed)
    # The uploaded files alone restore the same policy.
    loaded = AffordTrajPolicy.from_pretrained(mirror, strict=True)
    pre2, post2 = make_pre_post_processors(loaded.config, pretrained_path=str(mirror))
    assert torch.equal(
        actions_for(policy, pre, post, synthetic_dataset, steps=3),
        actions_for(loaded, pre2, post2, synthetic_dataset, steps=3),
    )


def test_model_card_with_results_and_metadata(synthetic_dataset):
    """The card the quickstart writes beside its checkpoint: measured success with its interval and seeds."""
    from huggingface_hub import ModelCard

    from lerobot_affordtraj.model_card import build_model_card

    policy, _, _ = make_tiny_policy(synthetic_dataset, conditioning="dp3")
    results = [
        {
            "task": "PushCube-v1",
            "successes": 40,
            "episodes": 50,
            "wilson95": [0.6696, 0.8876],
            "eval_seeds": [10000, 10049],
        }
    ]
    card = build_model_card(policy.config, "local/pushcube", results=results)
    text = str(card)
    assert "| PushCube-v1 | 40/50 = 80 % | 67.0–88.8 % | 10000–10049 |" in text
    assert "--env.type=maniskill --env.task=PushCube-v1" in text and "DP3 baseline" in text
    data = ModelCard(text).data
    assert (
        data.library_name == "lerobot"
        and data.license == "apache-2.0"
        and data.datasets == ["local/pushcube"]
    )
    assert {"affordtraj", "conditioning-dp3"} <= set(data.tags)


def test_quickstart_writes_the_card_into_its_checkpoint(synthetic_dataset, tmp_path):
    from huggingface_hub import ModelCard

    from lerobot_affordtraj.cli.quickstart import write_model_card

    policy, _, _ = make_tiny_policy(synthetic_dataset)
    policy.save_pretrained(tmp_path)
    result = {
        "task": "PushCube-v1",
        "successes": 47,
        "episodes": 50,
        "wilson95": [0.838, 0.979],
        "eval_seeds": [10000, 10049],
    }
    path = write_model_card(tmp_path, "local/pushcube", result)
    card = ModelCard.load(path)
    assert "47/50 = 94 %" in card.text and card.data.datasets == ["local/pushcube"]
    assert AffordTrajPolicy.from_pretrained(tmp_path).config.conditioning == "full"


def _truncate(path, keep=0.5):
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def _damage(ckpt, case):
    """Apply one damage to a saved checkpoint directory; returns (what to load, text the error must name)."""
    if case == "truncated weights":
        _truncate(ckpt / "model.safetensors")
        return ckpt, "model.safetensors"
    if case == "empty processor state":
        name = "policy_preprocessor_step_4_normalizer_processor.safetensors"
        (ckpt / name).write_bytes(b"")
        return ckpt, name
    if case == "malformed config.json":
        text = (ckpt / "config.json").read_text()
        (ckpt / "config.json").write_text(text[: len(text) // 2])
        return ckpt, "config.json"
    if case == "malformed processor json":
        (ckpt / "policy_postprocessor.json").write_text("{not json")
        return ckpt, "policy_postprocessor.json"
    if case == "another policy type":
        config = json.loads((ckpt / "config.json").read_text())
        config["type"] = "diffusion"
        (ckpt / "config.json").write_text(json.dumps(config))
        return ckpt, "'diffusion'"
    if case == "missing weights":
        (ckpt / "model.safetensors").unlink()
        return ckpt, "has no model.safetensors"
    if case == "missing local directory":
        return (
            ckpt.parent / "outputs" / "train" / "checkpoints" / "last" / "pretrained_model",
            "does not exist",
        )
    if case == "file instead of directory":
        return ckpt / "config.json", "is a file"
    raise AssertionError(case)


DAMAGES = [
    "truncated weights",
    "empty processor state",
    "malformed config.json",
    "malformed processor json",
    "another policy type",
    "missing weights",
    "missing local directory",
    "file instead of directory",
]


@pytest.mark.parametrize("case", DAMAGES)
def test_damaged_checkpoint_is_reported_by_file(synthetic_dataset, tmp_path, case):
    policy, pre, post = make_tiny_policy(synthetic_dataset)
    ckpt = tmp_path / "pretrained_model"
    for part in (policy, pre, post):
        part.save_pretrained(ckpt)
    target, named = _damage(ckpt, case)
    expected = FileNotFoundError if case.startswith("missing") else ValueError
    with pytest.raises(expected) as err:
        AffordTrajPolicy.from_pretrained(target)
    assert named in str(err.value), str(err.value)


def test_relative_path_that_is_not_there_is_not_taken_for_a_hub_id(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "outputs").mkdir()
    with pytest.raises(FileNotFoundError, match="No checkpoint directory outputs/run"):
        AffordTrajPolicy.from_pretrained("outputs/run")


def test_truncated_memory_file_is_reported_by_file(memory_file, tmp_path):
    from lerobot_affordtraj.affordance.memory import load_memory

    broken = tmp_path / "memory.safetensors"
    broken.write_bytes(Path(memory_file).read_bytes()[:100])
    with pytest.raises(
        ValueError, match=r"memory\.safetensors \(100 bytes\) is not a readable safetensors file"
    ):
        load_memory(broken)


def test_pose_rotation_reference_is_stored_and_old_checkpoints_keep_velocity(synthetic_dataset, tmp_path):
    """New pose models start "auto" (the training chooses "hold" or "velocity" and stores the choice in the
    weights); a loaded checkpoint's config names the chosen reference, and a checkpoint re-saved with that
    config loads too; weights saved before the option (no `rotation_reference_code`) load as the "velocity"
    reference they were trained with, and the loaded config says the same."""
    policy, _, _ = make_tiny_policy(synthetic_dataset)
    assert policy.model.pose_model.rotation_reference == "auto" == policy.config.pose_rotation_reference
    policy.model.pose_model.rotation_reference_code.fill_(1)  # what the training does when "hold" wins
    policy.save_pretrained(tmp_path)
    loaded = AffordTrajPolicy.from_pretrained(tmp_path, strict=True)
    assert loaded.model.pose_model.rotation_reference == "hold" == loaded.config.pose_rotation_reference
    loaded.save_pretrained(tmp_path / "resaved")
    assert json.loads((tmp_path / "resaved" / "config.json").read_text())["pose_rotation_reference"] == "hold"
    resaved = AffordTrajPolicy.from_pretrained(tmp_path / "resaved", strict=True)
    assert resaved.model.pose_model.rotation_reference == "hold"
    tensors = load_file(str(tmp_path / "model.safetensors"))
    del tensors["model.pose_model.rotation_reference_code"]
    save_file(tensors, str(tmp_path / "model.safetensors"))
    old = AffordTrajPolicy.from_pretrained(tmp_path, strict=True)
    assert old.model.pose_model.rotation_reference == "velocity" == old.config.pose_rotation_reference


def test_pose_prediction_type_is_stored_and_old_checkpoints_keep_epsilon(synthetic_dataset, tmp_path):
    """The pose model's prediction type is in its weights; weights saved before the option (no
    `prediction_type_code`) load as the noise prediction they were trained with, scheduler and config too."""
    policy, _, _ = make_tiny_policy(synthetic_dataset, pose_prediction_type="sample")
    assert policy.model.pose_model.scheduler.config.prediction_type == "sample"
    policy.save_pretrained(tmp_path)
    new = AffordTrajPolicy.from_pretrained(tmp_path, strict=True)
    assert new.model.pose_model.prediction_type == "sample" == new.config.pose_prediction_type
    tensors = load_file(str(tmp_path / "model.safetensors"))
    del tensors["model.pose_model.prediction_type_code"]
    save_file(tensors, str(tmp_path / "model.safetensors"))
    old = AffordTrajPolicy.from_pretrained(tmp_path, strict=True)
    assert old.model.pose_model.prediction_type == "epsilon" == old.config.pose_prediction_type
    assert old.model.pose_model.scheduler.config.prediction_type == "epsilon"


def test_fields_a_checkpoint_predates_load_with_the_values_it_was_trained_with(synthetic_dataset, tmp_path):
    """A `config.json` saved before a field existed loads with the value it was trained with
    (`LEGACY_FIELD_VALUES`), not today's default: directly, and as `lerobot-eval --policy.path` does (the
    config parsed with today's defaults first). The state-velocity condition would otherwise build a wider
    pose denoiser than the weights."""
    import json

    from lerobot.configs import PreTrainedConfig

    from lerobot_affordtraj.configuration_affordtraj import LEGACY_FIELD_VALUES

    policy, _, _ = make_tiny_policy(synthetic_dataset, **LEGACY_FIELD_VALUES)
    policy.save_pretrained(tmp_path)
    saved = json.loads((tmp_path / "config.json").read_text())
    for name in LEGACY_FIELD_VALUES:
        del saved[name]
    (tmp_path / "config.json").write_text(json.dumps(saved))
    parsed = PreTrainedConfig.from_pretrained(tmp_path)
    assert parsed.pose_condition_on_state_velocity  # today's default, wrong for these weights
    for config in (None, parsed):
        old = AffordTrajPolicy.from_pretrained(tmp_path, config=config, strict=True)
        assert {k: getattr(old.config, k) for k in LEGACY_FIELD_VALUES} == LEGACY_FIELD_VALUES
        assert old.model.pose_model.prediction_type == "epsilon"
    new, _, _ = make_tiny_policy(synthetic_dataset)  # today's defaults survive a save and load
    new.save_pretrained(tmp_path / "new")
    loaded = AffordTrajPolicy.from_pretrained(tmp_path / "new", strict=True)
    assert loaded.config.pose_condition_on_state_velocity and loaded.config.pose_loss_repeats == 16
