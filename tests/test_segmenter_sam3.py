"""The ``sam3`` segmenter: full pre/post-processing on a tiny randomly initialised SAM3 saved as a checkpoint folder,
mask post-processing on known shapes, clear errors; a real checkpoint only with ROBOSEG_SAM3_CHECKPOINT set."""

from __future__ import annotations

import json
import os
import string
import sys

import cv2
import numpy as np
import pytest

from roboseg.errors import MissingDependencyError, ModelLoadError, UnknownBackendError
from roboseg.perception.config import Sam3Config, SegmenterConfig
from roboseg.perception.sam3 import Sam3Segmenter, clean_mask, mask_iou, postprocess
from roboseg.perception.segmenter import PartMask, make_segmenter

TINY_INPUT_PX = 112  # 8 x 14 px patches
PROMPTS = ["mug handle", "mug body", "watering can spout"]


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory):
    """A SAM3 with every stage present but tiny (about 0.25 M parameters), saved like a real checkpoint folder:
    config.json + model.safetensors, a CLIP BPE tokenizer, preprocessor_config.json."""
    import torch
    from transformers import CLIPTextConfig, CLIPTokenizer, Sam3Config as HFSam3Config, Sam3Model, Sam3ViTConfig, \
        Sam3VisionConfig

    torch.manual_seed(0)
    vocab = {"<|startoftext|>": 0, "<|endoftext|>": 1}
    for c in string.ascii_lowercase:
        vocab[c] = len(vocab)
        vocab[c + "</w>"] = len(vocab)
    merges = [("h", "a"), ("ha", "n"), ("m", "u"), ("mu", "g</w>")]
    for a, b in merges:
        vocab[a + b] = len(vocab)
    hidden = 32
    cfg = HFSam3Config(
        vision_config=Sam3VisionConfig(
            backbone_config=Sam3ViTConfig(hidden_size=hidden, intermediate_size=64, num_hidden_layers=2,
                                          num_attention_heads=2, image_size=TINY_INPUT_PX, patch_size=14,
                                          window_size=4, global_attn_indexes=[1], pretrain_image_size=56),
            fpn_hidden_size=hidden, backbone_feature_sizes=[[32, 32], [16, 16], [8, 8]]),
        text_config=CLIPTextConfig(vocab_size=64, hidden_size=hidden, intermediate_size=64, projection_dim=hidden,
                                   num_hidden_layers=1, num_attention_heads=2, max_position_embeddings=32,
                                   bos_token_id=0, eos_token_id=1, pad_token_id=1),
        geometry_encoder_config=dict(hidden_size=hidden, num_layers=1, num_attention_heads=2, intermediate_size=64),
        detr_encoder_config=dict(hidden_size=hidden, num_layers=1, num_attention_heads=2, intermediate_size=64),
        detr_decoder_config=dict(hidden_size=hidden, num_layers=1, num_queries=12, num_attention_heads=2,
                                 intermediate_size=64),
        mask_decoder_config=dict(hidden_size=hidden, num_attention_heads=2),
    )
    model = Sam3Model(cfg).eval()
    path = tmp_path_factory.mktemp("tiny_sam3")
    model.save_pretrained(path)
    CLIPTokenizer(vocab=vocab, merges=merges).save_pretrained(path)
    (path / "preprocessor_config.json").write_text(json.dumps({
        "image_processor_type": "Sam3ImageProcessor", "size": {"height": TINY_INPUT_PX, "width": TINY_INPUT_PX},
        "image_mean": [0.5, 0.5, 0.5], "image_std": [0.25, 0.25, 0.25], "rescale_factor": 1 / 255}))
    return path


@pytest.fixture(scope="module")
def seg(tiny_checkpoint):
    """One loaded segmenter for the module; tests that need other settings swap ``seg.cfg``."""
    s = Sam3Segmenter(permissive(tiny_checkpoint))
    yield s
    s.cfg = permissive(tiny_checkpoint)


