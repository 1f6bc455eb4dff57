"""Checks of the files we load (checkpoints, memories), so a damaged file is reported by its path and what is
wrong with it instead of as a raw `SafetensorError` / `JSONDecodeError` from deep inside a library.

`AffordTrajPolicy.from_pretrained` and `load_memory` call these before handing the files to LeRobot or
safetensors; LeRobot itself is not patched.
"""

import json
from pathlib import Path

from safetensors import SafetensorError, safe_open

POLICY_TYPE = "affordtraj"
WEIGHTS = "model.safetensors"
CONFIG = "config.json"
#: `from_pretrained` keyword arguments that say how to fetch a Hub checkpoint's files.
HUB_KWARGS = ("revision", "cache_dir", "token", "local_files_only", "force_download", "proxies")


def read_json(path: Path, what: str) -> dict:
    """Parse `path`, or raise ValueError naming the file, the position of the error and the fix."""
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as e:
        raise ValueError(
            f"{path}: malformed JSON ({e.msg} at line {e.lineno}, column {e.colno}); the {what} is "
            "damaged (an interrupted write or a hand edit?): re-save or re-download it."
        ) from None
    except UnicodeDecodeError:
        raise ValueError(
            f"{path}: not a text file; the {what} should be JSON: re-save or re-download it."
        ) from None


def check_safetensors(path: Path, what: str) -> None:
    """Open `path`'s header (cheap) or raise ValueError naming the file: truncated, empty or not
    safetensors."""
    try:
        with safe_open(str(path), framework="pt") as f:
            f.keys()
    except SafetensorError as e:
        size = Path(path).stat().st_size
        raise ValueError(
            f"{path} ({size} bytes) is not a readable safetensors file ({e}); the {what} is truncated "
            "or corrupt (an interrupted copy or download?): re-save or re-download it."
        ) from None


def looks_like_local_path(name: str) -> bool:
    """A name that cannot be a Hub repo id ("user/model"): absolute, relative with ./ ../ ~, more than one
    slash, or whose first component is an existing local directory (e.g. "outputs/train")."""
    s = str(name)
    if s.startswith(("/", ".", "~")) or s.count("/") != 1:
        return True
    return Path(s.split("/", 1)[0]).is_dir()


def check_checkpoint_dir(name: str | Path, need_config: bool = True) -> Path | None:
    """Validate a local `pretrained_model` directory; None for a Hub repo id (LeRobot downloads it).

    Raises FileNotFoundError for a local path that does not exist (instead of a Hub lookup of a "repo id" made
    of a path) or lacks the weights; ValueError for a malformed `config.json`, a checkpoint of another policy
    type, or a truncated safetensors file (any of them: weights and processor states).
    """
    path = Path(name).expanduser()
    if not path.exists():
        if looks_like_local_path(str(name)):
            raise FileNotFoundError(
                f"No checkpoint directory {path}: it does not exist. Pass the `pretrained_model` folder of "
                "a run (e.g. outputs/train/<run>/checkpoints/last/pretrained_model) or a Hub repo id "
                "'user/model'."
            )
        return None
    if not path.is_dir():
        raise ValueError(
            f"{path} is a file; pass the checkpoint directory that holds {CONFIG} and {WEIGHTS} "
            "(`.../checkpoints/<step>/pretrained_model`)."
        )
    if need_config or (path / CONFIG).exists():
        if not (path / CONFIG).is_file():
            raise FileNotFoundError(
                f"{path} has no {CONFIG}: not a LeRobot checkpoint directory (pass the "
                "`pretrained_model` folder, not the run or `checkpoints` folder)."
            )
        config = read_json(path / CONFIG, "policy config")
        kind = config.get("type") if isinstance(config, dict) else None
        if kind != POLICY_TYPE:
            raise ValueError(
                f"{path / CONFIG} describes a {kind!r} policy, not {POLICY_TYPE!r}: load it with LeRobot's "
                f"factory (`lerobot.policies.factory.get_policy_class({kind!r}).from_pretrained`), or pass "
                "an affordtraj checkpoint."
            )
    if not (path / WEIGHTS).is_file():
        raise FileNotFoundError(
            f"{path} has no {WEIGHTS}: the checkpoint is incomplete (copy the whole "
            "`pretrained_model` folder)."
        )
    for file in sorted(path.glob("*.safetensors")):
        check_safetensors(file, "policy weights" if file.name == WEIGHTS else "processor state")
    for file in sorted(path.glob("policy_*processor*.json")):
        read_json(file, "processor pipeline")
    return path


def saved_config_fields(name: str | Path, **hub_kwargs) -> set[str]:
    """The field names a checkpoint's `config.json` holds: a local `pretrained_model` folder, or a Hub repo id
    (its config.json through `huggingface_hub`, as LeRobot fetches it; `hub_kwargs`: revision, cache_dir,
    token, local_files_only, force_download, proxies)."""
    path = Path(name).expanduser()
    if path.is_dir():
        file = path / CONFIG
    else:
        from huggingface_hub import hf_hub_download

        file = hf_hub_download(
            repo_id=str(name), filename=CONFIG, **{k: v for k, v in hub_kwargs.items() if k in HUB_KWARGS}
        )
    config = read_json(Path(file), "policy config")
    return set(config) if isinstance(config, dict) else set()
