"""The ``offline`` task resolver: explicit mentions, then verb/affordance rules, then text embeddings.

Order of decision (the first step that decides wins; every step says why in ``reason``):

1. **Explicit mention.** A part named in the task ("by the spout", "the kettle's handle", "the nozzle" via a
   synonym) is the answer. A mention matches the part name or a tail of it ("spout" -> "watering can spout"); the
   longest matching span wins when several parts share a tail. Words that are also verbs ("handle", "cap", "head")
   count only after a determiner or "by". Mentions after a negation ("not the blade", "without touching the
   spout", "instead of the body") exclude that part instead. Mentions after "with", "from", "using", "through",
   "out of" name the tool's working part ("pour from the spout", "cut with the blade"), not where to hold it, and
   are left to the rules.
2. **Asked-for part missing.** "by the lid" when no part is a lid/cap -> an explicit "no part matches".
3. **Language.** The rules and the embedding model (all-MiniLM-L6-v2) are English-only; a task that does not look
   English (few known English words, or a non-Latin script) gets a "no part matches: only English is supported"
   answer instead of a guess. Explicit mentions of the English part names still work in any language.
4. **Verb/affordance rules**, in priority order: hand over / give / pass / bring to a person -> the working end
   (blade, head, shaft, body), so the person receives the handle; open / unscrew / uncork -> the cap; pour /
   water / fill -> the handle, else the body; use / cut / hammer / screw / stir / drink -> the handle; lift / pick
   up / carry / move / hold -> the handle, else the body.
5. **Text embeddings.** Cosine similarity between the task and each part's glossed name ("knife blade: the blade,
   the sharp cutting edge"); the best part (and any within a small margin) if above the threshold.
6. Otherwise **no part matches**, with the best similarity in the reason.
"""

from __future__ import annotations

import logging
import re
import unicodedata
from dataclasses import dataclass

from roboseg.perception.config import ResolverConfig
from roboseg.perception.part_lexicon import (
    AMBIGUOUS_NOUNS,
    DETERMINERS,
    KNOWN_PART_NOUNS,
    ROLE_NOUNS,
    PartTerms,
    find_sequence,
    part_terms,
    tokens,
)
from roboseg.perception.resolver import Resolution, TaskResolver, check_inputs

log = logging.getLogger(__name__)

NEGATORS = frozenset({"not", "never", "without", "avoid", "avoiding", "except", "t", "no", "instead", "rather",
                      "nor", "dont", "excluding"})
NEGATION_WINDOW = 4  # tokens before a mention searched for a negator
FUNCTIONAL_CUES = frozenset({"with", "from", "through", "using", "via", "out"})
# "put it in the container", "on top of the box": a place, not a part to grasp.
LOCATION_CUES = frozenset({"in", "into", "inside", "onto", "on", "under", "beside", "next", "near", "to", "toward",
                           "towards", "behind", "above", "below", "over"})
GRASP_PREPOSITIONS = frozenset({"by", "at"})
RECIPIENTS = frozenset({"person", "human", "someone", "somebody", "user", "operator", "me", "him", "her", "them",
                        "us", "colleague", "coworker", "customer", "guest", "child", "friend", "partner", "worker",
                        "chef", "people", "man", "woman", "visitor", "assistant", "patient"})
# A task that describes a part instead of naming it ("the sharp part", "the heavy end") is matched by embeddings
# before the verb rules, if one part clearly wins.
DESCRIPTOR_WORDS = frozenset({"part", "end", "piece", "section", "portion", "area", "region", "side", "where",
                              "bit", "thing"})
DESCRIPTIVE_MIN_SIMILARITY = 0.55  # cosine the winning part needs
DESCRIPTIVE_MIN_LEAD = 0.10  # cosine lead over the runner-up
NOT_A_VERB_AFTER = frozenset(DETERMINERS | {"with", "of", "in", "for", "some", "into", "to", "any"})


@dataclass(frozen=True)
class Rule:
    """A verb/affordance rule: trigger verbs, preferred roles (first present wins), and the reason's wording."""

    name: str
    verbs: frozenset[str]
    roles: tuple[str, ...]
    why: str


