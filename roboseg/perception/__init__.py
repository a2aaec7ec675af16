"""Perception front end: functional-part discovery, text-prompted part segmentation, task-to-part resolution.

Interfaces: :class:`PartDiscoverer` (``discovery``), :class:`Segmenter` (``segmenter``), :class:`TaskResolver`
(``resolver``); backends are chosen by name from the ``perception`` config section through ``make_discoverer``,
``make_segmenter`` and ``make_resolver``. Optional SDKs (transformers, sentence-transformers) are imported lazily
inside their backends, so importing this package needs neither.
"""

from roboseg.perception.discovery import Discovery, PartDiscoverer, make_discoverer
from roboseg.perception.discovery_fallback import discover_parts, discover_with_fallback
from roboseg.perception.resolver import Resolution, TaskResolver, make_resolver
from roboseg.perception.segmenter import PartMask, Segmenter, make_segmenter

__all__ = ["Discovery", "PartDiscoverer", "make_discoverer", "discover_with_fallback", "discover_parts", "PartMask", "Segmenter",
           "make_segmenter", "Resolution", "TaskResolver", "make_resolver"]
