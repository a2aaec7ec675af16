"""The ``openai`` discoverer against a real chat-completions HTTP server on localhost."""

from __future__ import annotations

import base64
import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures" / "perception"))
from chat_server import ChatServer, Reply, free_port_url  # noqa: E402

from roboseg.errors import (  # noqa: E402
    DiscoveryParseError,
    EndpointAuthError,
    EndpointError,
    EndpointTimeoutError,
    EndpointUnavailableError,
)
from roboseg.perception.config import OpenAIDiscoveryConfig  # noqa: E402
from roboseg.perception.discovery_openai import OpenAIDiscoverer  # noqa: E402

KEY_ENV = "ROBOSEG_TEST_VLM_KEY"
SECRET = "sk-test-secret-123"


@pytest.fixture(scope="module")
def server():
    s = ChatServer()
    yield s
    s.close()


@pytest.fixture
def image():
    """A 48x64 test view: a red disc on grey, with a deterministic gradient so encoding errors would show."""
    img = np.full((48, 64, 3), 90, np.uint8)
    img[..., 1] = np.arange(64, dtype=np.uint8)[None, :] * 2
    cv2.circle(img, (32, 24), 12, (220, 30, 30), -1)
    return img


def make(server, *, timeout_s=5.0, retries=0, key=SECRET, monkeypatch=None, **kw) -> OpenAIDiscoverer:
    if monkeypatch is not None:
        if key is None:
            monkeypatch.delenv(KEY_ENV, raising=False)
        else:
            monkeypatch.setenv(KEY_ENV, key)
    cfg = OpenAIDiscoveryConfig(base_url=server.base_url if hasattr(server, "base_url") else server,
                                model="qwen3-vl-test", api_key_env=KEY_ENV, timeout_s=timeout_s,
                                max_retries=retries, backoff_s=0.01, **kw)
    return OpenAIDiscoverer(cfg)


def answer(obj, parts, cot="the mug has a handle for grasping"):
    return json.dumps({"object": obj, "parts": parts, "_cot": cot})


