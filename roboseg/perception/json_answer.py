"""Pull the first JSON object out of a model's free-text answer.

Chat models wrap JSON in code fences, put prose around it, or add a second object after the first. This finds the
first balanced ``{...}`` that parses (string-aware brace matching, so braces inside strings do not count), looking
inside code fences first. Shared by the discoverer and the LLM task resolver.
"""

from __future__ import annotations

import json
import re

_FENCE = re.compile(r"```[ \t]*([A-Za-z0-9_-]*)[ \t]*\n?(.*?)```", re.DOTALL)
# Reasoning models (Qwen3 "thinking") may prepend a <think>...</think> block that can itself contain braces.
_THINK = re.compile(r"<think>.*?</think>", re.DOTALL | re.IGNORECASE)


def strip_code_fences(text: str) -> tuple[str, bool]:
    """The contents of fenced blocks (joined, in order) if there are any, else the text; and whether fences were found."""
    blocks = [m.group(2) for m in _FENCE.finditer(text)]
    if blocks:
        return "\n".join(blocks), True
    return text, False


def _balanced_objects(text: str):
    """Yield every top-level balanced ``{...}`` substring, left to right, ignoring braces inside JSON strings."""
    depth = 0
    start = -1
    in_string = False
    escaped = False
    for i, ch in enumerate(text):
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
            continue
        if ch == '"' and depth > 0:
            in_string = True
        elif ch == "{":
            if depth == 0:
                start = i
            depth += 1
        elif ch == "}" and depth > 0:
            depth -= 1
            if depth == 0:
                yield text[start:i + 1]


def first_json_object(text: str) -> tuple[dict | None, list[str]]:
    """The first JSON object (dict) found in ``text`` and notes on what had to be stripped; None if there is none."""
    notes: list[str] = []
    body = _THINK.sub("", text)
    if body != text:
        notes.append("dropped a <think> block")
    candidates_from = [body]
    inner, fenced = strip_code_fences(body)
    if fenced:
        notes.append("stripped code fences")
        candidates_from = [inner, body]  # a fence may hold prose only; the object can sit outside it
    for source in candidates_from:
        stripped = source.strip()
        for k, chunk in enumerate(_balanced_objects(source)):
            try:
                obj = json.loads(chunk)
            except json.JSONDecodeError:
                continue
            if isinstance(obj, dict):
                if chunk.strip() != stripped:
                    notes.append("took the first JSON object out of surrounding text" if k == 0
                                 else f"skipped {k} unparsable brace group(s) before the JSON object")
                return obj, notes
    return None, notes