@pytest.fixture
def image():
    img = np.full((48, 64, 3), 200, np.uint8)
    cv2.rectangle(img, (10, 8), (40, 40), (180, 40, 40), -1)
    return img


def permissive(path, **kw) -> Sam3Config:
    """Thresholds that let a random model's masks through, so post-processing has work to do."""
    base = dict(checkpoint=str(path), device="cpu", score_threshold=0.0, min_area_px=4, nms_iou=0.95,
                max_instances_per_prompt=3)
    base.update(kw)
    return Sam3Config(**base)


def test_tiny_model_end_to_end(seg, image):
    assert seg.device.type == "cpu" and seg.input_size == TINY_INPUT_PX
    masks = seg.segment(image, PROMPTS)
    assert masks, "a zero score threshold keeps every non-empty mask"
    for m in masks:
        assert isinstance(m, PartMask)
        assert m.mask.shape == image.shape[:2] and m.mask.dtype == bool
        assert m.label in PROMPTS
        assert 0.0 <= m.score <= 1.0
        assert m.area_px >= 4
    for label in {m.label for m in masks}:
        mine = [m for m in masks if m.label == label]
        assert [m.instance for m in mine] == list(range(len(mine)))
        assert len(mine) <= 3
        assert all(a.score >= b.score for a, b in zip(mine, mine[1:]))  # best first
        for i, a in enumerate(mine):  # NMS: no two masks of one prompt overlap beyond nms_iou
            assert all(mask_iou(a.mask, b.mask) <= 0.95 for b in mine[i + 1:])


def test_preprocessing_matches_the_checkpoint(seg):
    white = np.full((30, 50, 3), 255, np.uint8)
    x = seg.preprocess(white)
    assert tuple(x.shape) == (1, 3, TINY_INPUT_PX, TINY_INPUT_PX)
    np.testing.assert_allclose(x.numpy(), (1.0 - 0.5) / 0.25, atol=1e-5)  # mean/std from preprocessor_config.json


def test_batching_and_feature_reuse_match_a_plain_forward(seg, tiny_checkpoint, image):
    """Vision features computed once and repeated per prompt batch give the model's own full-forward answer."""
    import torch

    seg.cfg = permissive(tiny_checkpoint, prompts_per_batch=1)
    one = seg.segment(image, PROMPTS)
    seg.cfg = permissive(tiny_checkpoint, prompts_per_batch=3)
    three = seg.segment(image, PROMPTS)
    seg.cfg = permissive(tiny_checkpoint)
    assert [(m.label, m.instance) for m in one] == [(m.label, m.instance) for m in three]
    for a, b in zip(one, three):
        assert mask_iou(a.mask, b.mask) > 0.99 and abs(a.score - b.score) < 1e-4

    ids, attn = seg._text(["mug handle"])
    with torch.inference_mode():
        full = seg.model(pixel_values=seg.preprocess(image), input_ids=ids, attention_mask=attn)
        reuse = seg.model(vision_embeds=seg._repeat(seg.model.get_vision_features(pixel_values=seg.preprocess(image)),
                                                    1), input_ids=ids, attention_mask=attn)
    torch.testing.assert_close(full.pred_masks, reuse.pred_masks)
    torch.testing.assert_close(full.pred_logits, reuse.pred_logits)


def test_score_threshold_one_keeps_nothing(seg, tiny_checkpoint, image):
    seg.cfg = permissive(tiny_checkpoint, score_threshold=1.0)
    assert seg.segment(image, PROMPTS) == []
    seg.cfg = permissive(tiny_checkpoint)


def test_factory_and_bad_input(tiny_checkpoint, image):
    seg = make_segmenter(SegmenterConfig(backend="sam3", sam3=permissive(tiny_checkpoint)))
    assert isinstance(seg, Sam3Segmenter)
    with pytest.raises(ValueError, match="at least one prompt"):
        seg.segment(image, [])
    with pytest.raises(ValueError, match="uint8"):
        seg.segment(image.astype(np.float32), PROMPTS)
    with pytest.raises(UnknownBackendError, match="sam4"):
        make_segmenter(SegmenterConfig(), backend="sam4")


