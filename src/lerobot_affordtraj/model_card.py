"""The Hub model card of an `affordtraj` checkpoint: install line, conditioning, training data, results where
they were measured, and the citation.

LeRobot's `push_model_to_hub` (what `lerobot-train --policy.push_to_hub=true` calls) asks the policy for its
card through `PreTrainedPolicy.generate_model_card`; `AffordTrajPolicy` overrides that hook with
`build_model_card`, so a pushed checkpoint tells its reader how to install the plugin that loads it. The
quickstart writes the same card, with its measured success rate, next to its checkpoint (`README.md`).
"""

from importlib.metadata import PackageNotFoundError, version

from huggingface_hub import ModelCard, ModelCardData

DISTRIBUTION = "lerobot_policy_affordtraj"

PAPER_TITLE = "AffordTrajDP: Dynamic Affordance-Guided Visuomotor Policy Learning for Robotic Manipulation"
PAPER_AUTHORS = "Gaoyuan Wu and Ziyu Shan and Haoyang Du and Yuyao Jiang and Ziwei Wang"

#: What each `--policy.conditioning` adds to DP3 (the paper's method names are
#: `configuration_affordtraj.METHOD_NAMES`).
CONDITIONING_SUMMARY = {
    "dp3": "no affordance input",
    "center": "the object centre",
    "contact": "the anchor contact point",
    "traj": "the object centre carried along predicted poses",
    "spot": "the predicted object-pose trajectory",
    "afforddp": "contact + replayed demo trajectory",
    "full": "anchor contact + dynamic affordance trajectory",
}


def conditioning_name(conditioning: str) -> str:
    """e.g. "AffordTrajDP (anchor contact + dynamic affordance trajectory)"."""
    from .configuration_affordtraj import METHOD_NAMES

    summary = CONDITIONING_SUMMARY.get(conditioning)
    name = METHOD_NAMES.get(conditioning, conditioning)
    return f"{name} ({summary})" if summary else name


TEMPLATE = """---
{{ card_data }}
---

# {{ title }}

An `affordtraj` policy: a DP3-style point-cloud diffusion policy{{ conditioning_sentence }}
It implements *{{ paper_title }}* as a [LeRobot](https://github.com/huggingface/lerobot) policy plugin.

## Install and load

The checkpoint needs the plugin (LeRobot finds it by its distribution name):

```bash
pip install "{{ distribution }}=={{ package_version }}"   # or the wheel built from its repository
```

```bash
lerobot-eval --policy.path={{ repo_id }}{{ eval_env }} --eval.n_episodes=50
```

```python
import lerobot_policy_affordtraj  # registers the `affordtraj` policy type and its processor steps
from lerobot_affordtraj.modeling_affordtraj import AffordTrajPolicy

policy = AffordTrajPolicy.from_pretrained("{{ repo_id }}")
```

The checkpoint's preprocessor (`policy_preprocessor.json`) carries the affordance memory used for contact
retrieval and transfer, so no other file is needed at inference.

## Training

| | |
|---|---|
| conditioning | `{{ conditioning }}` |
| preset | `{{ preset }}` |
| dataset | {{ dataset }} |
| inputs | {{ inputs }} |
| action | {{ action }} |
{%- for key, value in training %}
| {{ key }} | {{ value }} |
{%- endfor %}

## Results

{{ results }}

## Citation

```bibtex
@article{affordtrajdp,
  title  = {{ '{' }}{{ paper_title }}{{ '}' }},
  author = {{ '{' }}{{ paper_authors }}{{ '}' }}
}
```
"""


def package_version() -> str:
    try:
        return version(DISTRIBUTION)
    except PackageNotFoundError:
        return "0+unknown"


def _features(features: dict | None) -> str:
    if not features:
        return "—"
    return ", ".join(f"`{key}` {tuple(getattr(ft, 'shape', ()))}" for key, ft in features.items())


def _results_markdown(results: list[dict] | None) -> str:
    if not results:
        return (
            "Not measured when this card was written. Evaluate with the `lerobot-eval` command above; the "
            "project's benchmark (`affordtraj-benchmark`) records success with a 95 % Wilson interval and "
            "its seeds."
        )
    lines = ["| task | success | 95 % Wilson interval | evaluation seeds |", "|---|---|---|---|"]
    for r in results:
        lo, hi = r["wilson95"]
        lines.append(
            f"| {r['task']} | {r['successes']}/{r['episodes']} = "
            f"{100 * r['successes'] / r['episodes']:.0f} % "
            f"| {100 * lo:.1f}–{100 * hi:.1f} % | {r['eval_seeds'][0]}–{r['eval_seeds'][1]} |"
        )
    return "\n".join(lines)


def build_model_card(
    config,
    dataset_repo_id: str | None,
    license: str | None = None,
    tags: list[str] | None = None,
    train_cfg=None,
    results: list[dict] | None = None,
    env_task: str | None = None,
) -> ModelCard:
    """The card of a policy with `config` (an `AffordTrajConfig`).

    dataset_repo_id: the training dataset; train_cfg: LeRobot's `TrainPipelineConfig` when known (steps,
    batch size, seed); results: measured success, each {task, successes, episodes, wilson95, eval_seeds};
    env_task: the ManiSkill task for the `lerobot-eval` line (None: inferred from results, else omitted).
    """
    conditioning = config.conditioning
    card_data = ModelCardData(
        license=license or "apache-2.0",
        library_name="lerobot",
        pipeline_tag="robotics",
        tags=sorted(
            set(tags or [])
            | {
                "robotics",
                "lerobot",
                "affordtraj",
                "point-cloud",
                "diffusion-policy",
                f"conditioning-{conditioning}",
            }
        ),
        model_name="affordtraj",
        datasets=[dataset_repo_id] if dataset_repo_id else None,
    )
    training = []
    if train_cfg is not None:
        training = [
            ("steps", train_cfg.steps),
            ("batch size", train_cfg.batch_size),
            ("seed", train_cfg.seed),
        ]
    training.append(("plugin version", package_version()))
    env_task = env_task or (results[0]["task"] if results else None)
    repo_id = getattr(config, "repo_id", None) or "<repo_id or local checkpoint directory>"
    name = conditioning_name(conditioning)
    return ModelCard.from_template(
        card_data,
        template_str=TEMPLATE,
        title=f"{name}: `affordtraj` policy" + (f" for {env_task}" if env_task else ""),
        conditioning_sentence=(
            " without affordance conditioning (the DP3 baseline)."
            if conditioning == "dp3"
            else f", conditioned as {name}."
        ),
        paper_title=PAPER_TITLE,
        paper_authors=PAPER_AUTHORS,
        distribution=DISTRIBUTION,
        package_version=package_version(),
        repo_id=repo_id,
        eval_env=f" --env.type=maniskill --env.task={env_task}" if env_task else "",
        conditioning=conditioning,
        preset=config.preset,
        dataset=f"`{dataset_repo_id}`" if dataset_repo_id else "—",
        inputs=_features(config.input_features),
        action=_features(config.output_features),
        training=training,
        results=_results_markdown(results),
    )
