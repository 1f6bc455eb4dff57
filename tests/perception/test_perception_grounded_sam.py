"""The Grounding DINO + SAM segmenter's real loading and inference code, on tiny randomly initialised
models this test saves itself (random weights: only the plumbing can be checked, not the masks)."""

import numpy as np
import pytest

transformers = pytest.importorskip("transformers")

from lerobot_affordtraj.perception import (
    GroundingDinoSamSegmenterConfig,
    ObjectLostError,
    make_segmenter,
)
from lerobot_affordtraj.perception.configs import DETECTOR_SUBDIR, SAM_SUBDIR
from lerobot_affordtraj.perception.segmentation import GroundingDinoSamSegmenter, detector_text

# The tiny test tokenizer is built from a vocab file, which the tokenizers library flags as deprecated.
pytestmark = pytest.mark.filterwarnings("ignore:Deprecated in 0.9.0:DeprecationWarning")

VOCAB = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", ".", "a", "red", "cube", "green", "box", "the", "mug"]
NUM_QUERIES = 12
H, W = 120, 160


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    """`model_dir/grounding_dino` and `model_dir/sam`, as save_pretrained writes them (tiny, random)."""
    import torch
    from transformers import (
        BertConfig,
        BertTokenizer,
        GroundingDinoConfig,
        GroundingDinoForObjectDetection,
        GroundingDinoImageProcessor,
        GroundingDinoProcessor,
        SamConfig,
        SamImageProcessor,
        SamMaskDecoderConfig,
        SamModel,
        SamProcessor,
        SamPromptEncoderConfig,
        SamVisionConfig,
        SwinConfig,
    )

    root = tmp_path_factory.mktemp("weights")
    torch.manual_seed(0)
    detector = root / DETECTOR_SUBDIR
    detector.mkdir()
    (detector / "vocab.txt").write_text("\n".join(VOCAB) + "\n")
    config = GroundingDinoConfig(
        backbone_config=SwinConfig(
            embed_dim=8,
            depths=[1, 1, 1, 1],
            num_heads=[1, 1, 1, 1],
            window_size=4,
            image_size=64,
            out_indices=[2, 3, 4],
        ),
        text_config=BertConfig(
            vocab_size=len(VOCAB),
            hidden_size=32,
            num_hidden_layers=1,
            num_attention_heads=2,
            intermediate_size=32,
            max_position_embeddings=32,
        ),
        d_model=32,
        encoder_layers=1,
        decoder_layers=2,
        encoder_ffn_dim=32,
        decoder_ffn_dim=32,
        encoder_attention_heads=2,
        decoder_attention_heads=2,
        num_queries=NUM_QUERIES,
        max_text_len=16,
        encoder_n_points=1,
        decoder_n_points=1,
    )
    model = GroundingDinoForObjectDetection(config)
    with torch.no_grad():  # shrink the decoder output so random query-token logits do not all saturate at 1.0
        model.model.decoder.layer_norm.weight.mul_(0.05)
        model.model.decoder.layer_norm.bias.zero_()
    model.save_pretrained(detector)
    GroundingDinoProcessor(
        image_processor=GroundingDinoImageProcessor(size={"shortest_edge": 64, "longest_edge": 96}),
        tokenizer=BertTokenizer(str(detector / "vocab.txt")),
    ).save_pretrained(detector)
    sam = root / SAM_SUBDIR
    SamModel(
        SamConfig(
            vision_config=SamVisionConfig(
                hidden_size=16,
                num_hidden_layers=1,
                num_attention_heads=2,
                image_size=64,
                patch_size=16,
                output_channels=16,
                mlp_dim=32,
                global_attn_indexes=[0],
                window_size=2,
                num_pos_feats=8,
            ),
            prompt_encoder_config=SamPromptEncoderConfig(
                hidden_size=16, image_size=64, patch_size=16, mask_input_channels=4
            ),
            mask_decoder_config=SamMaskDecoderConfig(
                hidden_size=16, num_hidden_layers=2, num_attention_heads=2, mlp_dim=32, iou_head_hidden_dim=16
            ),
        )
    ).save_pretrained(sam)
    SamProcessor(
        SamImageProcessor(size={"longest_edge": 64}, pad_size={"height": 64, "width": 64})
    ).save_pretrained(sam)
    return root


