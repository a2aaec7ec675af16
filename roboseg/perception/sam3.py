"""The ``sam3`` segmenter: Meta's SAM3 through Hugging Face ``transformers`` (``Sam3Model``), part names as text
(concept) prompts.

Loading: ``Sam3Model.from_pretrained`` and the checkpoint's CLIP tokenizer from a local folder, or from a hub repo id
that is already in the local HF cache (``local_files_only=True``: nothing is downloaded). CUDA when present, else CPU.

Per image: the vision features are computed once; the prompts run in batches of ``prompts_per_batch`` against
those features. Pre-processing replicates ``Sam3ImageProcessor`` (resize to the model's square input, rescale to
[0, 1], normalise with the checkpoint's mean/std from ``preprocessor_config.json``) in plain torch, because the
transformers image processor needs torchvision, whose PyPI wheels are CUDA builds that do not load beside a CPU
torch. Post-processing follows ``post_process_instance_segmentation`` (score = query score x presence score, masks
resized to the image and thresholded), then adds what the mapper needs: speck removal and a minimum area, filling
of small holes only (the opening of a mug handle stays open), mask NMS per prompt and a cap on instances.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import cv2
import numpy as np

from roboseg.errors import ConfigError, MissingDependencyError, ModelLoadError
from roboseg.perception.config import Sam3Config
from roboseg.perception.segmenter import PartMask, Segmenter, check_segment_inputs

log = logging.getLogger(__name__)

SAM3_INSTALL = "pip install .[sam3]"
TEXT_MAX_TOKENS = 32  # SAM3's CLIP text encoder context (Sam3Processor pads to this)
DEFAULT_MEAN_STD = (0.5, 0.5, 0.5)  # IMAGENET_STANDARD_MEAN / _STD, Sam3ImageProcessor's defaults
PRE_NMS_FACTOR = 4  # candidates per prompt looked at before NMS, as a multiple of max_instances_per_prompt


def _import_sam3():
    try:
        import torch
        from transformers import AutoTokenizer, Sam3Model
    except ImportError as exc:
        raise MissingDependencyError("transformers", backend="sam3", install=SAM3_INSTALL) from exc
    return torch, AutoTokenizer, Sam3Model


def resolve_checkpoint(checkpoint: str) -> Path:
    """The local folder of ``checkpoint``: the path itself, or the HF-cache snapshot of a repo id.

    Raises ModelLoadError naming every place it looked.
    """
    path = Path(os.path.expanduser(checkpoint))
    if path.is_dir():
        if not (path / "config.json").is_file():
            raise ModelLoadError(f"SAM3 checkpoint folder {path} has no config.json; point perception.segmenter.sam3."
                                 "checkpoint at a folder saved by Sam3Model.save_pretrained (config.json, "
                                 "model.safetensors, tokenizer files)")
        return path
    looked = [str(path)]
    if "/" in checkpoint and not path.exists() and not checkpoint.startswith((".", "/", "~")):
        try:
            from huggingface_hub import constants, snapshot_download
            looked.append(f"HF cache {constants.HF_HUB_CACHE} (repo {checkpoint})")
            return Path(snapshot_download(checkpoint, local_files_only=True))
        except ImportError:
            pass
        except Exception as exc:  # noqa: BLE001 - LocalEntryNotFoundError & co.: not in the cache
            log.debug("HF cache lookup of %s failed: %s", checkpoint, exc)
    raise ModelLoadError(f"no SAM3 weights found; looked in: {'; '.join(looked)}. Copy the checkpoint there (e.g. "
                         "`huggingface-cli download facebook/sam3` on a machine with internet, then copy the cache) "
                         "or set perception.segmenter.sam3.checkpoint to its local folder")


def _preprocessing(path: Path, image_size: int) -> tuple[int, np.ndarray, np.ndarray, float]:
    """(square input size px, mean (3,), std (3,), rescale factor) from preprocessor_config.json, else defaults."""
    size, mean, std, rescale = image_size, DEFAULT_MEAN_STD, DEFAULT_MEAN_STD, 1.0 / 255.0
    cfg_file = path / "preprocessor_config.json"
    if cfg_file.is_file():
        data = json.loads(cfg_file.read_text())
        data = data.get("image_processor", data)
        s = data.get("size") or {}
        size = int(s.get("height", s.get("shortest_edge", size))) if isinstance(s, dict) else int(s)
        mean = tuple(data.get("image_mean", mean))
        std = tuple(data.get("image_std", std))
        rescale = float(data.get("rescale_factor", rescale))
    return size, np.asarray(mean, np.float32), np.asarray(std, np.float32), rescale


# ---------------------------------------------------------------------------------------------- post-processing
def clean_mask(mask: np.ndarray, *, min_area_px: int, fill_holes: bool, max_hole_area_px: int) -> np.ndarray:
    """Drop connected components smaller than ``min_area_px`` and fill enclosed holes up to ``max_hole_area_px``.

    Holes are background components not touching the image border (8-connected foreground, 4-connected
    background). Large holes are real openings (a mug handle's loop) and are kept.
    """
    m = mask.astype(np.uint8)
    if min_area_px > 0 and m.any():
        n, lab, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
        small = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] < min_area_px) + 1
        if small.size:
            m[np.isin(lab, small)] = 0
    if fill_holes and max_hole_area_px > 0 and m.any():
        bg = (m == 0).astype(np.uint8)
        n, lab, stats, _ = cv2.connectedComponentsWithStats(bg, connectivity=4)
        h, w = m.shape
        for k in range(1, n):
            x, y, bw, bh, area = stats[k]
            touches_border = x == 0 or y == 0 or x + bw == w or y + bh == h
            if not touches_border and area <= max_hole_area_px:
                m[lab == k] = 1
    return m.astype(bool)


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    inter = np.count_nonzero(a & b)
    union = np.count_nonzero(a | b)
    return inter / union if union else 0.0


def postprocess(probs: np.ndarray, scores: np.ndarray, label: str, image_hw: tuple[int, int],
                cfg: Sam3Config) -> list[PartMask]:
    """Masks of one prompt from per-query mask probabilities ``probs`` (Q, h, w) and scores (Q,) in [0, 1].

    Keeps queries scoring above the threshold (best first, at most PRE_NMS_FACTOR x the instance cap), resizes each
    probability map to the image (bilinear), thresholds it, cleans it (:func:`clean_mask`), drops masks under the
    minimum area, suppresses duplicates (IoU above ``nms_iou`` with a better mask) and caps the count.
    """
    h, w = image_hw
    order = [int(i) for i in np.argsort(-scores, kind="stable") if scores[i] > cfg.score_threshold]
    order = order[: cfg.max_instances_per_prompt * PRE_NMS_FACTOR]
    kept: list[PartMask] = []
    for q in order:
        prob = probs[q].astype(np.float32)
        if prob.shape != (h, w):
            prob = cv2.resize(prob, (w, h), interpolation=cv2.INTER_LINEAR)
        m = clean_mask(prob > cfg.mask_threshold, min_area_px=cfg.min_area_px, fill_holes=cfg.fill_holes,
                       max_hole_area_px=cfg.max_hole_area_px)
        if np.count_nonzero(m) < max(1, cfg.min_area_px):
            continue
        if any(mask_iou(m, k.mask) > cfg.nms_iou for k in kept):
            continue
        kept.append(PartMask(mask=m, label=label, score=float(np.clip(scores[q], 0.0, 1.0)), instance=len(kept)))
        if len(kept) >= cfg.max_instances_per_prompt:
            break
    return kept


# ---------------------------------------------------------------------------------------------- the backend
class Sam3Segmenter(Segmenter):
    """SAM3 text-prompted instance segmentation of part names."""

    name = "sam3"

    def __init__(self, cfg: Sam3Config | None = None):
        self.cfg = cfg or Sam3Config()
        torch, AutoTokenizer, Sam3Model = _import_sam3()
        self._torch = torch
        if self.cfg.device == "auto":
            device = "cuda" if torch.cuda.is_available() else "cpu"
        elif self.cfg.device == "cuda" and not torch.cuda.is_available():
            raise ConfigError("perception.segmenter.sam3.device is 'cuda' but torch sees no CUDA device; use 'auto' "
                              "or 'cpu'")
        else:
            device = self.cfg.device
        self.device = torch.device(device)
        self.dtype = getattr(torch, self.cfg.dtype) if device == "cuda" else torch.float32
        path = resolve_checkpoint(self.cfg.checkpoint)
        try:
            self.model = Sam3Model.from_pretrained(str(path), local_files_only=True, dtype=self.dtype)
            self.tokenizer = AutoTokenizer.from_pretrained(str(path), local_files_only=True)
        except (OSError, ValueError) as exc:
            raise ModelLoadError(f"cannot load SAM3 from {path}: {exc}") from exc
        self.model.to(self.device).eval()
        self.input_size, mean, std, self.rescale = _preprocessing(path, int(self.model.config.image_size))
        self._mean = torch.as_tensor(mean, device=self.device).view(1, 3, 1, 1)
        self._std = torch.as_tensor(std, device=self.device).view(1, 3, 1, 1)
        self.path = path
        log.info("sam3 segmenter: %s on %s (%s), input %d px", path, self.device, self.dtype, self.input_size)

    def preprocess(self, image_rgb: np.ndarray):
        """(1, 3, S, S) normalised pixel tensor of an (H, W, 3) uint8 RGB image."""
        torch = self._torch
        x = torch.from_numpy(image_rgb).to(self.device).permute(2, 0, 1)[None].float()
        x = torch.nn.functional.interpolate(x, size=(self.input_size, self.input_size), mode="bilinear",
                                            align_corners=False, antialias=True)
        x = (x * self.rescale - self._mean) / self._std
        return x.to(self.dtype)

    def _text(self, prompts: list[str]):
        """Token ids and attention mask (B, 32) for a batch of prompts."""
        enc = self.tokenizer(prompts, padding="max_length", max_length=TEXT_MAX_TOKENS, truncation=True,
                             return_tensors="pt")
        return enc["input_ids"].to(self.device), enc["attention_mask"].to(self.device)

    @staticmethod
    def _repeat(vision, n: int):
        """Vision features of one image repeated for a batch of n prompts."""
        def rep(v):
            if v is None:
                return None
            if isinstance(v, (tuple, list)):
                return type(v)(rep(t) for t in v)
            return v.expand(n, *v.shape[1:])
        return type(vision)(**{k: rep(v) for k, v in vision.items()})

    def segment(self, image_rgb: np.ndarray, prompts: list[str]) -> list[PartMask]:
        img = check_segment_inputs(image_rgb, prompts)
        torch = self._torch
        h, w = img.shape[:2]
        unique = list(dict.fromkeys(prompts))
        out: list[PartMask] = []
        with torch.inference_mode():
            vision = self.model.get_vision_features(pixel_values=self.preprocess(img))
            step = self.cfg.prompts_per_batch
            for s in range(0, len(unique), step):
                batch = unique[s:s + step]
                ids, attn = self._text(batch)
                res = self.model(vision_embeds=self._repeat(vision, len(batch)), input_ids=ids, attention_mask=attn)
                scores = res.pred_logits.float().sigmoid()
                if res.presence_logits is not None:
                    scores = scores * res.presence_logits.float().sigmoid()
                probs = res.pred_masks.float().sigmoid()
                for b, label in enumerate(batch):
                    out.extend(postprocess(probs[b].cpu().numpy(), scores[b].cpu().numpy(), label, (h, w), self.cfg))
        log.debug("sam3: %d masks for %d prompts on a %dx%d image", len(out), len(unique), w, h)
        return out

    def close(self) -> None:
        self.model = None
        if self._torch.cuda.is_available():
            self._torch.cuda.empty_cache()