HANDOVER_VERBS = frozenset({"give", "pass", "hand", "handover", "offer", "deliver", "present", "lend"})
TRANSFER_VERBS = frozenset({"bring", "take", "carry", "fetch", "get", "move", "pass", "give", "hand", "deliver"})
HANDOVER_ROLES = ("blade", "head", "shaft", "body", "spout", "cap", "", "handle")

RULES: tuple[Rule, ...] = (
    Rule("open", frozenset({"open", "uncap", "unscrew", "uncork", "untwist", "unseal", "close", "recap", "seal"}),
         ("cap",), "opening or closing means turning the cap"),
    Rule("pour", frozenset({"pour", "water", "sprinkle", "irrigate", "decant", "fill", "refill", "serve", "empty",
                            "drain", "tip"}),
         ("handle", "body"), "pouring is done holding the handle (the body if there is none)"),
    Rule("use", frozenset({"use", "cut", "slice", "chop", "dice", "carve", "mince", "hammer", "nail", "pound", "hit",
                           "strike", "knock", "smash", "screw", "tighten", "loosen", "drive", "stir", "spread",
                           "peel", "whisk", "drink", "sip", "operate", "wield", "swing", "saw", "scrape", "mix",
                           "fix", "repair", "assemble", "boil", "heat", "cook"}),
         ("handle",), "a tool is used by its handle"),
    Rule("lift", frozenset({"lift", "pick", "raise", "carry", "move", "grab", "grasp", "hold", "take", "transport",
                            "bring", "place", "put", "relocate", "fetch", "get", "collect", "remove", "clear",
                            "tidy", "stack", "shake", "tilt", "turn", "rotate", "flip", "hang", "store", "push",
                            "pull", "slide", "shift", "drop", "set", "lower", "reposition", "grip", "clean",
                            "wash", "dry", "inspect", "weigh", "throw", "toss", "transfer", "return", "handle"}),
         ("handle", "body"), "lifting and carrying is safest by the handle (the body if there is none)"),
)

# Words a typical English task uses beyond the rule verbs and part names (for the language check).
ENGLISH_WORDS = frozenset("""
a an the this that these those it its it's to of in on at by for from with without into onto over under up down
off out and or but not no nor so then than please carefully gently slowly quickly now robot arm gripper you your
me my i we us our they them their he him his she her one some any all both each other another can could would
should will must may might do does did don is are be been being was were have has had let lets just only also
again away back here there where when while what which who how why table shelf box tray sink counter stove
kitchen drawer bin cup glass bread nail wood wall plant flower garden water tea coffee milk juice person human
someone somebody user operator colleague side top bottom left right front middle end part piece bit thing object
item tool sharp heavy hot cold full empty long short big small little red blue green black white new old safe
safely firmly tightly loose hand hands finger fingers using use make sure very well like as if about around
through across toward towards near next beside onto upright straight same first second last whole half
""".split())

_NON_LATIN = re.compile(r"[^\W\d_]", re.UNICODE)


def _clauses(task: str) -> list[str]:
    """Task tokens with '|' at clause breaks (punctuation), so negation does not cross a comma."""
    out: list[str] = []
    for clause in re.split(r"[,;.!?:()]+", task):
        toks = [t for t in tokens(clause) if t != "s"]  # possessive 's joins "kettle's spout" -> "kettle spout"
        if toks:
            if out:
                out.append("|")
            out.extend(toks)
    return out


def _window_before(toks: list[str], i: int, n: int) -> list[str]:
    """Up to ``n`` tokens before index ``i``, stopping at a clause break."""
    out = []
    for j in range(i - 1, max(-1, i - 1 - n), -1):
        if toks[j] == "|":
            break
        out.append(toks[j])
    return out


