"""Discovery with retries and fallbacks (SPEC module A, step 3).

``discover_with_fallback`` calls a discoverer up to N times; malformed answers and endpoint failures are retried.
If every attempt fails it falls back, in this order, to (1) the configured part list, (2) the last good answer for
the hinted object, kept in a small JSON cache file, and says so in the log and in the result
(``fallback_used``, ``reason``). With neither it raises DiscoveryError naming the last failure and what to do.
Every good answer refreshes the cache.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from roboseg.errors import DiscoveryError, EndpointAuthError, RoboSegError
from roboseg.perception.config import DiscoveryConfig
from roboseg.perception.discovery import Discovery, PartDiscoverer
from roboseg.perception.discovery_parse import parse_answer

log = logging.getLogger(__name__)


def _key(name: str) -> str:
    return " ".join(name.lower().replace("_", " ").split())


class DiscoveryCache:
    """Last good discovery answer per object name, in one JSON file (written atomically)."""

    def __init__(self, path: str | Path):
        self.path = Path(os.path.expanduser(str(path)))

    def _read(self) -> dict:
        try:
            data = json.loads(self.path.read_text())
        except FileNotFoundError:
            return {}
        except (OSError, json.JSONDecodeError) as exc:
            log.warning("ignoring unreadable discovery cache %s: %s", self.path, exc)
            return {}
        return data if isinstance(data, dict) else {}

    def get(self, object_name: str) -> dict | None:
        entry = self._read().get(_key(object_name))
        return entry if isinstance(entry, dict) and entry.get("parts") else None

    def put(self, result: Discovery, *, also_as: str | None = None) -> None:
        data = self._read()
        entry = {"object": result.object, "parts": list(result.parts), "backend": result.backend,
                 "time_unix_s": time.time()}
        for name in {result.object, also_as} - {None, ""}:
            data[_key(name)] = entry
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=".discovery_cache.", suffix=".json")
            with os.fdopen(fd, "w") as f:
                json.dump(data, f, indent=1)
            os.replace(tmp, self.path)
        except OSError as exc:  # a read-only cache must not fail a run
            log.warning("could not write discovery cache %s: %s", self.path, exc)


def discover_with_fallback(discoverer: PartDiscoverer, image_rgb: np.ndarray, *, hint: str | None = None,
                           attempts: int = 2, fallback_parts: list[str] | None = None,
                           fallback_object: str = "object", cache_file: str | Path | None = None,
                           max_parts: int = 3) -> Discovery:
    """A validated Discovery: the backend's own if one of ``attempts`` tries works, else a fallback.

    A wrong API key (EndpointAuthError) is not retried: it cannot fix itself. Bad input (ValueError: not an RGB
    image) propagates at once.
    """
    cache = DiscoveryCache(cache_file) if cache_file else None
    failures: list[str] = []
    for attempt in range(1, attempts + 1):
        try:
            result = discoverer.discover(image_rgb, hint=hint)
        except EndpointAuthError as exc:
            failures.append(str(exc))
            log.error("discovery attempt %d/%d failed, not retrying: %s", attempt, attempts, exc)
            break
        except RoboSegError as exc:
            failures.append(str(exc))
            log.warning("discovery attempt %d/%d failed: %s", attempt, attempts, exc)
            continue
        if cache is not None:
            cache.put(result, also_as=hint)
        return result

    last = failures[-1] if failures else "no attempt made"
    why = f"{discoverer.name} discoverer failed {len(failures)} time(s); last: {last}"
    if fallback_parts:
        obj = hint or fallback_object
        parsed = parse_answer(json.dumps({"object": obj, "parts": list(fallback_parts)}), hint=obj,
                              max_parts=max_parts)
        result = Discovery.from_parsed(parsed, backend=discoverer.name, raw="", simulated=discoverer.simulated,
                                       fallback_used=True, reason=f"{why}; used the configured fallback part list")
        log.warning("discovery FALLBACK to the configured part list %s: %s", result.parts, why)
        return result
    if cache is not None and hint:
        entry = cache.get(hint)
        if entry:
            parsed = parse_answer(json.dumps({"object": entry["object"], "parts": entry["parts"]}), hint=hint,
                                  max_parts=max_parts)
            result = Discovery.from_parsed(
                parsed, backend=discoverer.name, raw="", simulated=discoverer.simulated, fallback_used=True,
                reason=f"{why}; used the last good answer for {hint!r} from {cache.path} "
                       f"(by {entry.get('backend', '?')})")
            log.warning("discovery FALLBACK to the cached answer for %r %s: %s", hint, result.parts, why)
            return result
    raise DiscoveryError(f"{why}; no fallback: set perception.discovery.fallback_parts, or pass the object name "
                         "as a hint so a cached answer can be used")


def discover_parts(cfg: DiscoveryConfig, image_rgb: np.ndarray | None, *, hint: str | None = None, seed: int = 0,
                   object_spec=None, backend: str | None = None) -> Discovery:
    """Discovery as a run does it: the configured backend, its retries, fallbacks and cache, all from ``cfg``.

    object_spec: the ObjectSpec (or library name) in view, needed by the ``sim`` backend; also the default hint.
    """
    from roboseg.perception.discovery import make_discoverer

    if hint is None and object_spec is not None:
        hint = object_spec if isinstance(object_spec, str) else object_spec.name.replace("_", " ")
    discoverer = make_discoverer(cfg, backend=backend, seed=seed, object_spec=object_spec)
    return discover_with_fallback(discoverer, image_rgb, hint=hint, attempts=cfg.attempts,
                                  fallback_parts=cfg.fallback_parts, fallback_object=cfg.fallback_object,
                                  cache_file=cfg.cache_file, max_parts=cfg.max_parts)
