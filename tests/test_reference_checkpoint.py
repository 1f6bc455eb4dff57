"""A checkpoint saved by an earlier version (committed under tests/data, made by
`tests/data/make_reference_checkpoint.py` with the real `lerobot-train`) still loads with today's code and
chooses the same actions on the recorded episode: refactorings must not change what saved checkpoints do."""

from pathlib import Path

import torch
from lerobot.policies.factory import make_pre_post_processors
from safetensors import safe_open

from lerobot_affordtraj.modeling_affordtraj import AffordTrajPolicy

DATA = Path(__file__).parent / "data"

#: Float tolerance across machines (the same machine reproduces the actions bit for bit).
ATOL = 1e-5


def load_io(
    path: Path = DATA / "reference_io.safetensors",
) -> tuple[list[dict[str, torch.Tensor]], list[torch.Tensor], dict[str, str]]:
    """The recorded observations (as the preprocessor receives them, minus "task") and actions, and
    metadata."""
    with safe_open(str(path), "pt") as f:
        meta = f.metadata()
        tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 (safe_open has no __iter__)
    camera = {k.removeprefix("camera/"): v for k, v in tensors.items() if k.startswith("camera/")}
    camera["observation.images.top"] = camera["observation.images.top"].float() / 255
    frames, actions = [], []
    for t in range(int(meta["frames"])):
        frame = {k.split("/", 1)[1]: v for k, v in tensors.items() if k.startswith(f"{t}/")}
        actions.append(frame.pop("action"))
        frames.append({**frame, **camera})
    return frames, actions, meta


def test_a_committed_checkpoint_loads_and_acts_as_when_it_was_saved():
    checkpoint = DATA / "reference_checkpoint"
    frames, expected, meta = load_io()
    policy = AffordTrajPolicy.from_pretrained(checkpoint, strict=True)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    torch.manual_seed(0)
    worst = 0.0
    for t, (frame, action) in enumerate(zip(frames, expected, strict=True)):
        got = post(policy.select_action(pre({**frame, "task": [meta["task"]]})))
        assert got.shape == action.shape, f"frame {t}"
        worst = max(worst, float((got - action).abs().max()))
    anchor = next(s for s in pre.steps if type(s).__name__ == "AffordTrajAnchorStep").anchors[0]
    print(f"max |action - recorded| over {len(frames)} frames: {worst:.2e} (anchor via {anchor.method})")
    assert anchor.method == "transfer"
    assert worst <= ATOL, (
        f"actions differ from the ones recorded at commit {meta['made_at_commit']} by {worst:.2e}"
    )