def _descriptive_phrase(toks: list[str]) -> str | None:
    """The noun phrase around a descriptor word ("grasp the heavy metal end of the hammer" -> "the heavy metal end
    of the hammer"), from its determiner to the clause end; None if the task has no descriptor word."""
    for d, w in enumerate(toks):
        if w not in DESCRIPTOR_WORDS:
            continue
        start = d
        for j in range(d - 1, max(-1, d - 6), -1):
            if toks[j] == "|":
                break
            if toks[j] in ("the", "its", "a", "an", "his", "her", "their", "this", "that", "where"):
                start = j
                break
        end = toks.index("|", d) if "|" in toks[d:] else len(toks)
        return " ".join(toks[start:end])
    return None


def _is_verb_at(toks: list[str], i: int) -> bool:
    """A rule verb counts unless a determiner or preposition makes it a noun ("the hammer", "with water")."""
    return i == 0 or toks[i - 1] == "|" or toks[i - 1] not in NOT_A_VERB_AFTER


PLACE_WORDS = frozenset({"table", "shelf", "counter", "countertop", "box", "tray", "sink", "drawer", "desk", "bench",
                         "floor", "wall", "stove", "board", "plate", "workbench", "cabinet", "cupboard", "bin", "room",
                         "hand", "gripper", "robot", "fridge", "oven", "window", "door", "pan"})


def _of_this_part(toks: list[str], after: int, t: PartTerms, all_words: set[str]) -> bool:
    """False for "the edge of the table" or "the spout of the kettle" (another part's object), so that a mention
    followed by "of X" names this part only when X is this part's object or something unknown ("of the cup")."""
    if after >= len(toks) or toks[after] != "of":
        return True
    rest = [w for w in toks[after + 1: after + 4] if w not in ("the", "a", "an", "its", "this", "that", "your", "my")]
    if not rest or rest[0] == "|":
        return True
    own = {w for tail in t.tails for w in tail}
    return rest[0] in own or not (rest[0] in all_words or rest[0] in PLACE_WORDS)


def looks_english(task: str, part_names: list[str]) -> bool:
    """Heuristic: enough of the words are common English words, rule verbs or part-name words; Latin script."""
    letters = [c for c in task if _NON_LATIN.match(c)]
    if letters:
        non_latin = sum(1 for c in letters if "LATIN" not in unicodedata.name(c, ""))
        if non_latin > len(letters) // 4:
            return False
    toks = [t for t in tokens(task) if t != "s"]
    if len(toks) < 2:
        return True
    known = set(ENGLISH_WORDS) | KNOWN_PART_NOUNS | HANDOVER_VERBS | TRANSFER_VERBS | RECIPIENTS
    for rule in RULES:
        known |= rule.verbs
    for nouns in ROLE_NOUNS.values():
        known |= set(nouns)
    for name in part_names:
        known |= set(tokens(name))
    share = sum(t in known for t in toks) / len(toks)
    return share >= 0.34


@dataclass
class _Mention:
    part: str
    start: int
    length: int
    negative: bool
    functional: bool
    grasp_cue: bool
    via_synonym: bool


