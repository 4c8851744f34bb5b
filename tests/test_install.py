"""Install: numba is a core dependency, every extra is in `all` and in make test's venv, and a
missing extra's error line is a command that works in a clone."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import tomllib

from linefollow.cli.app import main

ROOT = Path(__file__).resolve().parents[1]


def test_numba_is_core_and_every_extra_is_installed_by_all_and_make_test():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert any(d.startswith("numba") for d in project["dependencies"])
    extras = set(project["optional-dependencies"]) - {"all"}
    assert {"tensorboard", "video", "sb3", "plot", "dqn"} <= extras
    (all_line,) = project["optional-dependencies"]["all"]
    assert set(re.search(r"\[(.*)\]", all_line).group(1).split(",")) == extras
    full = re.search(r"pip install -q -e '\.\[(.*?)\]'\n\t@\$\(ROS_LINK\)\n\ttouch \$@\n\nrun:",
                     (ROOT / "Makefile").read_text()).group(1)
    assert set(full.split(",")) == extras


def test_no_hint_names_a_package_index_install():
    for path in (ROOT / "src" / "linefollow").rglob("*.py"):
        text = path.read_text()
        assert "pip install 'linefollow[" not in text, path
        assert 'pip install "linefollow[' not in text, path


def test_a_missing_extra_is_one_line_with_the_clone_command(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert main(["tracks", "--png", str(tmp_path / "t.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install -e '.[plot]'" in err[0]
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    assert main(["drive", "--policy", "hand", "--video", str(tmp_path / "v.mp4")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install -e '.[video]'" in err[0] and ".gif" in err[0]
