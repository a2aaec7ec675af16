"""The ``sim`` discoverer: the digital twin's part list for the object in view. A simulated stand-in for a VLM.

It answers what a perfect VLM would, from the object library (``roboseg.objects``), optionally rephrasing part
names ("watering can spout" -> "spout of the watering can") with a seeded generator so downstream code is tested
against naming variation. The answer passes through the same validator as a real model's; ``ground_truth`` maps
each returned name back to the library part name.
"""

from __future__ import annotations

import json
import logging

import numpy as np

from roboseg.perception.config import SimDiscoveryConfig
from roboseg.perception.discovery import Discovery, PartDiscoverer
from roboseg.perception.discovery_parse import clean_name, make_self_contained
from roboseg.perception.image_io import check_rgb

log = logging.getLogger(__name__)

_TEMPLATES = ("{tail} of the {obj}", "{obj}'s {tail}", "{tail} on the {obj}")


def display_name(object_name: str) -> str:
    """Library ids ("watering_can") as words ("watering can")."""
    return " ".join(object_name.replace("_", " ").replace("-", " ").split())


def paraphrase(part: str, object_name: str, rng: np.random.Generator) -> str:
    """One rephrasing of a self-contained part name that still names the object."""
    obj = display_name(object_name)
    words, obj_words = part.split(), obj.split()
    if [w.lower() for w in words[: len(obj_words)]] == [w.lower() for w in obj_words] and len(words) > len(obj_words):
        tail = " ".join(words[len(obj_words):])
    else:
        tail = part
    template = _TEMPLATES[int(rng.integers(len(_TEMPLATES)))]
    return template.format(tail=tail, obj=obj)


class SimDiscoverer(PartDiscoverer):
    """Part list of a library object (an ObjectSpec or its library name), logged as a simulated stand-in."""

    name = "sim"
    simulated = True

    def __init__(self, object_spec=None, cfg: SimDiscoveryConfig | None = None, *,
                 rng: np.random.Generator | None = None, max_parts: int = 3):
        super().__init__(max_parts)
        self.cfg = cfg or SimDiscoveryConfig()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.object_spec = object_spec

    def _spec(self, hint: str | None):
        spec = self.object_spec if self.object_spec is not None else hint
        if spec is None:
            raise ValueError("the sim discoverer needs the object in view: pass its ObjectSpec or library name "
                             "(e.g. --object mug)")
        if isinstance(spec, str):
            from roboseg.objects import get_object  # the library is optional for the other backends
            spec = get_object(spec)  # raises UnknownObjectError listing valid names
        return spec

    def discover(self, image_rgb: np.ndarray | None = None, *, hint: str | None = None) -> Discovery:
        if image_rgb is not None:
            check_rgb(image_rgb)
        spec = self._spec(hint)
        obj = display_name(spec.name)
        names = list(dict.fromkeys(spec.part_names))  # two "pot handle" instances share one prompt
        truth: dict[str, str] = {}
        answer_parts = []
        for part in names:
            said = part
            if self.cfg.paraphrase and self.rng.random() < self.cfg.paraphrase_probability:
                said = paraphrase(part, spec.name, self.rng)
            answer_parts.append(said)
            truth[make_self_contained(clean_name(said), obj)] = part
        log.info("sim discoverer: simulated stand-in for a VLM, answering from the object library (%s)", spec.name)
        raw = json.dumps({"object": obj, "parts": answer_parts,
                          "_cot": f"simulated: library part list of {spec.name!r}"})
        result = self._finish(raw, hint=obj)
        result.ground_truth = {p: truth[p] for p in result.parts if p in truth}
        return result
