"""Affordance memory retrieval (weight-free and CLIP backends) and contact transfer (SIFT+RANSAC, DINOv2)."""

import cv2
import numpy as np
import pytest
import torch

from lerobot_affordtraj.affordance.image_encoders import (
    CLIPImageEncoder,
    ColorShapeEncoder,
    make_image_encoder,
)
from lerobot_affordtraj.affordance.memory import AffordanceMemory
from lerobot_affordtraj.affordance.transfer import (
    DinoV2Matcher,
    SiftRansacMatcher,
    back_project,
    crop_object,
)

SIZE = 64


def object_image(shape: str, colour, size=SIZE, scale=1.0, seed=0):
    """A coloured object of a given shape on a grey background, with its mask."""
    img = np.full((size, size, 3), 127, np.uint8)
    mask = np.zeros((size, size), np.uint8)
    c, r = size // 2, int(size * 0.3 * scale)
    if shape == "disc":
        cv2.circle(mask, (c, c), r, 1, -1)
    elif shape == "square":
        cv2.rectangle(mask, (c - r, c - r), (c + r, c + r), 1, -1)
    else:  # bar
        cv2.rectangle(mask, (c - r, c - r // 3), (c + r, c + r // 3), 1, -1)
    rng = np.random.default_rng(seed)
    noise = rng.integers(-15, 16, size=(size, size, 3))
    img[mask > 0] = np.clip(np.array(colour) + noise[mask > 0], 0, 255)
    return img, mask > 0


TASKS = {
    "pick": ("disc", 0),
    "stack": ("square", 60),
    "insert": ("bar", 120),
}  # shape, base hue (OpenCV 0-180)


def instance_colour(hue: int, inst: int):
    """A saturated RGB colour; instances of a task differ in hue by one 15-degree histogram bin."""
    hsv = np.uint8([[[hue + 15 * inst + 7, 220, 220]]])
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0].astype(int)


def build_memory(encoder) -> AffordanceMemory:
    memory = AffordanceMemory()
    for t_i, (task, (shape, hue)) in enumerate(TASKS.items()):
        for inst in range(4):  # several instances per task: other colours and sizes
            img, mask = object_image(shape, instance_colour(hue, inst), scale=0.8 + 0.1 * inst, seed=inst)
            z = encoder.encode(img[None], mask[None])[0]
            memory.add(
                task,
                contact=[0.01 * inst, 0, t_i],
                embedding=z,
                pose=[0, 0, 0, 1, 0, 0, 0],
                crop=img,
                contact_pixel=[SIZE / 2, SIZE / 2],
                encoder=encoder.name,
            )
    return memory


def test_color_shape_retrieval_finds_the_right_neighbour():
    enc = ColorShapeEncoder()
    memory = build_memory(enc)
    assert len(memory) == 12 and memory.tasks == list(TASKS)
    for task, (shape, hue) in TASKS.items():
        for inst in range(4):
            query, mask = object_image(
                shape, instance_colour(hue, inst), scale=0.8 + 0.1 * inst, seed=100 + inst
            )
            index, sim = memory.retrieve(task, enc.encode(query[None], mask[None])[0])
            assert memory.tasks[int(memory.task_index[index])] == task  # within the task
            assert index == list(TASKS).index(task) * 4 + inst, (task, inst, index, sim)


def test_retrieval_errors():
    enc = ColorShapeEncoder()
    with pytest.raises(ValueError, match="memory is empty"):
        AffordanceMemory().retrieve("pick", torch.ones(3))
    memory = build_memory(enc)
    with pytest.raises(ValueError, match="Task 'pour' has no entry.*known tasks"):
        memory.retrieve("pour", memory.embedding[0])
    img, mask = object_image("disc", (200, 0, 0))
    with pytest.raises(ValueError, match="empty"):
        enc.encode(img[None], np.zeros_like(mask)[None])


def test_memory_state_dict_round_trip():
    memory = build_memory(ColorShapeEncoder())
    restored = AffordanceMemory.from_state_dict(memory.tasks, memory.encoder, memory.state_dict())
    for key, value in memory.state_dict().items():
        assert torch.equal(value, getattr(restored, key))
    assert restored.retrieve("stack", memory.embedding[5]) == memory.retrieve("stack", memory.embedding[5])


@pytest.fixture(scope="module")
def tiny_clip_dir(tmp_path_factory):
    from transformers import CLIPImageProcessor, CLIPVisionConfig, CLIPVisionModelWithProjection

    path = tmp_path_factory.mktemp("tiny_clip")
    torch.manual_seed(0)
    config = CLIPVisionConfig(
        hidden_size=32,
        intermediate_size=64,
        num_hidden_layers=2,
        num_attention_heads=2,
        image_size=32,
        patch_size=8,
        projection_dim=16,
    )
    CLIPVisionModelWithProjection(config).save_pretrained(path)
    CLIPImageProcessor(size={"shortest_edge": 32}, crop_size={"height": 32, "width": 32}).save_pretrained(
        path
    )
    return path


def test_clip_backend_runs_from_a_local_directory(tiny_clip_dir):
    enc = make_image_encoder("clip", tiny_clip_dir)
    assert isinstance(enc, CLIPImageEncoder)
    memory = build_memory(enc)
    assert memory.embedding.shape == (12, 16)
    torch.testing.assert_close(memory.embedding.norm(dim=-1), torch.ones(12))
    # An identical crop retrieves itself.
    img, mask = object_image("square", instance_colour(60, 2), scale=1.0, seed=2)
    index, sim = memory.retrieve("stack", enc.encode(img[None], mask[None])[0])
    assert index == 4 + 2 and sim == pytest.approx(1.0, abs=1e-5)


def test_clip_backend_missing_directory(tmp_path):
    with pytest.raises(FileNotFoundError, match="config.json missing"):
        CLIPImageEncoder(tmp_path)


# ---------- contact transfer ----------

K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
DEPTH_Z = 0.6


def textured_scene(angle_deg: float, shift, seed=0):
    """A 320x240 RGB-D view of a textured planar object at depth 0.6 m, rotated in-plane and shifted."""
    rng = np.random.default_rng(seed)
    tex = cv2.resize(
        rng.integers(0, 256, (12, 12, 3), dtype=np.uint8), (96, 96), interpolation=cv2.INTER_NEAREST
    )
    tex = cv2.GaussianBlur(tex, (3, 3), 0)
    img = np.full((240, 320, 3), 90, np.uint8)
    mask = np.zeros((240, 320), np.uint8)
    base = np.zeros_like(img)
    base[72:168, 112:208] = tex
    base_mask = np.zeros_like(mask)
    base_mask[72:168, 112:208] = 1
    affine = cv2.getRotationMatrix2D((160, 120), angle_deg, 1.0)
    affine[:, 2] += shift
    warped = cv2.warpAffine(base, affine, (320, 240), flags=cv2.INTER_LINEAR)
    mask = cv2.warpAffine(base_mask, affine, (320, 240), flags=cv2.INTER_NEAREST) > 0
    img[mask] = warped[mask]
    depth = np.full((240, 320), DEPTH_Z, np.float32)
    return img, mask, depth, affine


def test_sift_transfer_recovers_the_contact_point_in_3d():
    src_img, src_mask, _, _ = textured_scene(0, (0, 0))
    tgt_img, tgt_mask, tgt_depth, affine = textured_scene(25, (30, -12))
    contact_px = np.array([190.0, 100.0])  # on the object in the source image
    src_crop, src_cmask, src_box = crop_object(src_img, src_mask)
    tgt_crop, tgt_cmask, tgt_box = crop_object(tgt_img, tgt_mask)
    matched_crop_px = SiftRansacMatcher().match(
        src_crop, src_box.to_crop(contact_px), tgt_crop, tgt_cmask, src_cmask
    )
    matched = tgt_box.to_image(matched_crop_px)
    c_tgt = back_project(matched, tgt_depth, K)
    expected = back_project(affine @ np.append(contact_px, 1.0), tgt_depth, K)
    err = np.linalg.norm(c_tgt - expected)
    print(
        f"SIFT+RANSAC contact transfer error: {err * 1000:.2f} mm "
        f"({np.linalg.norm(matched - affine @ np.append(contact_px, 1)):.2f} px)"
    )
    assert err < 0.004  # 4 mm at 0.6 m (about 2 px)


def test_back_projection_with_extrinsics_and_zero_depth():
    depth = np.full((240, 320), 0.5, np.float32)
    cam_to_world = np.eye(4)
    cam_to_world[:3, 3] = [1.0, 2.0, 3.0]
    p = back_project((160, 120), depth, K, cam_to_world)
    np.testing.assert_allclose(p, [1.0, 2.0, 3.5])
    depth[118:123, 158:163] = 0  # a hole smaller than the search radius: nearest valid depth is used
    np.testing.assert_allclose(back_project((160, 120), depth, K, search_radius=3)[2], 0.5)
    depth[100:140, 140:180] = 0
    with pytest.raises(ValueError, match="zero/invalid depth at the matched pixel"):
        back_project((160, 120), depth, K)
    with pytest.raises(ValueError, match="outside"):
        back_project((400, 120), depth, K)


def test_empty_mask_cannot_be_cropped():
    img, mask, _, _ = textured_scene(0, (0, 0))
    with pytest.raises(ValueError, match="empty object mask"):
        crop_object(img, np.zeros_like(mask))


def test_dinov2_backend_runs_end_to_end_on_a_tiny_random_model(tmp_path):
    from transformers import Dinov2Config, Dinov2Model

    torch.manual_seed(0)
    Dinov2Model(
        Dinov2Config(
            hidden_size=32,
            num_hidden_layers=1,
            num_attention_heads=2,
            intermediate_size=64,
            patch_size=8,
            image_size=64,
        )
    ).save_pretrained(tmp_path)
    matcher = DinoV2Matcher(tmp_path)
    src_img, src_mask, _, _ = textured_scene(0, (0, 0))
    tgt_img, tgt_mask, tgt_depth, _ = textured_scene(10, (5, 5))
    src_crop, _, src_box = crop_object(src_img, src_mask)
    tgt_crop, tgt_cmask, tgt_box = crop_object(tgt_img, tgt_mask)
    px = matcher.match(src_crop, src_box.to_crop((170, 110)), tgt_crop, tgt_cmask)
    assert 0 <= px[0] < tgt_crop.shape[1] and 0 <= px[1] < tgt_crop.shape[0]
    small = cv2.resize(tgt_cmask.astype(np.uint8), (8, 8), interpolation=cv2.INTER_NEAREST)
    assert small[int(px[1] / 16), int(px[0] / 16)]  # the match lies on the target object
    c = back_project(tgt_box.to_image(px), tgt_depth, K)
    assert np.isfinite(c).all() and c[2] == pytest.approx(DEPTH_Z)
