"""The ``openai`` discoverer: a vision-language model (reference: Qwen3-VL) behind an OpenAI-compatible endpoint.

Sends the RGB view as a base64 data URL in an ``image_url`` content part with a prompt asking for
``{"object": ..., "parts": [...], "_cot": ...}``; the answer goes through the shared validator.
"""

from __future__ import annotations

import logging

import numpy as np

from roboseg.perception.chat_client import ChatClient
from roboseg.perception.config import OpenAIDiscoveryConfig
from roboseg.perception.discovery import Discovery, PartDiscoverer
from roboseg.perception.image_io import check_rgb, encode_data_url

log = logging.getLogger(__name__)

SYSTEM_PROMPT = (
    "You are the perception module of a robot arm with a parallel-jaw gripper. You look at one camera image of an "
    "object on a table and name the object and its functional parts, the regions a robot may need to grasp or "
    "avoid to use, pour from, open or hand over the object. Answer with one JSON object and nothing else."
)

USER_PROMPT = (
    "Name the main object in this image and list one to three functional parts worth segmenting for manipulation "
    "(for example a handle, a spout, a blade, a head, a cap, the body). Ignore textures, shadows, seams, stickers "
    "and the table. Each part name must stand on its own and include the object's name, e.g. \"mug handle\", not "
    "\"handle\", because several objects may be in view.\n"
    "Answer exactly in this JSON format:\n"
    '{"object": "<object name>", "parts": ["<object> <part>", ...], "_cot": "<one or two sentences of reasoning>"}'
)


def build_messages(data_url: str, hint: str | None = None) -> list[dict]:
    """The chat messages for one discovery request (system prompt, then text + image)."""
    text = USER_PROMPT
    if hint:
        text += f"\nThe object is expected to be a {hint}; correct this if the image shows otherwise."
    return [
        {"role": "system", "content": SYSTEM_PROMPT},
        {"role": "user", "content": [
            {"type": "text", "text": text},
            {"type": "image_url", "image_url": {"url": data_url}},
        ]},
    ]


class OpenAIDiscoverer(PartDiscoverer):
    """VLM part discovery through an OpenAI-compatible chat-completions endpoint."""

    name = "openai"

    def __init__(self, cfg: OpenAIDiscoveryConfig | None = None, *, max_parts: int = 3, client: ChatClient | None = None):
        super().__init__(max_parts)
        self.cfg = cfg or OpenAIDiscoveryConfig()
        self.client = client or ChatClient(self.cfg)

    def discover(self, image_rgb: np.ndarray, *, hint: str | None = None) -> Discovery:
        img = check_rgb(image_rgb)
        url = encode_data_url(img, fmt=self.cfg.image_format, jpeg_quality=self.cfg.jpeg_quality,
                              max_side_px=self.cfg.max_image_side_px)
        log.info("asking %s (model %s) for the parts of a %dx%d view", self.client.url, self.cfg.model,
                 img.shape[1], img.shape[0])
        raw = self.client.chat(build_messages(url, hint))
        log.debug("raw discovery answer: %r", raw)
        return self._finish(raw, hint=hint)
