"""The ``llm`` task resolver: the discovery endpoint (text only) picks parts; the answer is checked against the table.

The model must answer ``{"parts": [...], "reason": "..."}`` using names from the table. Names are matched
case- and whitespace-insensitively; unknown names are dropped (and noted). An answer with no JSON, or whose parts
are all unknown, is asked again once with a correction; after that ResolutionError. An empty list is the model's
explicit "no part matches".
"""

from __future__ import annotations

import json
import logging

from roboseg.errors import ResolutionError
from roboseg.perception.chat_client import ChatClient
from roboseg.perception.config import EndpointConfig
from roboseg.perception.json_answer import first_json_object
from roboseg.perception.resolver import Resolution, TaskResolver, check_inputs

log = logging.getLogger(__name__)

ANSWER_ATTEMPTS = 2  # the first answer plus one corrected retry

SYSTEM_PROMPT = (
    "You choose where a robot's parallel-jaw gripper should grasp an object for a task. You are given the task and "
    "the object's parts. Think about how a person would do it: a tool is used by its handle; to hand a sharp or "
    "heavy tool to a person, grasp the working end so the person receives the handle; pouring is done by the handle. "
    "Answer with one JSON object and nothing else."
)


def build_messages(task: str, names: list[str]) -> list[dict]:
    listing = "\n".join(f"- {n}" for n in names)
    user = (f"Task: {task}\nParts (choose only from these, spelled exactly as listed):\n{listing}\n"
            'Answer exactly as {"parts": ["<part name>", ...], "reason": "<one sentence>"}. '
            "Use an empty list if no part fits the task.")
    return [{"role": "system", "content": SYSTEM_PROMPT}, {"role": "user", "content": user}]


def _norm(name: str) -> str:
    return " ".join(name.lower().split())


class LLMResolver(TaskResolver):
    """Resolver backed by an OpenAI-compatible chat endpoint (same server as the VLM discoverer)."""

    name = "llm"

    def __init__(self, cfg: EndpointConfig | None = None, *, client: ChatClient | None = None):
        self.cfg = cfg or EndpointConfig()
        self.client = client or ChatClient(self.cfg)

    def resolve(self, task: str, part_names: list[str]) -> Resolution:
        task, names = check_inputs(task, part_names)
        table = {_norm(n): n for n in names}
        messages = build_messages(task, names)
        problem = ""
        for attempt in range(1, ANSWER_ATTEMPTS + 1):
            raw = self.client.chat(messages)
            obj, _ = first_json_object(raw)
            if obj is None or not isinstance(obj.get("parts", None), list):
                problem = f"answer has no JSON object with a 'parts' list: {raw[:200]!r}"
            else:
                said = [p for p in obj["parts"] if isinstance(p, str) and p.strip()]
                known = list(dict.fromkeys(table[_norm(p)] for p in said if _norm(p) in table))
                unknown = [p for p in said if _norm(p) not in table]
                reason = str(obj.get("reason", "")).strip() or "no reason given"
                if unknown:
                    log.warning("llm resolver: dropped part names not in the table: %s", unknown)
                if known or not said:
                    if not known:
                        reason = f"no part matches (llm): {reason}"
                    elif unknown:
                        reason += f" (ignored unknown names {unknown})"
                    log.info("resolved (llm): %s -- %s", known or "no part", reason)
                    return Resolution(parts=known, reason=reason, resolver=self.name, method="llm")
                problem = f"every part it named is unknown: {unknown}; valid: {names}"
            log.warning("llm resolver attempt %d/%d unusable: %s", attempt, ANSWER_ATTEMPTS, problem)
            messages = messages + [
                {"role": "assistant", "content": raw},
                {"role": "user", "content": "That answer is not usable (" + problem + "). Answer again with only "
                 'the JSON object {"parts": [...], "reason": "..."} using names from the list: '
                 + json.dumps(names)},
            ]
        raise ResolutionError(f"the llm resolver at {self.client.url} gave no usable answer after "
                              f"{ANSWER_ATTEMPTS} attempts: {problem}")
