"""Task resolution (SPEC module C, step 3): a task sentence and the instance table's part names -> the part(s) to grasp.

Backends, chosen by ``perception.resolver.backend``: ``offline`` (the default: explicit mentions, verb/affordance
rules, text embeddings; :mod:`roboseg.perception.resolver_offline`) and ``llm`` (the discovery endpoint, text only;
:mod:`roboseg.perception.resolver_llm`). When nothing fits, a resolver returns a Resolution with no parts and a
reason saying why, never a silent guess.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

from roboseg.errors import ResolutionError, UnknownBackendError
from roboseg.perception.config import PerceptionConfig, ResolverConfig


@dataclass
class Resolution:
    """parts: part names from the table (unique, table spelling); empty = no part matches.

    reason: why, in words; resolver: backend name; method: which step decided ("explicit", "rule", "embedding",
    "llm", "none", "language"); scores: per-part similarity where embeddings were used.
    """

    parts: list[str]
    reason: str
    resolver: str
    method: str = ""
    scores: dict[str, float] = field(default_factory=dict)

    @property
    def matched(self) -> bool:
        return bool(self.parts)

    def to_dict(self) -> dict:
        """The JSON the ``resolve`` command prints."""
        return {"parts": list(self.parts), "reason": self.reason, "resolver": self.resolver}


def check_inputs(task: str, part_names: list[str]) -> tuple[str, list[str]]:
    """Validated task text and the unique part names (table order); ResolutionError for empty input."""
    if not isinstance(task, str) or not task.strip():
        raise ResolutionError("empty task sentence: say what to do, e.g. \"pour with the watering can\"")
    names = [n for n in dict.fromkeys(" ".join(str(p).split()) for p in part_names or []) if n]
    if not names:
        raise ResolutionError("empty part list: the instance table has no part to choose from (did the scan label "
                              "anything? pass part names with --parts \"part a,part b\")")
    return " ".join(task.split()), names


class TaskResolver(ABC):
    """Maps a task sentence to part names of an instance table."""

    name: str = "resolver"

    @abstractmethod
    def resolve(self, task: str, part_names: list[str]) -> Resolution:
        """The part(s) of ``part_names`` the task needs grasped; raises ResolutionError for empty input."""


def make_resolver(cfg: ResolverConfig | PerceptionConfig, *, backend: str | None = None) -> TaskResolver:
    """The resolver named by ``backend`` (default ``cfg.backend``). Pass the whole PerceptionConfig for ``llm`` so
    it can reuse the discovery endpoint."""
    perception = cfg if isinstance(cfg, PerceptionConfig) else None
    rcfg = perception.resolver if perception else cfg
    name = backend or rcfg.backend
    if name == "offline":
        from roboseg.perception.resolver_offline import OfflineResolver
        return OfflineResolver(rcfg)
    if name == "llm":
        from roboseg.perception.resolver_llm import LLMResolver
        endpoint = rcfg.llm
        if rcfg.llm_use_discovery_endpoint and perception is not None:
            endpoint = perception.discovery.openai
        return LLMResolver(endpoint)
    raise UnknownBackendError(name, ["offline", "llm"])
