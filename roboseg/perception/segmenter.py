"""Segmenter interface: an RGB image and a vocabulary of part names in, labelled instance masks out.

Backends (chosen by name from ``perception.segmenter.backend``): ``sam3`` (Meta's SAM3 through Hugging Face
``transformers``, in ``roboseg.perception.sam3``) and the simulated segmenter built on the twin's ground truth
(written alongside the mapper). Every backend returns :class:`PartMask` objects whose ``label`` is one of the
prompts it was given, exactly as spelled, so the mapper can vote by part name.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from roboseg.errors import UnknownBackendError


@dataclass(frozen=True)
class PartMask:
    """One instance mask of one part.

    mask: (H, W) bool, True on the part's pixels, same size as the input image.
    label: the prompt (part name) this mask answers, spelled exactly as given.
    score: the segmenter's confidence in [0, 1].
    instance: optional per-image instance number within ``label`` (0, 1, ... for two pot handles); None if the
        backend does not tell instances apart.
    """

    mask: np.ndarray
    label: str
    score: float
    instance: int | None = None

    def __post_init__(self):
        m = np.asarray(self.mask)
        if m.ndim != 2:
            raise ValueError(f"PartMask.mask must be (H, W), got shape {m.shape}")
        if m.dtype != bool:
            object.__setattr__(self, "mask", m.astype(bool))
        if not 0.0 <= float(self.score) <= 1.0:
            raise ValueError(f"PartMask.score must lie in [0, 1], got {self.score}")

    @property
    def area_px(self) -> int:
        """Number of mask pixels."""
        return int(np.count_nonzero(self.mask))


class Segmenter(ABC):
    """Text-prompted part segmenter. ``name`` identifies the backend in logs and reports."""

    name: str = "segmenter"
    #: True for stand-ins that read the simulator's ground truth; reports label their results as simulated.
    simulated: bool = False

    @abstractmethod
    def segment(self, image_rgb: np.ndarray, prompts: list[str]) -> list[PartMask]:
        """Masks for the given part names in one image.

        image_rgb: (H, W, 3) uint8 RGB.
        prompts: part names (self-contained, e.g. "mug handle"); every returned mask's ``label`` is one of them.
        Returns zero or more masks per prompt, each (H, W) bool.
        """

    def close(self) -> None:
        """Release models / devices. Default: nothing to release."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def check_segment_inputs(image_rgb: np.ndarray, prompts: list[str]) -> np.ndarray:
    """Validate a ``segment`` call's inputs; returns the image as a C-contiguous uint8 (H, W, 3) array.

    Raises ValueError naming the problem (wrong shape or dtype, empty or non-string prompts).
    """
    img = np.asarray(image_rgb)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"segment() needs an (H, W, 3) RGB image, got shape {img.shape}")
    if img.dtype != np.uint8:
        raise ValueError(f"segment() needs a uint8 image, got {img.dtype}")
    if not prompts:
        raise ValueError("segment() needs at least one prompt (part name)")
    for p in prompts:
        if not isinstance(p, str) or not p.strip():
            raise ValueError(f"segment() prompts must be non-empty strings, got {p!r}")
    return np.ascontiguousarray(img)


# Backend name -> "module:Class". A class is built as Class(cfg.<name>, **kwargs) when the segmenter config has a
# section of that name, else Class(**kwargs). The simulated segmenter registers itself here (or adds a line).
SEGMENTER_BACKENDS: dict[str, str] = {"sam3": "roboseg.perception.sam3:Sam3Segmenter",
                                      "sim": "roboseg.perception.sim_segmenter:SimSegmenter"}


def register_segmenter_backend(name: str, target: str) -> None:
    """Make ``make_segmenter`` know backend ``name``, implemented by ``target`` = "package.module:Class"."""
    if ":" not in target:
        raise ValueError(f"segmenter backend target must look like 'package.module:Class', got {target!r}")
    SEGMENTER_BACKENDS[name] = target


def make_segmenter(cfg, *, backend: str | None = None, **kwargs) -> Segmenter:
    """The segmenter named by ``backend`` (default ``cfg.backend``) from a ``SegmenterConfig``.

    Backends import lazily: asking for ``sam3`` without transformers raises MissingDependencyError then.
    """
    name = backend or cfg.backend
    if name not in SEGMENTER_BACKENDS:
        raise UnknownBackendError(name, SEGMENTER_BACKENDS)
    module, cls = SEGMENTER_BACKENDS[name].split(":")
    klass = getattr(importlib.import_module(module), cls)
    section = getattr(cfg, name, None)
    return klass(section, **kwargs) if section is not None else klass(**kwargs)
