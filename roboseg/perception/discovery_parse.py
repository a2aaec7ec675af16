"""Parse, validate and repair a part-discovery answer (SPEC module A, step 3), shared by every discoverer.

Repairs, each recorded as a note: strip code fences and surrounding prose (first JSON object), accept a bare string
for ``parts``, drop empty / non-string / duplicate parts (case-insensitive), make each part name self-contained by
prefixing the object name where a part does not name it ("handle" -> "mug handle"), cap the list.
The rationale (``_cot``) is returned for the log only. Hopeless answers raise :class:`DiscoveryParseError`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from roboseg.errors import DiscoveryParseError
from roboseg.perception.json_answer import first_json_object

DEFAULT_MAX_PARTS = 3
RATIONALE_KEYS = ("_cot", "cot", "rationale", "reasoning")
_ARTICLE = re.compile(r"^(the|a|an)\s+", re.IGNORECASE)
_EDGE_PUNCT = " \t\r\n.,;:!?\"'`*-_()[]"


@dataclass
class ParsedAnswer:
    """A validated answer: object name, 1..max_parts self-contained unique part names, rationale, repair notes."""

    object: str
    parts: list[str]
    rationale: str = ""
    repaired: list[str] = field(default_factory=list)


def clean_name(text: str) -> str:
    """Collapse whitespace, strip edge punctuation and a leading article; keeps the case as written."""
    name = " ".join(str(text).split()).strip(_EDGE_PUNCT)
    return _ARTICLE.sub("", name).strip()


def _words(text: str) -> list[str]:
    return re.findall(r"[a-z0-9]+", text.lower())


def make_self_contained(part: str, object_name: str) -> str:
    """``part`` unchanged if it already names the object, else prefixed with the object name.

    A part names the object if it contains the object name or its head noun (the last word): with object
    "kitchen knife", "knife blade" and "blade of the kitchen knife" stand on their own, "blade" becomes
    "kitchen knife blade". This keeps the library's own names ("knife handle", "pot handle") unchanged.
    """
    obj_words, part_words = _words(object_name), _words(part)
    if not obj_words:
        return part
    if obj_words[-1] in part_words:
        return part
    return f"{object_name} {part}"


_FILLER = frozenset({"of", "the", "a", "an", "s", "its"})


def part_key(part: str, object_name: str) -> str:
    """What makes two names the same part: their words minus the object's words and fillers, case-folded.

    "knife blade", "kitchen knife blade" and "blade of the kitchen knife" all give "blade".
    """
    obj = set(_words(object_name))
    rest = [w for w in _words(part) if w not in obj and w not in _FILLER]
    return " ".join(rest or _words(part))


def validate_answer(obj: dict, *, hint: str | None = None, max_parts: int = DEFAULT_MAX_PARTS,
                    raw: str = "") -> ParsedAnswer:
    """Validate and repair an already decoded answer dict (see the module docstring)."""
    notes: list[str] = []
    object_name = obj.get("object")
    if not isinstance(object_name, str) or not clean_name(object_name):
        if hint and clean_name(hint):
            object_name = hint
            notes.append(f"answer named no object; used the hint {hint!r}")
        else:
            raise DiscoveryParseError("no 'object' name in the answer", raw)
    object_name = clean_name(object_name)

    if "parts" not in obj:
        raise DiscoveryParseError("no 'parts' list in the answer", raw)
    parts_in = obj["parts"]
    if isinstance(parts_in, str):
        parts_in = [p for p in re.split(r"[,;\n]", parts_in)]
        notes.append("'parts' was a string; split it on commas")
    if not isinstance(parts_in, list):
        raise DiscoveryParseError(f"'parts' must be a list of names, got {type(parts_in).__name__}", raw)

    parts: list[str] = []
    seen: set[str] = set()
    for item in parts_in:
        if isinstance(item, dict):  # {"name": "..."} items from chattier models
            item = item.get("name") or item.get("part")
        if not isinstance(item, str):
            notes.append(f"dropped non-text part {item!r}")
            continue
        name = clean_name(item)
        if not name:
            notes.append("dropped an empty part name")
            continue
        full = make_self_contained(name, object_name)
        if full != name:
            notes.append(f"renamed {name!r} -> {full!r} (self-contained)")
        key = part_key(full, object_name)
        if key in seen:
            notes.append(f"dropped duplicate part {full!r}")
            continue
        seen.add(key)
        parts.append(full)
    if not parts:
        raise DiscoveryParseError("the answer lists no usable part", raw)
    if len(parts) > max_parts:
        notes.append(f"kept the first {max_parts} of {len(parts)} parts; dropped {parts[max_parts:]}")
        parts = parts[:max_parts]

    rationale = ""
    for key in RATIONALE_KEYS:
        if isinstance(obj.get(key), str):
            rationale = obj[key].strip()
            break
    extra = sorted(set(obj) - {"object", "parts", *RATIONALE_KEYS})
    if extra:
        notes.append(f"ignored extra keys {extra}")
    return ParsedAnswer(object=object_name, parts=parts, rationale=rationale, repaired=notes)


def parse_answer(text: str, *, hint: str | None = None, max_parts: int = DEFAULT_MAX_PARTS) -> ParsedAnswer:
    """Parse a model's raw answer text into a validated :class:`ParsedAnswer`; raises DiscoveryParseError."""
    if not isinstance(text, str) or not text.strip():
        raise DiscoveryParseError("empty answer", "" if not isinstance(text, str) else text)
    obj, notes = first_json_object(text)
    if obj is None:
        raise DiscoveryParseError("no JSON object in the answer", text)
    parsed = validate_answer(obj, hint=hint, max_parts=max_parts, raw=text)
    parsed.repaired = notes + parsed.repaired
    return parsed
