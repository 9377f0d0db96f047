import pytest

from occpos.config import Config, config_from_dict, format_config, load_config
from occpos.errors import InputError


def test_defaults_and_override(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("track:\n  max_coast: 0.5\nestimate:\n  method: lsq\n")
    cfg = load_config(p)
    assert cfg.track.max_coast == 0.5 and cfg.estimate.method == "lsq"
    assert cfg.height.default == Config().height.default


@pytest.mark.parametrize("data, match", [
    ({"trak": {}}, "unknown config key 'trak'"),
    ({"track": {"max_coast": "long"}}, "track.max_coast: expected a number"),
    ({"track": {"birth_hits": 2.5}}, "whole number"),
    ({"track": 3}, "expected a mapping"),
    ({"output": {"video": 1}}, "true/false"),
])
def test_bad_values(data, match):
    with pytest.raises(InputError, match=match):
        config_from_dict(data, "cfg.yaml")


def test_every_parameter_has_unit_and_help():
    text = format_config(Config())
    body = [ln for ln in text.splitlines()[1:] if ln.startswith("  ")]
    assert body and all("# [" in ln and ln.split("] ", 1)[1].strip() for ln in body)


def test_bad_yaml_names_line(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("track:\n  max_coast: [1\n")
    with pytest.raises(InputError, match=r"c\.yaml:\d+: not valid YAML"):
        load_config(p)
