"""Affordance memory M = {(l, c, z, T)} and nearest-neighbour retrieval within a task.

Each entry holds the task label l, the contact point c in the object frame, the appearance embedding
z of the object crop, the object pose T (world, at the demo frame the entry is made from), what contact
transfer needs (the RGB crop and the contact pixel in it) and, optionally, the demo's object motion
relative to its first pose (what AffordDP replays). Everything is a tensor (saved in
safetensors as a processor step's state); the task labels are JSON (the step's config).
"""

from dataclasses import dataclass, field

import torch
from torch import Tensor

STATE_KEYS = ("task_index", "contact", "embedding", "pose", "crop", "contact_pixel")
#: State added later; memories saved without it load with no motions.
OPTIONAL_STATE_KEYS = ("motion", "motion_length")
IDENTITY_POSE = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)


@dataclass
class AffordanceMemory:
    """Tensors of M entries.

    Attributes:
        tasks: Task labels; `task_index` points into it.
        task_index: (M,) int64.
        contact: (M, 3) contact point in the object frame.
        embedding: (M, D) unit-norm appearance embeddings.
        pose: (M, 7) object pose [x y z qw qx qy qz], world frame.
        crop: (M, S, S, 3) uint8 RGB crops of the object.
        contact_pixel: (M, 2) float (u, v) of the contact point in the crop.
        motion: (M, L, 7) the demo's object poses relative to its first one, R_j = T_0^-1 T_j, padded
            with the last pose; `motion_length` (M,) int64 valid steps (0: none recorded).
        encoder: Name of the image encoder that made the embeddings (retrieval must use the same).
    """

    tasks: list[str] = field(default_factory=list)
    task_index: Tensor = field(default_factory=lambda: torch.zeros(0, dtype=torch.long))
    contact: Tensor = field(default_factory=lambda: torch.zeros(0, 3))
    embedding: Tensor = field(default_factory=lambda: torch.zeros(0, 0))
    pose: Tensor = field(default_factory=lambda: torch.zeros(0, 7))
    crop: Tensor = field(default_factory=lambda: torch.zeros(0, 0, 0, 3, dtype=torch.uint8))
    contact_pixel: Tensor = field(default_factory=lambda: torch.zeros(0, 2))
    motion: Tensor = field(default_factory=lambda: torch.zeros(0, 1, 7))
    motion_length: Tensor = field(default_factory=lambda: torch.zeros(0, dtype=torch.long))
    encoder: str = ""

    def __len__(self) -> int:
        return int(self.task_index.shape[0])

    def add(
        self, task: str, contact, embedding, pose, crop, contact_pixel, encoder: str, motion=None
    ) -> None:
        """Append one entry (embedding (D,), crop (S, S, 3) uint8, motion (L, 7) or None)."""
        if self.encoder and encoder != self.encoder:
            raise ValueError(
                f"memory embeddings come from {self.encoder!r}, not {encoder!r}; use one encoder."
            )
        self.encoder = encoder
        if task not in self.tasks:
            self.tasks.append(task)
        emb = torch.nn.functional.normalize(
            torch.as_tensor(embedding, dtype=torch.float32).reshape(1, -1), dim=-1
        )
        crop_t = torch.as_tensor(crop, dtype=torch.uint8).unsqueeze(0)
        if len(self):
            if emb.shape[1] != self.embedding.shape[1]:
                raise ValueError(
                    f"embedding width {emb.shape[1]} differs from the memory's {self.embedding.shape[1]}."
                )
            if crop_t.shape[1:] != self.crop.shape[1:]:
                raise ValueError(
                    f"crop shape {tuple(crop_t.shape[1:])} differs from the memory's "
                    f"{tuple(self.crop.shape[1:])}."
                )
        first = len(self) == 0

        def cat(old: Tensor, new: Tensor) -> Tensor:
            return new if first else torch.cat([old, new])

        self.task_index = cat(self.task_index, torch.tensor([self.tasks.index(task)]))
        self.contact = cat(self.contact, torch.as_tensor(contact, dtype=torch.float32).reshape(1, 3))
        self.embedding = cat(self.embedding, emb)
        self.pose = cat(self.pose, torch.as_tensor(pose, dtype=torch.float32).reshape(1, 7))
        self.crop = cat(self.crop, crop_t)
        self.contact_pixel = cat(
            self.contact_pixel, torch.as_tensor(contact_pixel, dtype=torch.float32).reshape(1, 2)
        )
        new = (
            torch.tensor([IDENTITY_POSE])
            if motion is None
            else torch.as_tensor(motion, dtype=torch.float32).reshape(-1, 7)
        )
        if len(new) == 0:
            raise ValueError("an entry's motion needs at least one pose (its first, the identity).")
        width = max(new.shape[0], self.motion.shape[1] if not first else 1)
        pad = lambda m: torch.cat([m, m[:, -1:].expand(m.shape[0], width - m.shape[1], 7)], dim=1)
        self.motion = pad(new[None]) if first else torch.cat([pad(self.motion), pad(new[None])])
        self.motion_length = cat(self.motion_length, torch.tensor([0 if motion is None else new.shape[0]]))

    def check_task(self, task: str) -> None:
        """Raise ValueError when the memory is empty or has no entry for `task` (names the known tasks)."""
        if len(self) == 0:
            raise ValueError(
                "The affordance memory is empty: build it with `affordtraj-build-memory` from demonstrations "
                "and train with --policy.affordance_memory_path=<file>."
            )
        if task not in self.tasks:
            raise ValueError(
                f"Task {task!r} has no entry in the affordance memory; known tasks: {self.tasks}."
            )

    def retrieve(self, task: str, embedding: Tensor) -> tuple[int, float]:
        """Index and cosine similarity of the nearest entry of `task` to `embedding` (D,).

        Raises:
            ValueError: empty memory, or a task with no entry (names the known tasks).
        """
        self.check_task(task)
        rows = torch.nonzero(self.task_index == self.tasks.index(task)).reshape(-1)
        query = torch.nn.functional.normalize(
            torch.as_tensor(embedding, dtype=torch.float32).reshape(-1), dim=0
        )
        sims = self.embedding[rows] @ query
        best = int(torch.argmax(sims))
        return int(rows[best]), float(sims[best])

    def relative_motion(self, entry: int) -> Tensor:
        """(L, 7) entry's recorded motion R_j = T_0^-1 T_j (L = motion_length)."""
        return self.motion[entry, : int(self.motion_length[entry])]

    def state_dict(self) -> dict[str, Tensor]:
        return {key: getattr(self, key).contiguous() for key in (*STATE_KEYS, *OPTIONAL_STATE_KEYS)}

    @classmethod
    def from_state_dict(cls, tasks: list[str], encoder: str, state: dict[str, Tensor]) -> "AffordanceMemory":
        missing = [k for k in STATE_KEYS if k not in state]
        if missing:
            raise ValueError(f"affordance memory state lacks {missing}: the checkpoint is incomplete.")
        memory = cls(tasks=list(tasks), encoder=encoder, **{k: state[k] for k in STATE_KEYS})
        if all(k in state for k in OPTIONAL_STATE_KEYS):
            memory.motion, memory.motion_length = state["motion"], state["motion_length"].to(torch.long)
        else:  # saved before motions existed: none recorded
            memory.motion = torch.tensor(IDENTITY_POSE).expand(len(memory), 1, 7).clone()
            memory.motion_length = torch.zeros(len(memory), dtype=torch.long)
        return memory


def save_memory(memory: AffordanceMemory, path) -> None:
    """Write the memory to one safetensors file (tensors + tasks/encoder as JSON metadata)."""
    import json

    from safetensors.torch import save_file

    meta = {"tasks": json.dumps(memory.tasks), "encoder": memory.encoder, "format": "affordtraj-memory-v1"}
    save_file(memory.state_dict(), str(path), metadata=meta)


def load_memory(path) -> AffordanceMemory:
    """Read a memory written by `save_memory` / `affordtraj-build-memory`."""
    import json
    from pathlib import Path

    from safetensors import safe_open

    from ..checkpoint_files import check_safetensors

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"No affordance memory at {path}: build one with `affordtraj-build-memory --output {path} ...`."
        )
    check_safetensors(path, "affordance memory")
    with safe_open(str(path), framework="pt") as f:
        meta = f.metadata() or {}
        if meta.get("format") != "affordtraj-memory-v1":
            raise ValueError(
                f"{path} is not an affordtraj memory file (metadata format {meta.get('format')!r})."
            )
        state = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118  (safe_open is not iterable)
    return AffordanceMemory.from_state_dict(json.loads(meta["tasks"]), meta["encoder"], state)
