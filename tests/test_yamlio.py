import pytest

from occpos.errors import InputError
from occpos.yamlio import read_yaml


def test_reads_mapping(tmp_path):
    p = tmp_path / "a.yaml"
    p.write_text("a: 1\nb: [1, 2]\n")
    assert read_yaml(p) == {"a": 1, "b": [1, 2]}


def test_missing_and_invalid(tmp_path):
    with pytest.raises(InputError, match=r"nope\.yaml: scene file not found"):
        read_yaml(tmp_path / "nope.yaml", "scene file")
    p = tmp_path / "bad.yaml"
    p.write_text("a: 1\nb: [1, 2\n")
    with pytest.raises(InputError, match=r"bad\.yaml:\d+: not valid YAML"):
        read_yaml(p)
    q = tmp_path / "bin.yaml"
    q.write_bytes(b"a: \xff\xfe\n")
    with pytest.raises(InputError, match="cannot read"):
        read_yaml(q)
