"""Functional-part discovery (SPEC module A): one RGB view in, the object's name and 1-3 part names out.

Backends, chosen by ``perception.discovery.backend``: ``openai`` (a VLM behind an OpenAI-compatible endpoint,
:mod:`roboseg.perception.discovery_openai`), ``sim`` (the twin's part list, a simulated stand-in,
:mod:`roboseg.perception.discovery_sim`) and ``fixed`` (parts from config or the command line). Every backend's
answer goes through the same validator (:mod:`roboseg.perception.discovery_parse`). Only ``parts`` becomes the
segmenter's vocabulary; the rationale is logged, never used downstream.
"""

from __future__ import annotations

import json
import logging
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from roboseg.errors import UnknownBackendError
from roboseg.perception.config import DiscoveryConfig, FixedDiscoveryConfig
from roboseg.perception.discovery_parse import ParsedAnswer, parse_answer
from roboseg.perception.image_io import check_rgb

log = logging.getLogger(__name__)


@dataclass
class Discovery:
    """A validated discovery result.

    object: object name; parts: 1..3 unique self-contained part names (the segmenter's vocabulary);
    rationale: the model's ``_cot`` (log only); backend: which discoverer answered; raw: its raw answer text;
    repaired: notes on every repair the validator made; simulated: True for the twin's stand-in;
    fallback_used / reason: set by :func:`discover_with_fallback` when the answer is not the backend's own;
    ground_truth: part name -> library part name, only from the ``sim`` backend (for paraphrased names).
    """

    object: str
    parts: list[str]
    rationale: str = ""
    backend: str = ""
    raw: str = ""
    repaired: list[str] = field(default_factory=list)
    simulated: bool = False
    fallback_used: bool = False
    reason: str = ""
    ground_truth: dict[str, str] = field(default_factory=dict)

    @classmethod
    def from_parsed(cls, parsed: ParsedAnswer, *, backend: str, raw: str, simulated: bool = False,
                    **kw) -> Discovery:
        return cls(object=parsed.object, parts=list(parsed.parts), rationale=parsed.rationale, backend=backend,
                   raw=raw, repaired=list(parsed.repaired), simulated=simulated, **kw)

    def to_dict(self) -> dict:
        """JSON-ready summary for commands and reports: everything but the rationale and the raw text."""
        out = {"object": self.object, "parts": list(self.parts), "backend": self.backend,
               "simulated": self.simulated, "repaired": list(self.repaired),
               "fallback_used": self.fallback_used, "reason": self.reason}
        if self.ground_truth:
            out["ground_truth"] = dict(self.ground_truth)
        return out


class PartDiscoverer(ABC):
    """Names the object in view and its functional parts."""

    name: str = "discoverer"
    simulated: bool = False

    def __init__(self, max_parts: int = 3):
        self.max_parts = max_parts

    @abstractmethod
    def discover(self, image_rgb: np.ndarray, *, hint: str | None = None) -> Discovery:
        """Discover the parts in one (H, W, 3) uint8 RGB image.

        hint: the expected object name, if known (prompt context, and used to complete answers that omit it).
        Raises DiscoveryParseError for a hopeless answer, EndpointError subclasses for endpoint failures.
        """

    def _finish(self, raw: str, *, hint: str | None, **kw) -> Discovery:
        """Validate ``raw`` with the shared parser and log the result (rationale at INFO, never downstream)."""
        parsed = parse_answer(raw, hint=hint, max_parts=self.max_parts)
        result = Discovery.from_parsed(parsed, backend=self.name, raw=raw, simulated=self.simulated, **kw)
        log.info("discovery (%s%s): object %r, parts %s", self.name, ", simulated stand-in" if self.simulated
                 else "", result.object, result.parts)
        if parsed.rationale:
            log.info("discovery rationale (_cot, not used downstream): %s", parsed.rationale)
        for note in parsed.repaired:
            log.info("discovery answer repaired: %s", note)
        return result


class FixedDiscoverer(PartDiscoverer):
    """Parts given in config or on the command line; the image is not looked at."""

    name = "fixed"

    def __init__(self, cfg: FixedDiscoveryConfig | None = None, *, parts: list[str] | None = None,
                 object_name: str | None = None, max_parts: int = 3):
        super().__init__(max_parts)
        cfg = cfg or FixedDiscoveryConfig()
        self.parts = list(parts if parts is not None else cfg.parts)
        self.object_name = object_name or cfg.object

    def discover(self, image_rgb: np.ndarray | None = None, *, hint: str | None = None) -> Discovery:
        if image_rgb is not None:
            check_rgb(image_rgb)
        obj = hint or self.object_name
        raw = json.dumps({"object": obj, "parts": self.parts})
        return self._finish(raw, hint=hint)


def make_discoverer(cfg: DiscoveryConfig, *, backend: str | None = None, seed: int = 0, object_spec=None,
                    parts: list[str] | None = None, object_name: str | None = None) -> PartDiscoverer:
    """The discoverer named by ``backend`` (default ``cfg.backend``).

    seed: the sim backend's paraphrase generator seed; object_spec: ObjectSpec or library name for ``sim``;
    parts / object_name: override the ``fixed`` backend's config.
    """
    name = backend or cfg.backend
    if name == "openai":
        from roboseg.perception.discovery_openai import OpenAIDiscoverer
        return OpenAIDiscoverer(cfg.openai, max_parts=cfg.max_parts)
    if name == "sim":
        from roboseg.perception.discovery_sim import SimDiscoverer
        return SimDiscoverer(object_spec, cfg.sim, rng=np.random.default_rng(seed), max_parts=cfg.max_parts)
    if name == "fixed":
        return FixedDiscoverer(cfg.fixed, parts=parts, object_name=object_name, max_parts=cfg.max_parts)
    raise UnknownBackendError(name, ["openai", "sim", "fixed"])
