"""The offline task resolver on task sentences over the library objects' part tables."""

from __future__ import annotations

import pytest

from roboseg.errors import ResolutionError
from roboseg.objects import get_object
from roboseg.perception.config import ResolverConfig
from roboseg.perception.resolver_offline import OfflineResolver, looks_english


@pytest.fixture(scope="session")
def resolver():
    """One resolver for the session: the sentence model loads once."""
    return OfflineResolver(ResolverConfig())


def parts_of(obj: str) -> list[str]:
    return get_object(obj).part_names  # the instance table's names, duplicates ("pot handle" x2) included


# (object, task, expected parts, deciding step)
CASES = [
    # explicit mentions, including tails of self-contained names and synonyms
    ("watering_can", "Pick up the watering can by the spout", ["watering can spout"], "explicit"),
    ("kettle", "hold the kettle's handle", ["kettle handle"], "explicit"),
    ("mug", "grab the mug by its body", ["mug body"], "explicit"),
    ("big_pot", "lift the big pot by one of its handles", ["big pot side handle"], "explicit"),
    ("bottle", "unscrew the lid", ["bottle cap"], "explicit"),
    ("watering_can", "hold the watering can by the nozzle", ["watering can spout"], "explicit"),
    ("screwdriver", "hold the screwdriver at its tip", ["screwdriver shaft"], "explicit"),
    ("kettle", "hold the kettle by the handle, not the spout", ["kettle handle"], "explicit"),
    # handover: grasp the working end so the person receives the handle
    ("kitchen_knife", "hand the knife to a person", ["knife blade"], "rule"),
    ("hammer", "hand over the hammer", ["hammer head"], "rule"),
    ("screwdriver", "give the screwdriver to the operator", ["screwdriver shaft"], "rule"),
    ("mug", "bring the mug to me", ["mug body"], "rule"),
    ("kitchen_knife", "hand me the knife but don't touch the blade", ["knife handle"], "rule"),
    # verb / affordance rules
    ("watering_can", "pour with the watering can", ["watering can handle"], "rule"),
    ("watering_can", "water the plants", ["watering can handle"], "rule"),
    ("kettle", "pour water from the spout", ["kettle handle"], "rule"),  # the spout is where it pours, not the grip
    ("bottle", "open the bottle", ["bottle cap"], "rule"),
    ("hammer", "hammer a nail into the board", ["hammer handle"], "rule"),
    ("kitchen_knife", "slice the bread", ["knife handle"], "rule"),
    ("kitchen_knife", "cut the tomato with the blade", ["knife handle"], "rule"),
    ("screwdriver", "tighten the screw with the screwdriver", ["screwdriver handle"], "rule"),
    ("mug", "lift the mug", ["mug handle"], "rule"),
    ("bottle", "lift the bottle and put it on the shelf", ["bottle body"], "rule"),
    ("double_handle_pot", "carry the pot to the stove", ["pot handle"], "rule"),
    ("kitchen_knife", "put the knife near the edge of the table", ["knife handle"], "rule"),  # table's edge
    # paraphrases that only embeddings understand
    ("kitchen_knife", "grab the sharp part of the knife", ["knife blade"], "embedding"),
    ("hammer", "grasp the heavy metal end of the hammer", ["hammer head"], "embedding"),
    # nothing fits: an explicit "no part matches", not a guess
    ("mug", "hold the mug by the rim", [], "none"),
    ("mug", "paint the wall", [], "none"),
    # other languages: said clearly
    ("kitchen_knife", "Gib dem Menschen das Messer", [], "language"),
    ("watering_can", "Arrosez les plantes avec l'arrosoir", [], "language"),
    ("mug", "把杯子拿起来", [], "language"),
]


@pytest.mark.parametrize("obj,task,expected,method", CASES, ids=[c[1][:40] for c in CASES])
def test_task_sentences(resolver, obj, task, expected, method):
    res = resolver.resolve(task, parts_of(obj))
    assert res.parts == expected, res.reason
    assert res.method == method, res.reason
    assert res.resolver == "offline"
    assert set(res.parts) <= set(parts_of(obj))
    if not expected:
        assert res.reason.startswith("no part matches")


def test_case_count_and_coverage():
    assert len(CASES) >= 20
    assert {c[0] for c in CASES} >= {"mug", "kitchen_knife", "hammer", "watering_can", "kettle", "bottle",
                                     "screwdriver", "double_handle_pot", "big_pot"}


def test_reasons_say_why(resolver):
    res = resolver.resolve("hand the knife to a person", parts_of("kitchen_knife"))
    assert "person receives the knife handle" in res.reason
    res = resolver.resolve("hold the mug by the rim", parts_of("mug"))
    assert "'rim'" in res.reason and "mug handle" in res.reason
    res = resolver.resolve("paint the wall", parts_of("mug"))
    assert "below 0.45" in res.reason and res.scores and max(res.scores.values()) < 0.45
    res = resolver.resolve("Gib dem Menschen das Messer", parts_of("kitchen_knife"))
    assert "English only" in res.reason


def test_embedding_scores_are_meaningful(resolver):
    res = resolver.resolve("grab the sharp part of the knife", parts_of("kitchen_knife"))
    assert res.scores["knife blade"] - res.scores["knife handle"] >= 0.1


def test_several_objects_in_one_table(resolver):
    table = parts_of("mug") + parts_of("kettle")
    assert resolver.resolve("lift the kettle by the kettle handle", table).parts == ["kettle handle"]
    # the spout of the kettle is not the watering can's
    table = parts_of("kettle") + parts_of("watering_can")
    assert resolver.resolve("grab the spout of the kettle", table).parts == ["kettle spout"]


def test_paraphrased_part_names(resolver):
    table = ["spout of the watering can", "watering can's handle", "watering can body"]
    assert resolver.resolve("grab it by the spout", table).parts == ["spout of the watering can"]
    assert resolver.resolve("pour with the watering can", table).parts == ["watering can's handle"]


def test_english_check():
    assert looks_english("pick up the mug", ["mug body"])
    assert looks_english("Gently tilt the kettle", ["kettle body"])
    assert not looks_english("Agarra la taza por el asa", ["mug handle"])


def test_explicit_mention_works_in_any_language(resolver):
    res = resolver.resolve("Greif den mug handle", parts_of("mug"))
    assert res.parts == ["mug handle"] and res.method == "explicit"


def test_empty_part_list(resolver):
    with pytest.raises(ResolutionError, match="empty part list"):
        resolver.resolve("lift the mug", [])
    with pytest.raises(ResolutionError, match="empty part list"):
        resolver.resolve("lift the mug", ["", "  "])


def test_empty_task(resolver):
    with pytest.raises(ResolutionError, match="empty task"):
        resolver.resolve("   ", ["mug handle"])


def test_without_embeddings_no_guess():
    res = OfflineResolver(ResolverConfig(use_embeddings=False)).resolve("grab the sharp part of the knife",
                                                                         ["knife handle", "knife blade"])
    assert res.parts == ["knife handle"] and res.method == "rule"  # the rule still decides, embeddings never run
    res = OfflineResolver(ResolverConfig(use_embeddings=False)).resolve("paint the wall", ["mug body"])
    assert res.parts == [] and res.method == "none"