def test_good_answer_and_request_body(server, image, monkeypatch, caplog):
    server.script(Reply(content=answer("mug", ["mug handle", "mug body"])))
    d = make(server, monkeypatch=monkeypatch)
    with caplog.at_level("DEBUG"):
        result = d.discover(image, hint="mug")
    assert result.object == "mug"
    assert result.parts == ["mug handle", "mug body"]
    assert result.backend == "openai" and not result.simulated and not result.fallback_used
    assert result.repaired == []
    # the rationale is logged, not part of the printed/downstream summary
    assert result.rationale == "the mug has a handle for grasping"
    assert "the mug has a handle for grasping" in caplog.text
    assert "rationale" not in result.to_dict() and "_cot" not in json.dumps(result.to_dict())
    # the key is sent but never logged
    assert SECRET not in caplog.text

    (req,) = server.requests
    assert req.path == "/v1/chat/completions"
    assert req.headers["Authorization"] == f"Bearer {SECRET}"
    body = req.body
    assert body["model"] == "qwen3-vl-test"
    user = [m for m in body["messages"] if m["role"] == "user"][0]
    texts = [p["text"] for p in user["content"] if p["type"] == "text"]
    images = [p["image_url"]["url"] for p in user["content"] if p["type"] == "image_url"]
    assert len(images) == 1 and images[0].startswith("data:image/png;base64,")
    prompt = " ".join(texts)
    for needle in ('"object"', '"parts"', '"_cot"', "one to three", "mug handle", "expected to be a mug"):
        assert needle in prompt
    # the data URL carries exactly the image (PNG is lossless)
    png = base64.b64decode(images[0].split(",", 1)[1])
    decoded = cv2.cvtColor(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(decoded, image)


def test_jpeg_and_downscale(server, image, monkeypatch):
    server.script(Reply(content=answer("mug", ["mug handle"])))
    make(server, monkeypatch=monkeypatch, image_format="jpeg", max_image_side_px=32).discover(image)
    url = server.requests[0].body["messages"][1]["content"][1]["image_url"]["url"]
    assert url.startswith("data:image/jpeg;base64,")
    jpg = cv2.imdecode(np.frombuffer(base64.b64decode(url.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)
    assert jpg.shape == (24, 32, 3)


def test_code_fence(server, image, monkeypatch):
    server.script(Reply(content="```json\n" + answer("kettle", ["kettle handle", "kettle spout"]) + "\n```"))
    result = make(server, monkeypatch=monkeypatch).discover(image)
    assert result.parts == ["kettle handle", "kettle spout"]
    assert "stripped code fences" in result.repaired


def test_prose_around_json(server, image, monkeypatch):
    text = ("Sure! Looking at the image, I see a watering can. Here is my answer: "
            + answer("watering can", ["watering can spout", "watering can handle"])
            + " Let me know if you need anything else {like more parts}.")
    server.script(Reply(content=text))
    result = make(server, monkeypatch=monkeypatch).discover(image)
    assert result.object == "watering can"
    assert result.parts == ["watering can spout", "watering can handle"]
    assert any("surrounding text" in n for n in result.repaired)


def test_bare_names_made_self_contained(server, image, monkeypatch):
    server.script(Reply(content=answer("kitchen knife", ["handle", "knife blade", "Handle ", "blade"])))
    result = make(server, monkeypatch=monkeypatch).discover(image)
    # "knife blade" names the object by its head noun and stays; "Handle " and "blade" repeat earlier parts
    assert result.parts == ["kitchen knife handle", "knife blade"]
    assert any("'handle' -> 'kitchen knife handle'" in n for n in result.repaired)
    assert any("duplicate" in n for n in result.repaired)


def test_five_parts_capped_to_three(server, image, monkeypatch):
    parts = ["watering can spout", "watering can handle", "watering can body", "watering can rose",
             "watering can lid"]
    server.script(Reply(content=answer("watering can", parts)))
    result = make(server, monkeypatch=monkeypatch).discover(image)
    assert result.parts == parts[:3]
    assert any("first 3 of 5" in n for n in result.repaired)


def test_empty_parts_is_an_error(server, image, monkeypatch):
    server.script(Reply(content=answer("mug", ["", "  "])))
    with pytest.raises(DiscoveryParseError, match="no usable part"):
        make(server, monkeypatch=monkeypatch).discover(image)


def test_invalid_json_is_an_error(server, image, monkeypatch):
    server.script(Reply(content='{"object": "mug", "parts": ["mug handle", }  I am not sure.'))
    with pytest.raises(DiscoveryParseError, match="no JSON object") as info:
        make(server, monkeypatch=monkeypatch).discover(image)
    assert "mug handle" in str(info.value)  # the error quotes the bad answer


def test_http_500_then_success_is_retried(server, image, monkeypatch):
    server.script(Reply(500, raw_body='{"error": "CUDA out of memory"}'),
                  Reply(content=answer("bottle", ["bottle cap", "bottle body"])))
    result = make(server, monkeypatch=monkeypatch, retries=2).discover(image)
    assert result.parts == ["bottle cap", "bottle body"]
    assert len(server.requests) == 2


def test_http_500_retries_exhausted(server, image, monkeypatch):
    server.script(Reply(500, raw_body='{"error": "CUDA out of memory"}'))
    with pytest.raises(EndpointError, match=r"HTTP 500.*CUDA out of memory.*after 3 attempts"):
        make(server, monkeypatch=monkeypatch, retries=2).discover(image)
    assert len(server.requests) == 3


def test_hang_times_out(server, image, monkeypatch):
    server.script(Reply(content=answer("mug", ["mug handle"]), delay_s=3.0))
    with pytest.raises(EndpointTimeoutError, match="no answer within 0.5 s"):
        make(server, monkeypatch=monkeypatch, timeout_s=0.5).discover(image)


def test_wrong_api_key(server, image, monkeypatch, caplog):
    server.script(Reply(401, raw_body='{"error": {"message": "Incorrect API key provided"}}'))
    with pytest.raises(EndpointAuthError) as info:
        make(server, monkeypatch=monkeypatch, retries=3, key="sk-wrong-key").discover(image)
    msg = str(info.value)
    assert "401" in msg and f"${KEY_ENV}" in msg and "rejected" in msg
    assert "sk-wrong-key" not in msg and "sk-wrong-key" not in caplog.text
    assert len(server.requests) == 1  # a bad key is not retried


def test_missing_api_key(server, image, monkeypatch):
    server.script(Reply(403, raw_body="forbidden"))
    with pytest.raises(EndpointAuthError, match=f"{KEY_ENV} is not set"):
        make(server, monkeypatch=monkeypatch, key=None).discover(image)
    assert "Authorization" not in server.requests[0].headers


def test_endpoint_down():
    cfg = OpenAIDiscoveryConfig(base_url=free_port_url(), max_retries=1, backoff_s=0.01, timeout_s=2.0)
    with pytest.raises(EndpointUnavailableError, match=r"endpoint down at http://127\.0\.0\.1:\d+/v1"):
        OpenAIDiscoverer(cfg).discover(np.zeros((8, 8, 3), np.uint8))


def test_wrong_path_404_says_what_to_check(server, image, monkeypatch):
    server.script(Reply(content=answer("mug", ["mug handle"])))
    cfg_url = server.base_url[: -len("/v1")]  # forgot the /v1
    with pytest.raises(EndpointError, match="base_url ends in /v1"):
        make(cfg_url, monkeypatch=monkeypatch).discover(image)


def test_not_an_image(server):
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        make(server).discover(np.zeros((8, 8), np.uint8))
