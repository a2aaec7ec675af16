"""Discovery answer validator, sim / fixed discoverers, fallback with cache, image loading."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from roboseg.errors import (
    DiscoveryError,
    DiscoveryParseError,
    EndpointAuthError,
    ImageLoadError,
    UnknownBackendError,
    UnknownObjectError,
)
from roboseg.objects import get_object, list_objects
from roboseg.perception.config import DiscoveryConfig, SimDiscoveryConfig
from roboseg.perception.discovery import Discovery, FixedDiscoverer, PartDiscoverer, make_discoverer
from roboseg.perception.discovery_fallback import DiscoveryCache, discover_parts, discover_with_fallback
from roboseg.perception.discovery_parse import make_self_contained, parse_answer
from roboseg.perception.discovery_sim import SimDiscoverer
from roboseg.perception.image_io import load_image_rgb
from roboseg.perception.json_answer import first_json_object

IMG = np.zeros((24, 32, 3), np.uint8)


# ---------------------------------------------------------------- validator
def test_first_json_object_skips_braces_in_prose_and_strings():
    obj, notes = first_json_object('Plan: {step one} then {"object": "mug", "parts": ["a {b}"]} {"x": 1}')
    assert obj == {"object": "mug", "parts": ["a {b}"]}
    assert notes


def test_think_block_and_fence():
    text = '<think>maybe {"object": "cup"}</think>\n```json\n{"object": "mug", "parts": ["handle"]}\n```'
    p = parse_answer(text)
    assert p.object == "mug" and p.parts == ["mug handle"]


def test_self_contained_rule():
    assert make_self_contained("handle", "mug") == "mug handle"
    assert make_self_contained("knife blade", "kitchen knife") == "knife blade"  # head noun already there
    assert make_self_contained("spout of the watering can", "watering can") == "spout of the watering can"
    assert make_self_contained("can spout", "watering can") == "can spout"
    assert make_self_contained("spout", "watering can") == "watering can spout"


def test_duplicates_case_insensitive_and_after_prefixing():
    p = parse_answer(json.dumps({"object": "Mug", "parts": ["Mug Handle", "handle", "mug  handle", "BODY"]}))
    assert p.parts == ["Mug Handle", "Mug BODY"]
    assert sum("duplicate" in n for n in p.repaired) == 2


def test_parts_as_string_and_dict_items():
    assert parse_answer('{"object": "bottle", "parts": "cap, body"}').parts == ["bottle cap", "bottle body"]
    assert parse_answer('{"object": "bottle", "parts": [{"name": "cap"}, 3]}').parts == ["bottle cap"]


def test_missing_object_uses_hint_else_error():
    assert parse_answer('{"parts": ["handle"]}', hint="kettle").parts == ["kettle handle"]
    with pytest.raises(DiscoveryParseError, match="no 'object'"):
        parse_answer('{"parts": ["handle"]}')


@pytest.mark.parametrize("text,match", [
    ("", "empty answer"),
    ("I cannot see any object.", "no JSON object"),
    ('{"object": "mug"}', "no 'parts'"),
    ('{"object": "mug", "parts": 5}', "must be a list"),
    ('{"object": "mug", "parts": []}', "no usable part"),
])
def test_hopeless_answers(text, match):
    with pytest.raises(DiscoveryParseError, match=match):
        parse_answer(text)


def test_rationale_kept_out_of_summary():
    p = parse_answer('{"object": "mug", "parts": ["mug handle"], "_cot": "handles are for grasping"}')
    assert p.rationale == "handles are for grasping"
    d = Discovery.from_parsed(p, backend="x", raw="")
    assert "handles are for grasping" not in json.dumps(d.to_dict())


# ---------------------------------------------------------------- sim backend
@pytest.mark.parametrize("name", list_objects())
def test_sim_returns_library_parts(name):
    spec = get_object(name)
    result = SimDiscoverer(spec).discover(IMG)
    unique = list(dict.fromkeys(spec.part_names))
    assert result.parts == unique[:3]  # the library names are already self-contained
    assert result.simulated and result.backend == "sim"
    assert result.ground_truth == {p: p for p in result.parts}


def test_sim_by_name_and_logs_stand_in(caplog):
    with caplog.at_level("INFO"):
        result = SimDiscoverer().discover(None, hint="double_handle_pot")
    assert result.parts == ["pot body", "pot handle"]  # two handle instances share one prompt
    assert "simulated stand-in" in caplog.text


def test_sim_paraphrase_is_seeded_and_maps_back():
    cfg = SimDiscoveryConfig(paraphrase=True, paraphrase_probability=1.0)
    a = SimDiscoverer("watering_can", cfg, rng=np.random.default_rng(7)).discover(IMG)
    b = SimDiscoverer("watering_can", cfg, rng=np.random.default_rng(7)).discover(IMG)
    assert a.parts == b.parts
    assert not set(a.parts) & set(get_object("watering_can").part_names)  # every name was rephrased
    assert sorted(a.ground_truth.values()) == sorted(get_object("watering_can").part_names)
    for said in a.parts:
        assert "watering can" in said  # still self-contained
    spout = [p for p, gt in a.ground_truth.items() if gt == "watering can spout"][0]
    assert "spout" in spout


def test_sim_unknown_object():
    with pytest.raises(UnknownObjectError, match="teapot"):
        SimDiscoverer("teapot").discover(IMG)


def test_sim_needs_an_object():
    with pytest.raises(ValueError, match="--object"):
        SimDiscoverer().discover(IMG)


# ---------------------------------------------------------------- fixed backend and factory
def test_fixed():
    d = FixedDiscoverer(parts=["handle", "spout", "handle"], object_name="kettle")
    result = d.discover(IMG)
    assert result.parts == ["kettle handle", "kettle spout"] and result.backend == "fixed"


def test_factory():
    cfg = DiscoveryConfig()
    assert isinstance(make_discoverer(cfg, object_spec="mug"), SimDiscoverer)
    assert make_discoverer(cfg, backend="openai").name == "openai"
    assert make_discoverer(cfg, backend="fixed", parts=["a"]).discover(None).parts == ["object a"]
    with pytest.raises(UnknownBackendError):
        make_discoverer(cfg, backend="gpt")


# ---------------------------------------------------------------- fallback
class Flaky(PartDiscoverer):
    """Fails the first ``fails`` calls with the given error, then answers."""

    name = "flaky"

    def __init__(self, fails: int, error: Exception, answer='{"object": "mug", "parts": ["mug handle"]}'):
        super().__init__()
        self.fails, self.error, self.answer, self.calls = fails, error, answer, 0

    def discover(self, image_rgb, *, hint=None):
        self.calls += 1
        if self.calls <= self.fails:
            raise self.error
        return self._finish(self.answer, hint=hint)


def test_retry_then_success_fills_cache(tmp_path):
    cache = tmp_path / "cache.json"
    d = Flaky(1, DiscoveryParseError("no JSON object in the answer", "blah"))
    result = discover_with_fallback(d, IMG, hint="mug", attempts=2, cache_file=cache)
    assert result.parts == ["mug handle"] and not result.fallback_used and d.calls == 2
    assert DiscoveryCache(cache).get("mug")["parts"] == ["mug handle"]


def test_fallback_to_configured_parts(tmp_path, caplog):
    d = Flaky(5, DiscoveryParseError("no JSON object in the answer", "blah"))
    with caplog.at_level("WARNING"):
        result = discover_with_fallback(d, IMG, hint="kettle", attempts=3, fallback_parts=["handle", "spout"],
                                        cache_file=tmp_path / "c.json")
    assert d.calls == 3
    assert result.fallback_used and result.parts == ["kettle handle", "kettle spout"]
    assert "configured fallback part list" in result.reason and "no JSON object" in result.reason
    assert "FALLBACK" in caplog.text


def test_fallback_to_last_good_answer(tmp_path):
    cache = tmp_path / "c.json"
    discover_with_fallback(Flaky(0, RuntimeError()), IMG, hint="mug", cache_file=cache)
    broken = Flaky(9, DiscoveryParseError("the answer lists no usable part", "{}"))
    result = discover_with_fallback(broken, IMG, hint="mug", attempts=2, cache_file=cache)
    assert result.fallback_used and result.parts == ["mug handle"]
    assert "last good answer for 'mug'" in result.reason and str(cache) in result.reason


def test_no_fallback_is_a_clear_error(tmp_path):
    broken = Flaky(9, DiscoveryParseError("the answer lists no usable part", "{}"))
    with pytest.raises(DiscoveryError, match="no fallback: set perception.discovery.fallback_parts"):
        discover_with_fallback(broken, IMG, hint="bottle", cache_file=tmp_path / "c.json")


def test_auth_error_not_retried(tmp_path):
    d = Flaky(9, EndpointAuthError("http://x/v1/chat/completions", 401, "KEY", True))
    result = discover_with_fallback(d, IMG, attempts=4, fallback_parts=["mug handle"])
    assert d.calls == 1 and result.fallback_used and "401" in result.reason


def test_corrupt_cache_is_ignored(tmp_path):
    cache = tmp_path / "c.json"
    cache.write_text("{not json")
    assert DiscoveryCache(cache).get("mug") is None
    discover_with_fallback(Flaky(0, RuntimeError()), IMG, hint="mug", cache_file=cache)
    assert DiscoveryCache(cache).get("mug")["parts"] == ["mug handle"]


def test_bad_image_is_not_swallowed():
    with pytest.raises(ValueError, match="uint8"):
        discover_with_fallback(SimDiscoverer("mug"), IMG.astype(np.float32), fallback_parts=["x"])


# ---------------------------------------------------------------- images
def test_load_image(tmp_path):
    img = np.random.default_rng(0).integers(0, 255, (10, 12, 3), dtype=np.uint8)
    path = tmp_path / "view.png"
    cv2.imwrite(str(path), img[..., ::-1])
    np.testing.assert_array_equal(load_image_rgb(path), img)
    with pytest.raises(ImageLoadError, match="no such file"):
        load_image_rgb(tmp_path / "missing.png")
    (tmp_path / "bad.png").write_bytes(b"not a png at all")
    with pytest.raises(ImageLoadError, match="not a decodable image"):
        load_image_rgb(tmp_path / "bad.png")
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(ImageLoadError, match="empty"):
        load_image_rgb(tmp_path / "empty.png")


def test_discover_parts_from_config(tmp_path):
    cfg = DiscoveryConfig(cache_file=str(tmp_path / "c.json"))
    spec = get_object("kettle")
    result = discover_parts(cfg, IMG, object_spec=spec)
    assert result.parts == ["kettle body", "kettle handle", "kettle spout"] and result.simulated
    assert DiscoveryCache(tmp_path / "c.json").get("kettle")["parts"] == result.parts
    # openai endpoint down -> the configured fallback list, said in the result
    cfg = DiscoveryConfig(backend="openai", cache_file=None, fallback_parts=["handle"], attempts=1)
    cfg.openai.base_url = "http://127.0.0.1:9/v1"  # discard port: nothing listens
    cfg.openai.max_retries = 0
    result = discover_parts(cfg, IMG, hint="kettle")
    assert result.fallback_used and result.parts == ["kettle handle"] and "endpoint down" in result.reason
