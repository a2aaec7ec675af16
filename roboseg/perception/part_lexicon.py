"""Words for functional parts: tokenising, part roles (handle, blade, spout ...), synonyms and glosses.

A part's *role* is the functional noun its name is built on ("watering can spout" -> spout, "spout of the watering
can" -> spout, "big pot side handle" -> handle). Roles drive the offline resolver's verb rules; glosses describe each
role in words so that text embeddings can match descriptive tasks ("grab the sharp part") to part names.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

# role -> nouns naming it (first = canonical). Synonyms let "by the grip" or "the nozzle" name a part.
ROLE_NOUNS: dict[str, tuple[str, ...]] = {
    "handle": ("handle", "grip", "handgrip", "haft", "hilt", "helve", "ear"),
    "blade": ("blade", "edge"),
    "head": ("head", "striking end", "face"),
    "shaft": ("shaft", "tip", "bit", "rod", "shank"),
    "spout": ("spout", "nozzle", "rose", "snout"),
    "cap": ("cap", "lid", "cork", "stopper"),
    "body": ("body", "container", "vessel", "bowl", "tank", "barrel", "main body"),
}

# What each role is, in words, for the embedding fallback.
ROLE_GLOSS: dict[str, str] = {
    "handle": "the handle, the grip you hold it by",
    "blade": "the blade, the sharp cutting edge",
    "head": "the head, the heavy metal striking end",
    "shaft": "the shaft, the long thin metal rod with the tip",
    "spout": "the spout, the nozzle where the liquid pours out",
    "cap": "the cap, the lid that closes the top",
    "body": "the body, the main container part",
}

# Part nouns a task may ask for; asking for one the table lacks gives an explicit "no part matches".
KNOWN_PART_NOUNS = frozenset(
    {n for nouns in ROLE_NOUNS.values() for n in nouns if " " not in n}
    | {"rim", "base", "neck", "lever", "button", "trigger", "wheel", "knob", "strap", "leg", "bristle", "brush",
       "cord", "plug", "hinge", "lip", "spine", "point", "bottom", "side", "cover", "label", "scale", "jaw"})

# Single words that are also common verbs or generic words: they name a part only after a determiner or "by".
AMBIGUOUS_NOUNS = frozenset({"handle", "head", "cap", "grip", "top", "tip", "edge", "face", "body", "point", "ear",
                             "bit", "side", "bottom", "base", "rose", "scale", "label"})
DETERMINERS = frozenset({"the", "its", "a", "an", "his", "her", "their", "my", "your", "our", "this", "that", "by",
                         "at", "s", "one", "other", "either", "both", "red", "black", "metal", "wooden", "plastic",
                         "long", "short", "sharp", "side"})

_TOKEN = re.compile(r"[^\W\d_]+(?:'[^\W\d_]+)?", re.UNICODE)
_NO_SINGULAR = frozenset({"glass", "grass", "brass", "class", "gas", "bus", "its", "this", "is", "was", "has", "does",
                          "us", "yes", "his", "as", "cactus", "lens", "series", "scissors", "plus", "always", "towards",
                          "afterwards", "hers", "ours", "yours", "theirs", "less", "pass", "press", "across",
                          "dress", "kiss", "miss", "process", "status"})


def singular(word: str) -> str:
    """Crude English singular for matching ("handles" -> "handle", "knives" -> "knife", "glass" kept)."""
    w = word.lower()
    if len(w) <= 3 or w in _NO_SINGULAR or w.endswith(("ss", "us", "is")):
        return w
    if w.endswith("ives"):
        return w[:-3] + "fe"
    if w.endswith("ies"):
        return w[:-3] + "y"
    if w.endswith(("ches", "shes", "xes")):
        return w[:-2]
    if w.endswith("s"):
        return w[:-1]
    return w


def tokens(text: str) -> list[str]:
    """Lower-case word tokens, singularised, with possessive 's split off ("kettle's" -> "kettle", "s")."""
    out: list[str] = []
    for m in _TOKEN.finditer(text.replace("\u2019", "'").lower()):
        tok = m.group(0)
        if tok.endswith("'s"):
            out.extend([singular(tok[:-2]), "s"])
        elif "'" in tok:  # don't, can't, l'eau
            out.extend(tok.split("'"))
        else:
            out.append(singular(tok))
    return out


@dataclass(frozen=True)
class PartTerms:
    """How a part name can be mentioned.

    name: the table's name; role: functional role or "" if unknown; head: the words naming the part itself
    (the name's suffixes, or the words before "of"); tails: word sequences that mention it, longest first.
    """

    name: str
    role: str
    head: tuple[str, ...]
    tails: tuple[tuple[str, ...], ...]

    @property
    def gloss(self) -> str:
        return f"{self.name}: {ROLE_GLOSS[self.role]}" if self.role in ROLE_GLOSS else self.name


def role_of_words(words: list[str]) -> str:
    """The role named by a word sequence: the last word (or two-word phrase) that is a role noun; "" if none."""
    for i in range(len(words) - 1, -1, -1):
        pair = " ".join(words[i - 1:i + 1]) if i else ""
        for role, nouns in ROLE_NOUNS.items():
            if pair in nouns:
                return role
        for role, nouns in ROLE_NOUNS.items():
            if words[i] in nouns:
                return role
    return ""


def part_terms(name: str) -> PartTerms:
    """Analyse one part name (see :class:`PartTerms`)."""
    words = tokens(name)
    if "of" in words[1:]:  # "spout of the watering can" -> the part is "spout", the object "watering can"
        head = words[: words.index("of")]
        obj = [w for w in words[words.index("of") + 1:] if w not in ("the", "a", "an")]
        tails = {tuple(obj + head)} | {tuple(head[i:]) for i in range(len(head))}
    elif "s" in words[1:]:  # "watering can's spout"
        k = words.index("s")
        head = words[k + 1:]
        tails = {tuple(words[:k] + head)} | {tuple(head[i:]) for i in range(len(head))}
    else:
        head = words
        tails = {tuple(words[i:]) for i in range(len(words))}
    tails = {t for t in tails if t}
    role = role_of_words(head) or role_of_words(words)
    return PartTerms(name=name, role=role, head=tuple(head),
                     tails=tuple(sorted(tails, key=lambda t: (-len(t), t))))


def find_sequence(haystack: list[str], needle: tuple[str, ...]) -> list[int]:
    """Start indices where ``needle`` occurs as a contiguous word sequence in ``haystack``."""
    n = len(needle)
    return [i for i in range(len(haystack) - n + 1) if tuple(haystack[i:i + n]) == needle]
