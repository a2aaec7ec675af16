"""The models a run uses, each chosen by name from config, each replaceable (tests inject faulty ones here).

discoverer (``perception.discovery.backend``), task resolver (``perception.resolver.backend``), segmenter
(``perception.segmenter.backend``, built when the mapper starts), grasp proposers (``grasp.proposer`` then
``run.proposer_fallback``) and the grasp motion planning (IK + collision + Ruckig).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

log = logging.getLogger(__name__)


@dataclass
class Backends:
    object_spec: Any
    discoverer: Any
    resolver: Any
    proposers: list[tuple[str, Callable[[], Any]]]
    segmenter_factory: Callable[[Any], Any]  # (discovery or None) -> Segmenter
    planning_factory: Callable[[], Any]
    discovery_cache: Any = None
    notes: dict = field(default_factory=dict)

    def make_segmenter(self, discovery=None):
        """The segmenter for a scan; ``discovery`` (the validated part list) lets the simulated one answer under the
        discovered part names."""
        return self.segmenter_factory(discovery)

    def make_planning(self):
        return self.planning_factory()

    def describe(self) -> dict:
        d = self.discoverer
        return {"discoverer": d.name, "discoverer_simulated": bool(getattr(d, "simulated", False)),
                "resolver": getattr(self.resolver, "name", "?"), "proposers": [n for n, _f in self.proposers],
                **self.notes}


def sim_part_names(spec, discovery=None) -> list[str]:
    """The library's part names in label-index order, each replaced by the name the discoverer used for it (its
    ``ground_truth`` map), so the simulated segmenter answers the prompts the mapper votes with."""
    said = {lib: name for name, lib in (getattr(discovery, "ground_truth", None) or {}).items()}
    return [said.get(p, p) for p in spec.part_names]


def default_segmenter_factory(cfg, spec, seed: int) -> Callable[[Any], Any]:
    """``perception.segmenter.backend``: ``sam3`` (the real model) or ``sim`` (ground-truth labels through a noise
    model: a simulated stand-in that needs the twin's frames and the object description). The factory takes the
    run's Discovery (or None)."""
    from roboseg.perception.segmenter import make_segmenter

    seg_cfg = cfg.perception.segmenter
    if seg_cfg.backend == "sim":
        if spec is None:
            raise ValueError("the simulated segmenter needs the object description (--object / --object-file)")
        return lambda discovery=None: make_segmenter(seg_cfg, part_names=sim_part_names(spec, discovery), seed=seed)
    return lambda discovery=None: make_segmenter(seg_cfg)


def make_backends(cfg, spec, seed: int, *, discoverer=None, resolver=None, proposer=None,
                  segmenter_factory: Callable[[Any], Any] | None = None,
                  planning_factory: Callable[[], Any] | None = None) -> Backends:
    """The run's backends from config; any of them can be given instead (fault injection, other models)."""
    from roboseg.perception.discovery import make_discoverer
    from roboseg.perception.discovery_fallback import DiscoveryCache
    from roboseg.perception.resolver import make_resolver
    from roboseg.runtime.grasping import GraspPlanning, make_proposers

    dcfg = cfg.perception.discovery
    if discoverer is None:
        discoverer = make_discoverer(dcfg, seed=seed, object_spec=spec,
                                     object_name=spec.name if spec is not None else None)
    if resolver is None:
        resolver = make_resolver(cfg.perception)
    cache = DiscoveryCache(dcfg.cache_file) if dcfg.cache_file else None
    return Backends(
        object_spec=spec, discoverer=discoverer, resolver=resolver,
        proposers=make_proposers(cfg, proposer),
        segmenter_factory=segmenter_factory or default_segmenter_factory(cfg, spec, seed),
        planning_factory=planning_factory or (lambda: GraspPlanning(cfg)),
        discovery_cache=cache,
        notes={"segmenter": cfg.perception.segmenter.backend})
