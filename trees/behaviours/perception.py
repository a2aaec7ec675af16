"""Perception behaviours: first view, part discovery (one attempt; the tree retries), fallback parts, task resolution."""

from __future__ import annotations

import json
import logging

from py_trees.common import Status

from roboseg.errors import DiscoveryError
from trees import keys
from trees.behaviours.base import JobBehaviour, RoboSegBehaviour

log = logging.getLogger(__name__)


def object_hint(request) -> str:
    """The object name as words ("watering_can" -> "watering can"): the VLM's context and the fallback's object."""
    return " ".join(request.object_name.replace("_", " ").replace("-", " ").split())


class CaptureFirstView(JobBehaviour):
    """Move to the informative first view (the home pose looks down at the placement region) and take one frame."""

    READS = (keys.REQUEST,)
    WRITES = (keys.FIRST_FRAME,)
    STAGE = "discovery"
    MOVES_ARM = True
    SUMMARY = "home pose, one RGB-D frame"

    def start(self):
        cell, home = self.ctx.cell, self.ctx.cfg.robot.home_q

        def work(job):
            job.report("moving to the first view")
            if not cell.move_to(home):
                from roboseg.errors import SafetyStop

                raise SafetyStop("the arm was stopped on the way to the first view")
            job.report("reading a frame")
            return cell.read_frame()
        return work

    def finish(self, frame) -> Status:
        self.set(keys.FIRST_FRAME, frame)
        from roboseg.sim.snapshot import write_rgb_png

        p = self.ctx.path("first_frame.png")
        write_rgb_png(p, frame.colour)
        self.ctx.add_artefact("first_frame", p)
        return self.succeed(f"frame {frame.colour.shape[1]}x{frame.colour.shape[0]}, "
                            f"{frame.valid_depth_fraction:.0%} valid depth")


class DiscoverParts(JobBehaviour):
    """One discovery attempt (the VLM, or the backend configured): malformed or failed answers are FAILURE, so a
    Retry decorator above can ask again."""

    READS = (keys.REQUEST, keys.FIRST_FRAME, keys.DISCOVERY_FAILURES)
    WRITES = (keys.DISCOVERY, keys.PARTS, keys.DISCOVERY_FAILURES)
    STAGE = "discovery"
    WORKER = "compute"
    SUMMARY = "VLM: object name + 1-3 part names"

    def start(self):
        frame = self.get(keys.FIRST_FRAME)
        discoverer = self.ctx.backends.discoverer
        hint = object_hint(self.get(keys.REQUEST))
        return lambda job: discoverer.discover(frame.colour, hint=hint)

    def update(self) -> Status:
        status = super().update()
        if status is Status.FAILURE:
            failures = list(self.get(keys.DISCOVERY_FAILURES, []) or [])
            failures.append(self.feedback_message)
            self.set(keys.DISCOVERY_FAILURES, failures)
        return status

    def finish(self, result) -> Status:
        cache = self.ctx.backends.discovery_cache
        if cache is not None:
            cache.put(result, also_as=object_hint(self.get(keys.REQUEST)))
        self.set(keys.DISCOVERY, result)
        self.set(keys.PARTS, list(result.parts))
        sim = " (simulated stand-in)" if result.simulated else ""
        return self.succeed(f"{result.backend}{sim}: {result.object!r} -> {result.parts}")


class FallbackParts(RoboSegBehaviour):
    """When discovery failed: the configured part list, else the object description's parts, else the last good
    answer for this object from the discovery cache. FAILURE when there is none of them."""

    READS = (keys.REQUEST, keys.DISCOVERY_FAILURES)
    WRITES = (keys.DISCOVERY, keys.PARTS)
    STAGE = "discovery"
    SUMMARY = "configured parts / object description / cached answer"

    def update(self) -> Status:
        from roboseg.perception.discovery import Discovery
        from roboseg.perception.discovery_parse import parse_answer

        cfg = self.ctx.cfg
        dcfg = cfg.perception.discovery
        hint = object_hint(self.get(keys.REQUEST))
        failures = self.get(keys.DISCOVERY_FAILURES, []) or []
        disc = self.ctx.backends.discoverer
        why = (f"{disc.name} discoverer failed {len(failures)} time(s); last: "
               f"{failures[-1] if failures else 'no attempt made'}")
        candidates: list[tuple[str, list[str]]] = []
        if dcfg.fallback_parts:
            candidates.append(("the configured fallback part list (perception.discovery.fallback_parts)",
                               list(dcfg.fallback_parts)))
        spec = self.ctx.backends.object_spec
        if cfg.run.object_parts_as_fallback and spec is not None:
            candidates.append((f"the part names of the object description {spec.name!r}",
                               list(dict.fromkeys(spec.part_names))))
        cache = self.ctx.backends.discovery_cache
        if cache is not None:
            entry = cache.get(hint)
            if entry:
                candidates.append((f"the last good answer for {hint!r} from {cache.path} "
                                   f"(by {entry.get('backend', '?')})", list(entry["parts"])))
        for source, parts in candidates:
            try:
                parsed = parse_answer(json.dumps({"object": hint, "parts": parts}), hint=hint,
                                      max_parts=dcfg.max_parts)
            except DiscoveryError as exc:
                log.warning("fallback %s unusable: %s", source, exc)
                continue
            result = Discovery.from_parsed(parsed, backend=disc.name, raw="", simulated=disc.simulated,
                                           fallback_used=True, reason=f"{why}; used {source}")
            self.set(keys.DISCOVERY, result)
            self.set(keys.PARTS, list(result.parts))
            log.warning("discovery FALLBACK: %s -> %s", source, result.parts)
            return self.succeed(f"fallback parts {result.parts} ({source})")
        return self.fail(f"{why}; no fallback: set perception.discovery.fallback_parts or give the object "
                         "description (--object / --object-file)")


class ResolveTask(JobBehaviour):
    """The task sentence -> the part names (of the discovered vocabulary, which labels the map) it needs."""

    READS = (keys.REQUEST, keys.PARTS)
    WRITES = (keys.RESOLUTION, keys.TARGETS)
    STAGE = "resolve"
    WORKER = "compute"
    SUMMARY = "task sentence -> target part(s)"

    def start(self):
        task = self.get(keys.REQUEST).task
        parts = list(self.get(keys.PARTS))
        resolver = self.ctx.backends.resolver
        return lambda job: resolver.resolve(task, parts)

    def finish(self, res) -> Status:
        self.set(keys.RESOLUTION, res)
        if not res.parts:
            return self.fail(f"the task resolves to none of the parts {self.get(keys.PARTS)}: {res.reason}")
        self.set(keys.TARGETS, list(res.parts))
        return self.succeed(f"{res.parts} ({res.resolver}/{res.method}: {res.reason})")
