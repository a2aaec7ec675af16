"""Perception front end: functional-part discovery, text-prompted part segmentation, task-to-part resolution.

Optional SDKs (transformers, sentence-transformers) are imported lazily inside their backends.
"""

from roboseg.perception.segmenter import PartMask, Segmenter

__all__ = ["PartMask", "Segmenter"]
