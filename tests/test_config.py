import pytest

from roboseg.errors import ConfigError
from roboseg_app.config import load_config, parse_override


def test_precedence_defaults_file_override(tmp_path):
    f = tmp_path / "user.yaml"
    f.write_text("robot:\n  speed_scale: 0.5\nseed: 3\n")
    cfg = load_config("sim", [f], ["robot.speed_scale=0.2"])
    assert cfg.robot.speed_scale == 0.2 and cfg.seed == 3
    assert load_config("sim", [f]).robot.speed_scale == 0.5
    assert load_config("sim").robot.speed_scale == 0.25


def test_errors_name_key_and_source(tmp_path):
    with pytest.raises(ConfigError, match=r"robot\.speed_scale"):
        load_config("sim", overrides=["robot.speed_scale=7"])
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot:\n  no_such_key: 1\n")
    with pytest.raises(ConfigError, match="no_such_key") as info:
        load_config("sim", [bad])
    assert "bad.yaml" in str(info.value)
    with pytest.raises(ConfigError, match="not found"):
        load_config("sim", [tmp_path / "missing.yaml"])
    with pytest.raises(ConfigError, match="unknown profile"):
        load_config("lab")
    with pytest.raises(ConfigError, match="key=value"):
        parse_override("robot.speed_scale")