class OfflineResolver(TaskResolver):
    """Rule- and embedding-based resolver; needs no endpoint. Embeddings load lazily, once per process."""

    name = "offline"

    def __init__(self, cfg: ResolverConfig | None = None, *, embedder=None):
        self.cfg = cfg or ResolverConfig()
        self._embedder = embedder

    # ------------------------------------------------------------------ helpers
    @property
    def embedder(self):
        if self._embedder is None:
            from roboseg.perception.embeddings import get_embedder
            self._embedder = get_embedder(self.cfg.embedding_model)
        return self._embedder

    def _out(self, parts, reason, method, scores=None) -> Resolution:
        res = Resolution(parts=list(parts), reason=reason, resolver=self.name, method=method,
                         scores=dict(scores or {}))
        log.info("resolved (%s): %s -- %s", method, res.parts or "no part", reason)
        return res

    def _similarities(self, task: str, candidates: list[PartTerms]) -> dict[str, float]:
        """Cosine similarity of the task to each part's glossed name."""
        vecs = self.embedder.encode([task] + [t.gloss for t in candidates])
        return {t.name: round(float(s), 3) for t, s in zip(candidates, vecs[1:] @ vecs[0])}

    @staticmethod
    def _mentions(toks: list[str], terms: list[PartTerms]) -> list[_Mention]:
        found: list[_Mention] = []
        all_words = {w for t in terms for tail in t.tails for w in tail}
        for t in terms:
            seqs = [(tail, False) for tail in t.tails]
            if t.role:
                prefixes = {tail[:-1] for tail in t.tails if tail and tail[-1] in ROLE_NOUNS[t.role]}
                for syn in ROLE_NOUNS[t.role]:
                    syn_words = tuple(syn.split())
                    for pre in prefixes | {()}:
                        seq = pre + syn_words
                        if seq not in t.tails:
                            seqs.append((seq, True))
            for seq, via_syn in seqs:
                for i in find_sequence(toks, seq):
                    before = _window_before(toks, i, NEGATION_WINDOW)
                    if len(seq) == 1 and seq[0] in AMBIGUOUS_NOUNS and (not before or before[0] not in DETERMINERS):
                        continue
                    lead = [w for w in before[:2] if w not in DETERMINERS][:1]
                    if lead and lead[0] in LOCATION_CUES:
                        continue
                    if not _of_this_part(toks, i + len(seq), t, all_words):
                        continue
                    found.append(_Mention(
                        part=t.name, start=i, length=len(seq),
                        negative=any(w in NEGATORS for w in before),
                        functional=bool(set(before[:3]) & FUNCTIONAL_CUES) and not (set(before[:3])
                                                                                    & GRASP_PREPOSITIONS),
                        grasp_cue=bool(set(before[:3]) & GRASP_PREPOSITIONS),
                        via_synonym=via_syn))
        # The longest span claims its words: "kettle handle" beats "handle" -> "mug handle" at the same place.
        found.sort(key=lambda m: (-m.length, m.via_synonym, m.start))
        kept: list[_Mention] = []
        for m in found:
            span = set(range(m.start, m.start + m.length))
            clash = [k for k in kept if span & set(range(k.start, k.start + k.length))]
            if all(k.length == m.length and k.start == m.start and not k.via_synonym and not m.via_synonym
                   for k in clash):
                kept.append(m)
        return kept

    @staticmethod
    def _missing_asked_part(toks: list[str], terms: list[PartTerms]) -> str | None:
        """A part noun the task asks to grasp ("by the lid") that no part of the table is or is a synonym of."""
        have = {w for t in terms for tail in t.tails for w in tail}
        for t in terms:
            if t.role:
                have |= {w for n in ROLE_NOUNS[t.role] for w in n.split()}
        for i, w in enumerate(toks):
            if w not in KNOWN_PART_NOUNS or w in have:
                continue
            before = _window_before(toks, i, 3)
            if before and (before[0] in GRASP_PREPOSITIONS or (before[0] in DETERMINERS and len(before) > 1
                                                             and before[1] in GRASP_PREPOSITIONS)):
                return w
        return None

    @staticmethod
    def _pick_roles(candidates: list[PartTerms], roles: tuple[str, ...]) -> tuple[list[str], str]:
        for role in roles:
            names = [t.name for t in candidates if t.role == role]
            if names:
                return names, role
        return [], ""

    def _is_handover(self, toks: list[str]) -> bool:
        verbs = {w for i, w in enumerate(toks) if _is_verb_at(toks, i)}
        if verbs & HANDOVER_VERBS:
            return True
        for i, w in enumerate(toks):
            if w == "to" and i + 1 < len(toks):
                nxt = toks[i + 1: i + 3]
                recipient = nxt[0] if nxt[0] not in DETERMINERS else (nxt[1] if len(nxt) > 1 else "")
                if recipient in RECIPIENTS and set(toks[:i]) & TRANSFER_VERBS:
                    return True
        return False

    # ------------------------------------------------------------------ main
    def resolve(self, task: str, part_names: list[str]) -> Resolution:
        task, names = check_inputs(task, part_names)
        toks = _clauses(task)
        terms = [part_terms(n) for n in names]

        # 1. explicit mentions
        mentions = self._mentions(toks, terms)
        positive = [m for m in mentions if not m.negative and not m.functional]
        if any(m.grasp_cue for m in positive):
            positive = [m for m in positive if m.grasp_cue]
        excluded = sorted({m.part for m in mentions if m.negative} - {m.part for m in positive})
        if positive:
            parts = list(dict.fromkeys(m.part for m in sorted(positive, key=lambda m: m.start)))
            said = ", ".join(f"'{' '.join(toks[m.start:m.start + m.length])}'" for m in positive)
            syn = " (synonym)" if all(m.via_synonym for m in positive) else ""
            why = f"explicit mention of {said}{syn} in the task"
            if excluded:
                why += f"; excluded {excluded}"
            return self._out(parts, why, "explicit")

        # 2. a part asked for that the table lacks
        missing = self._missing_asked_part(toks, terms)
        if missing:
            return self._out([], f"no part matches: the task asks for the {missing!r}, which is not among the "
                                 f"parts {names}", "none")

        # 3. language
        if not looks_english(task, names):
            return self._out([], f"no part matches: the task {task!r} does not look like English; the offline "
                                 "resolver understands English only (rephrase it in English, or use the llm "
                                 "resolver)", "language")

        candidates = [t for t in terms if t.name not in excluded]
        excl_note = f" (task excludes {excluded})" if excluded else ""
        notes: list[str] = []
        if not candidates:
            return self._out([], f"no part matches: the task excludes every part {excluded}", "none")

        # 4a. a described part ("the sharp part of the knife") that embeddings single out
        phrase = _descriptive_phrase(toks) if self.cfg.use_embeddings else None
        if phrase:
            sims = self._similarities(phrase, candidates)
            order = sorted(sims.values(), reverse=True)
            lead = order[0] - (order[1] if len(order) > 1 else -1.0)
            if order[0] >= DESCRIPTIVE_MIN_SIMILARITY and lead >= DESCRIPTIVE_MIN_LEAD:
                best = max(sims, key=sims.get)
                return self._out([best], f"the task describes the {best}: {phrase!r} (text similarity "
                                         f"{order[0]:.2f}, {lead:.2f} ahead of the next part){excl_note}",
                                 "embedding", sims)

        # 4b. verb / affordance rules
        if self._is_handover(toks):
            parts, role = self._pick_roles(candidates, HANDOVER_ROLES)
            handle = [t.name for t in terms if t.role == "handle"]
            why = (f"handover: grasp the {parts[0]} so the person receives the {handle[0]}"
                   if role != "handle" and handle else f"handover: grasp the {parts[0]}")
            return self._out(parts, why + excl_note, "rule")
        verbs = [(i, w) for i, w in enumerate(toks) if _is_verb_at(toks, i)]
        for rule in RULES:
            hits = [w for _, w in verbs if w in rule.verbs]
            if not hits:
                continue
            parts, role = self._pick_roles(candidates, rule.roles)
            if parts:
                return self._out(parts, f"'{hits[0]}': {rule.why}{excl_note}", "rule")
            notes.append(f"'{hits[0]}' wants a {' or '.join(rule.roles)}, none among the parts")

        # 5. text embeddings
        scores: dict[str, float] = {}
        if self.cfg.use_embeddings:
            scores = self._similarities(task, candidates)
            best_name = max(scores, key=scores.get)
            best = scores[best_name]
            if best >= self.cfg.similarity_threshold:
                parts = [n for n, s in scores.items() if s >= best - self.cfg.similarity_margin]
                return self._out(parts, f"closest part by text similarity: {best_name} ({best:.2f} >= "
                                        f"{self.cfg.similarity_threshold:.2f}){excl_note}", "embedding", scores)
            notes.append(f"best text similarity {best:.2f} ({best_name}) is below {self.cfg.similarity_threshold:.2f}")
        why = "; ".join(["no explicit part mention, no verb rule applies"] + notes)
        return self._out([], f"no part matches: {why}", "none", scores)
