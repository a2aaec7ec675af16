"""The llm task resolver against a chat-completions server on localhost; resolver factory."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures" / "perception"))
from chat_server import ChatServer, Reply, free_port_url  # noqa: E402

from roboseg.errors import EndpointUnavailableError, ResolutionError, UnknownBackendError  # noqa: E402
from roboseg.perception.config import EndpointConfig, PerceptionConfig  # noqa: E402
from roboseg.perception.resolver import make_resolver  # noqa: E402
from roboseg.perception.resolver_llm import LLMResolver  # noqa: E402
from roboseg.perception.resolver_offline import OfflineResolver  # noqa: E402

PARTS = ["knife handle", "knife blade"]


@pytest.fixture(scope="module")
def server():
    s = ChatServer()
    yield s
    s.close()


def resolver(server) -> LLMResolver:
    return LLMResolver(EndpointConfig(base_url=server.base_url, model="qwen3-text", api_key_env="", max_retries=0))


def test_good_answer_and_prompt(server):
    server.script(Reply(content=json.dumps({"parts": ["Knife Blade"], "reason": "the person gets the handle"})))
    res = resolver(server).resolve("hand the knife to a person", PARTS)
    assert res.parts == ["knife blade"]  # table spelling
    assert res.reason == "the person gets the handle" and res.resolver == "llm"
    body = server.requests[0].body
    assert body["model"] == "qwen3-text"
    text = json.dumps(body["messages"])
    assert "hand the knife to a person" in text and "- knife handle" in text and "- knife blade" in text
    assert "image_url" not in text  # text only


def test_unknown_names_retried_then_error(server):
    server.script(Reply(content='{"parts": ["knife tip"], "reason": "x"}'))
    with pytest.raises(ResolutionError, match="every part it named is unknown"):
        resolver(server).resolve("hand the knife to a person", PARTS)
    assert len(server.requests) == 2
    assert "not usable" in json.dumps(server.requests[1].body["messages"][-1])


def test_bad_json_then_good(server):
    server.script(Reply(content="I think the blade."),
                  Reply(content='```json\n{"parts": ["knife blade", "spoon"], "reason": "handover"}\n```'))
    res = resolver(server).resolve("hand the knife to a person", PARTS)
    assert res.parts == ["knife blade"] and "spoon" in res.reason


def test_empty_list_is_no_match(server):
    server.script(Reply(content='{"parts": [], "reason": "painting needs no knife"}'))
    res = resolver(server).resolve("paint the wall", PARTS)
    assert res.parts == [] and res.reason.startswith("no part matches")


def test_endpoint_down():
    r = LLMResolver(EndpointConfig(base_url=free_port_url(), max_retries=0, api_key_env=""))
    with pytest.raises(EndpointUnavailableError, match="endpoint down at"):
        r.resolve("lift the mug", ["mug handle"])


def test_empty_part_list_before_any_request(server):
    server.script(Reply(content="{}"))
    with pytest.raises(ResolutionError, match="empty part list"):
        resolver(server).resolve("lift the mug", [])
    assert server.requests == []


def test_factory():
    cfg = PerceptionConfig()
    assert isinstance(make_resolver(cfg), OfflineResolver)
    cfg.discovery.openai.base_url = "http://vlm.example:8000/v1"
    llm = make_resolver(cfg, backend="llm")
    assert isinstance(llm, LLMResolver) and llm.client.url == "http://vlm.example:8000/v1/chat/completions"
    cfg.resolver.llm_use_discovery_endpoint = False
    assert make_resolver(cfg, backend="llm").client.url.startswith("http://localhost:8000/v1")
    with pytest.raises(UnknownBackendError, match="valid: llm, offline"):
        make_resolver(cfg, backend="oracle")