def test_missing_weights_names_the_path(tmp_path):
    missing = tmp_path / "no_such_sam3"
    with pytest.raises(ModelLoadError, match=str(missing)):
        Sam3Segmenter(Sam3Config(checkpoint=str(missing), device="cpu"))
    with pytest.raises(ModelLoadError, match="HF cache .*facebook/sam3-not-in-cache"):
        Sam3Segmenter(Sam3Config(checkpoint="facebook/sam3-not-in-cache", device="cpu"))
    (tmp_path / "empty_ckpt").mkdir()
    with pytest.raises(ModelLoadError, match="no config.json"):
        Sam3Segmenter(Sam3Config(checkpoint=str(tmp_path / "empty_ckpt"), device="cpu"))


def test_missing_transformers_says_which_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "transformers", None)  # import transformers -> ImportError
    with pytest.raises(MissingDependencyError, match=r"pip install \.\[sam3\]"):
        Sam3Segmenter(Sam3Config(device="cpu"))


# ------------------------------------------------------------------ post-processing on known shapes
def test_clean_mask_fills_pinholes_keeps_openings_drops_specks():
    m = np.zeros((60, 80), bool)
    cv2.circle(m.view(np.uint8), (30, 30), 20, 1, 6)  # a ring like a mug handle: its 14 px radius opening is real
    m[10:20, 60:70] = True  # a blob with a pinhole
    m[14:16, 64:66] = False
    m[50:52, 70:72] = True  # a 4 px speck
    out = clean_mask(m, min_area_px=10, fill_holes=True, max_hole_area_px=16)
    assert out[14:16, 64:66].all()  # pinhole filled
    assert not out[30, 30]  # the ring's opening kept
    assert not out[50:52, 70:72].any()  # speck removed
    assert mask_iou(out[:, :55], m[:, :55]) == 1.0  # the ring itself untouched


def test_postprocess_threshold_resize_nms_and_cap():
    cfg = Sam3Config(score_threshold=0.5, mask_threshold=0.5, min_area_px=10, nms_iou=0.7,
                     max_instances_per_prompt=2)
    probs = np.zeros((4, 24, 32), np.float32)
    probs[0, 4:12, 4:12] = 0.9  # best
    probs[1, 4:12, 4:13] = 0.9  # near duplicate of 0 -> suppressed
    probs[2, 14:22, 20:30] = 0.8  # a second instance
    probs[3, 0:24, 0:32] = 0.9  # low score -> dropped
    scores = np.array([0.95, 0.9, 0.7, 0.3])
    masks = postprocess(probs, scores, "pot handle", (48, 64), cfg)
    assert [m.instance for m in masks] == [0, 1] and all(m.label == "pot handle" for m in masks)
    assert masks[0].mask.shape == (48, 64)
    expected = np.zeros((48, 64), bool)
    expected[8:24, 8:24] = True  # the 2x upscaled square
    assert mask_iou(masks[0].mask, expected) > 0.9
    assert masks[1].score == pytest.approx(0.7)


@pytest.mark.weights
@pytest.mark.skipif(not os.environ.get("ROBOSEG_SAM3_CHECKPOINT"),
                    reason="set ROBOSEG_SAM3_CHECKPOINT to a local SAM3 checkpoint folder or cached repo id")
def test_real_checkpoint_segments_a_red_disc():
    img = np.full((480, 640, 3), 235, np.uint8)
    cv2.circle(img, (320, 240), 90, (200, 20, 20), -1)
    truth = np.zeros((480, 640), np.uint8)
    cv2.circle(truth, (320, 240), 90, 1, -1)
    seg = Sam3Segmenter(Sam3Config(checkpoint=os.environ["ROBOSEG_SAM3_CHECKPOINT"], score_threshold=0.3))
    masks = seg.segment(img, ["red circle"])
    assert masks and max(mask_iou(m.mask, truth.astype(bool)) for m in masks) > 0.8
