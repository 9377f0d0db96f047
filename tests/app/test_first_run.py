"""First run as a new user (issue 15): the demo's set-up installs only what it uses, tests find the PETS video where
the demo installs it, `occpos evaluate` keeps its report beside the positions, the README's folders are ignored."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

import testkit
from occpos.cli import main
from testkit import REPO


def _setup_list(*args: str, env: dict | None = None) -> dict[str, list[str]]:
    out = subprocess.run(["bash", str(REPO / "scripts" / "setup.sh"), "--list", *args], capture_output=True,
                         text=True, timeout=30, env=env)
    assert out.returncode == 0, out.stderr
    lines = dict(ln.split(":", 1) for ln in out.stdout.splitlines())
    return {k: v.split() for k, v in lines.items()}


def test_setup_demo_mode_installs_fewer_packages():
    """`--list` prints the package lists without running apt or pip: the demo set is a strict subset."""
    import os

    full, demo = _setup_list(), _setup_list("--demo")
    for pkg in ("chromium", "mosquitto", "gstreamer1.0-rtsp", "ffmpeg"):
        assert pkg in full["apt"] and pkg not in demo["apt"]
    assert set(demo["apt"]) < set(full["apt"])
    assert full["pip"] == [".[dev]"] and demo["pip"] == ["."]
    assert _setup_list(env={**os.environ, "OCCPOS_SETUP": "demo"}) == demo


def test_setup_refuses_an_unknown_option():
    out = subprocess.run(["bash", str(REPO / "scripts" / "setup.sh"), "--dmeo"], capture_output=True, text=True,
                         timeout=30)
    assert out.returncode == 2 and "unknown option --dmeo" in out.stderr


def test_demo_uses_the_demo_setup_and_the_tests_video_path():
    demo = (REPO / "scripts" / "demo.sh").read_text()
    assert "bash scripts/setup.sh --demo" in demo
    deb = re.search(r"^DEB_VIDEO=(\S+)$", demo, re.M)
    assert deb is not None and Path(deb.group(1)) == testkit.DEBIAN_PETS_VIDEO  # tests look where the demo puts it
    assert "--fps 7" in demo


def test_shared_path_falls_back_to_the_debian_video(tmp_path, monkeypatch):
    deb = tmp_path / "opencv-doc" / "vtest.avi"
    monkeypatch.setattr(testkit, "SHARED_DATA", tmp_path / "no-shared")
    monkeypatch.setitem(testkit.ELSEWHERE, ("pets2009-s2l1", "video", "vtest.avi"), deb)
    with pytest.raises(pytest.skip.Exception, match="opencv-doc"):
        testkit.pets_video()
    deb.parent.mkdir()
    deb.write_bytes(b"x")
    assert testkit.pets_video() == deb
    with pytest.raises(pytest.skip.Exception):
        testkit.shared_path("opencv-chessboard")  # no fallback for other data


def test_evaluate_default_report_folder_is_beside_the_positions(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    rows = "".join(f"{f},{f / 10},1,5.0,{1 + 0.1 * f},0\n" for f in range(20))
    (run / "positions.csv").write_text("frame,time,track_id,x,y,z\n" + rows)
    (run / "truth.csv").write_text("frame,id,x,y\n" + "".join(f"{f},7,5.0,{1 + 0.1 * f}\n" for f in range(20)))
    cwd_before = sorted(Path.cwd().iterdir())
    assert main(["evaluate", str(run / "positions.csv"), "--truth", str(run / "truth.csv")]) == 0
    assert (run / "eval" / "trajectory.json").exists(), sorted(p.name for p in run.rglob("*"))
    assert sorted(Path.cwd().iterdir()) == cwd_before
    assert str(run / "eval") in capsys.readouterr().out


def _readme_folders() -> set[str]:
    """Output folders the README's commands write (`-o DIR/`, `--debug DIR/`, `OUTDIR` defaults of evaluate)."""
    text = (REPO / "README.md").read_text()
    blocks = "\n".join(re.findall(r"```bash\n(.*?)```", text, re.S))
    found = set(re.findall(r"(?:-o|--output|--debug)\s+([\w./-]+/)", blocks))
    return {f.split("/")[0] for f in found if not f.startswith(("/", "$", "."))}


def test_readme_example_folders_are_git_ignored():
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    folders = _readme_folders()
    assert "out" in folders and len(folders) >= 3, folders
    for f in sorted(folders):
        rc = subprocess.run(["git", "-C", str(REPO), "check-ignore", "-q", f + "/probe"], timeout=30).returncode
        assert rc == 0, f"{f}/ (written by a README command) is not git-ignored"
