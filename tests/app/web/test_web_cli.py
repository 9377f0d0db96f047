"""``occpos track --web``: the exit codes of a bad address (2), a port in use (4), a bad token file (3)."""

from __future__ import annotations

import json
import socket

import pytest
from web_helpers import write_scene

from occpos.cli import main


@pytest.fixture
def small(tmp_path, thesis_camera):
    cam, kp = write_scene(tmp_path, thesis_camera, 5)
    return ["track", "-c", str(cam), "-k", str(kp), "-o", str(tmp_path / "out"), "-q"]


@pytest.mark.parametrize("bad", ["localhost", "127.0.0.1:70000", "127.0.0.1:x", "no-such-host.invalid:80"])
def test_bad_address_is_a_usage_error(small, bad, capsys):
    assert main([*small, "--web", bad]) == 2
    err = capsys.readouterr().err
    assert "--web: expected HOST:PORT" in err and "Traceback" not in err


def test_port_in_use_exits_4_with_one_line(small, tmp_path, capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        assert main([*small, "--web", f"127.0.0.1:{port}"]) == 4
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert err == [f"occpos: error: --web 127.0.0.1:{port}: cannot listen (Address already in use)"]
    assert not (tmp_path / "out").exists()   # refused before the job made its output folder


def test_bad_token_file_exits_3(small, tmp_path, capsys):
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(f"web:\n  token_file: {tmp_path / 'missing-token'}\n")
    assert main([*small, "--config", str(cfg), "--web", "127.0.0.1:0"]) == 3
    assert "web.token_file: cannot read the token" in capsys.readouterr().err


def test_web_config_ranges(tmp_path, small, capsys):
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("web:\n  jpeg_quality: 0\n")
    assert main([*small, "--config", str(cfg)]) == 3
    assert "web.jpeg_quality: expected a whole number in [1, 100]" in capsys.readouterr().err


def test_a_run_with_the_console_ends_cleanly(small, tmp_path, capsys):
    assert main([*small, "--web", "127.0.0.1:0", "--realtime"]) == 0
    err = capsys.readouterr().err
    assert "occpos: web console at http://127.0.0.1:" in err and "(read-only)" in err
    url = json.loads((tmp_path / "out" / "summary.json").read_text())["outputs"]["web_console"]
    assert url.startswith("http://127.0.0.1:") and url in err  # summary.json says where it served
