"""``roboseg discover`` and ``roboseg resolve`` end to end through the console-script entry point."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures" / "perception"))
from chat_server import ChatServer, Reply, free_port_url  # noqa: E402

from roboseg_app.cli import main  # noqa: E402


@pytest.fixture
def png(tmp_path):
    path = tmp_path / "view.png"
    img = np.full((40, 60, 3), 128, np.uint8)
    cv2.circle(img, (30, 20), 10, (0, 0, 255), -1)
    cv2.imwrite(str(path), img)
    return path


def run(argv, capsys):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_discover_openai(png, tmp_path, capsys, caplog):
    server = ChatServer()
    try:
        server.script(Reply(content='Here you go: {"object": "mug", "parts": ["handle", "body"], '
                                    '"_cot": "a mug, graspable by its handle"}'))
        caplog.set_level("INFO")
        rc, out, err = run(["--set", f"perception.discovery.openai.base_url={server.base_url}",
                            "--set", f"perception.discovery.cache_file={tmp_path / 'cache.json'}",
                            "discover", "--image", str(png), "--backend", "openai"], capsys)
    finally:
        server.close()
    assert rc == 0, err
    result = json.loads(out)
    assert result["object"] == "mug" and result["parts"] == ["mug handle", "mug body"]
    assert result["backend"] == "openai" and result["fallback_used"] is False
    assert "_cot" not in out and "graspable by its handle" not in out  # rationale: log only
    assert "graspable by its handle" in caplog.text
    assert json.loads((tmp_path / "cache.json").read_text())["mug"]["parts"] == ["mug handle", "mug body"]


def test_discover_endpoint_down_falls_back_to_parts(png, capsys):
    rc, out, err = run(["--set", f"perception.discovery.openai.base_url={free_port_url()}",
                        "--set", "perception.discovery.openai.max_retries=0",
                        "discover", "--image", str(png), "--backend", "openai", "--object", "kettle",
                        "--parts", "handle,spout", "--no-cache"], capsys)
    assert rc == 0
    result = json.loads(out)
    assert result["fallback_used"] is True and result["parts"] == ["kettle handle", "kettle spout"]
    assert "endpoint down at" in result["reason"]


def test_discover_endpoint_down_no_fallback(png, capsys):
    url = free_port_url()
    rc, out, err = run(["--set", f"perception.discovery.openai.base_url={url}",
                        "--set", "perception.discovery.openai.max_retries=0",
                        "discover", "--image", str(png), "--backend", "openai", "--no-cache"], capsys)
    assert rc == 2 and out == ""
    assert f"endpoint down at {url}" in err and "fallback_parts" in err


def test_discover_sim_and_fixed(capsys):
    rc, out, _ = run(["discover", "--backend", "sim", "--object", "kettle", "--no-cache"], capsys)
    assert rc == 0 and json.loads(out)["parts"] == ["kettle body", "kettle handle", "kettle spout"]
    assert json.loads(out)["simulated"] is True
    rc, out, _ = run(["discover", "--backend", "fixed", "--object", "bottle", "--parts", "cap,body", "--no-cache"],
                     capsys)
    assert rc == 0 and json.loads(out)["parts"] == ["bottle cap", "bottle body"]


@pytest.mark.parametrize("argv,message", [
    (["discover", "--backend", "openai"], "needs an image"),
    (["discover", "--backend", "openai", "--image", "/no/such/view.png"], "no such file"),
    (["discover", "--backend", "sim"], "--object NAME"),
    (["discover", "--backend", "sim", "--object", "teapot"], "unknown object 'teapot'"),
    (["discover", "--backend", "fixed"], "needs parts"),
])
def test_discover_bad_input(argv, message, capsys):
    rc, out, err = run(argv, capsys)
    assert rc == 2 and message in err


def test_discover_unreadable_image(tmp_path, capsys):
    bad = tmp_path / "view.png"
    bad.write_text("this is not an image")
    rc, _, err = run(["discover", "--backend", "openai", "--image", str(bad)], capsys)
    assert rc == 2 and "not a decodable image" in err


def test_resolve_command(capsys):
    rc, out, _ = run(["resolve", "--task", "hand the knife to a person", "--parts", "knife handle, knife blade"],
                     capsys)
    assert rc == 0
    assert json.loads(out) == {"parts": ["knife blade"], "resolver": "offline",
                               "reason": "handover: grasp the knife blade so the person receives the knife handle"}
    rc, out, _ = run(["resolve", "--task", "pour with the watering can", "--object", "watering_can"], capsys)
    assert rc == 0 and json.loads(out)["parts"] == ["watering can handle"]


def test_resolve_no_match_exit_code(capsys):
    rc, out, _ = run(["resolve", "--task", "hold the mug by the rim", "--parts", "mug body,mug handle"], capsys)
    assert rc == 1 and json.loads(out)["parts"] == [] and "rim" in json.loads(out)["reason"]


def test_resolve_bad_input(capsys):
    rc, _, err = run(["resolve", "--task", "lift the mug", "--parts", " , "], capsys)
    assert rc == 2 and "empty part list" in err
    rc, _, err = run(["resolve", "--task", "lift the mug"], capsys)
    assert rc == 2 and "--parts" in err
    rc, _, err = run(["--set", f"perception.discovery.openai.base_url={free_port_url()}",
                      "--set", "perception.discovery.openai.max_retries=0",
                      "resolve", "--task", "lift the mug", "--parts", "mug handle", "--resolver", "llm"], capsys)
    assert rc == 2 and "endpoint down at" in err