@pytest.fixture(scope="module")
def frame():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, size=(H, W, 3), dtype=np.uint8)
    depth = np.full((H, W), 0.8, np.float32)
    depth[:, : W // 4] = 0.0  # a quarter of the image without depth
    return rgb, depth


@pytest.fixture(scope="module")
def segmenter(model_dir):
    return make_segmenter("grounding_dino_sam", model_dir=str(model_dir), min_mask_pixels=1)


def test_loads_from_one_directory_or_two(model_dir, segmenter):
    assert isinstance(segmenter, GroundingDinoSamSegmenter) and segmenter.name == "grounding_dino_sam"
    assert not segmenter.detector.training and not segmenter.sam.training
    two = GroundingDinoSamSegmenter(
        GroundingDinoSamSegmenterConfig(
            detector_dir=str(model_dir / DETECTOR_SUBDIR), sam_dir=str(model_dir / SAM_SUBDIR)
        )
    )
    assert type(two.detector_processor).__name__ == "GroundingDinoProcessor"


def test_missing_weights_name_the_field(tmp_path, model_dir):
    with pytest.raises(ValueError, match="model_dir"):
        GroundingDinoSamSegmenterConfig()
    with pytest.raises(FileNotFoundError, match="model_dir/grounding_dino"):
        make_segmenter("grounding_dino_sam", model_dir=str(tmp_path))
    with pytest.raises(FileNotFoundError, match="`sam_dir`"):
        make_segmenter(
            "grounding_dino_sam", detector_dir=str(model_dir / DETECTOR_SUBDIR), sam_dir=str(tmp_path)
        )


def test_detect_sorts_and_thresholds(segmenter, frame):
    rgb, _ = frame
    everything = segmenter.detect(rgb, "red cube", box_threshold=0.0)
    assert len(everything) == NUM_QUERIES
    scores = [d.score for d in everything]
    assert scores == sorted(scores, reverse=True) and all(0 < s < 1 for s in scores)
    for d in everything:
        assert d.box.shape == (4,) and d.box[0] <= d.box[2] and d.box[1] <= d.box[3]
    threshold = (scores[3] + scores[4]) / 2
    assert [d.score for d in segmenter.detect(rgb, "red cube", box_threshold=threshold)] == scores[:4]
    assert detector_text("  Red Cube ") == "red cube." and detector_text("a mug. a box.") == "a mug. a box."


def test_segment_returns_an_image_sized_bool_mask(model_dir, frame):
    rgb, depth = frame
    # mask_threshold far below any logit: SAM's mask covers the image, then pixels without depth are dropped.
    seg = make_segmenter(
        "grounding_dino_sam", model_dir=str(model_dir), box_threshold=0.0, mask_threshold=-1e9
    )
    mask = seg.segment(rgb, depth, "red cube")
    assert mask.shape == (H, W) and mask.dtype == bool
    assert not mask[:, : W // 4].any() and mask[:, W // 4 :].all()
    keep_all = make_segmenter(
        "grounding_dino_sam",
        model_dir=str(model_dir),
        box_threshold=0.0,
        mask_threshold=-1e9,
        drop_invalid_depth=False,
    )
    assert keep_all.segment(rgb, depth, "red cube").all()


def test_no_detection_empty_or_small_mask_are_object_lost(model_dir, segmenter, frame):
    rgb, depth = frame
    best = segmenter.detect(rgb, "green box", box_threshold=0.0)[0].score
    strict = make_segmenter(
        "grounding_dino_sam", model_dir=str(model_dir), box_threshold=best
    )  # needs score > best
    with pytest.raises(ObjectLostError) as info:
        strict.segment(rgb, depth, "green box")
    message = str(info.value)
    assert "grounding_dino_sam" in message and "'green box.'" in message and f"{best:.3f}" in message
    assert "box_threshold" in message and info.value.prompt == "green box"
    empty = make_segmenter(
        "grounding_dino_sam", model_dir=str(model_dir), box_threshold=0.0, mask_threshold=1e9
    )
    with pytest.raises(ObjectLostError, match="is empty"):
        empty.segment(rgb, depth, "green box")
    small = make_segmenter(
        "grounding_dino_sam",
        model_dir=str(model_dir),
        box_threshold=0.0,
        mask_threshold=-1e9,
        min_mask_pixels=H * W,
    )
    with pytest.raises(ObjectLostError, match="min_mask_pixels"):
        small.segment(rgb, depth, "green box")  # a quarter of the pixels have no depth
    with pytest.raises(ValueError, match="non-empty"):
        segmenter.segment(rgb, depth, "  ")
