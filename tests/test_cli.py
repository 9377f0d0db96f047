"""The CLI shell: exit codes, --help everywhere, lazy imports."""

from __future__ import annotations

import subprocess
import sys

import pytest

from occpos.cli import app, main


def _command_paths(group=None, prefix=()):
    import typer.main

    cmd = group or typer.main.get_command(app)
    for name, sub in getattr(cmd, "commands", {}).items():
        path = (*prefix, name)
        yield path
        yield from _command_paths(sub, path)


def test_every_command_has_help(capsys):
    paths = list(_command_paths())
    assert ("camera", "show") in paths
    for path in paths:
        assert main([*path, "--help"]) == 0, path
    out = capsys.readouterr().out
    assert "Usage" in out


def test_version(capsys):
    assert main(["--version"]) == 0
    assert "occpos" in capsys.readouterr().out


def test_usage_error_exit_code():
    assert main(["camera", "show", "--no-such-option"]) == 2


def test_input_error_is_one_line(capsys, tmp_path):
    assert main(["camera", "show", str(tmp_path / "nope.yaml")]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("occpos: error:") and "nope.yaml" in err[0]


def test_help_does_not_import_heavy_modules():
    code = ("import sys; from occpos.cli import app; "
            "heavy = [m for m in ('cv2', 'onnxruntime', 'scipy', 'filterpy', 'paho') if m in sys.modules]; "
            "print(','.join(heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "", f"importing the CLI loads heavy modules: {out}"


@pytest.mark.parametrize("section", ["pose", "track", "estimate", "height", "fuse", "mqtt", "output"])
def test_config_show_lists_sections(capsys, section):
    assert main(["config", "show"]) == 0
    assert f"\n{section}:\n" in "\n" + capsys.readouterr().out


def test_config_rejects_unknown_key(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("track:\n  max_coast: 1.0\n  bogus: 3\n")
    assert main(["config", "show", "--config", str(cfg)]) == 3
    assert "track.bogus" in capsys.readouterr().err
