"""The configuration and the scenes share one YAML reader (robot/yaml_file.py): a key
written twice is refused at the door in one line, and no shipped file repeats a key."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from app.cli import main
from app.config import ConfigError, load_config
from robot.sim.scene import SceneError, load_scene
from robot.yaml_file import read_yaml

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = subprocess.run(
    ["git", "ls-files", "*.yaml", "*.yml"], cwd=ROOT, capture_output=True, text=True, check=True
).stdout.split()


def _last_line(err: str) -> str:
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    return lines[0]


def test_a_configuration_with_a_key_twice_is_refused_naming_the_line(tmp_path, capsys):
    p = tmp_path / "cell.yaml"
    p.write_text("parameters:\n  d_min: 0.015\n  t_H: 0.0011\n  d_min: 0.5\n")
    with pytest.raises(ConfigError, match=r"cell.yaml: not valid YAML at line 4: duplicate key"):
        load_config(p)
    assert main(["config", "check", str(p)]) == 2
    assert "line 4: duplicate key 'd_min'" in _last_line(capsys.readouterr().err)


def test_a_scene_with_a_key_twice_is_refused_naming_the_line(tmp_path, capsys):
    text = (ROOT / "robot/sim/scenes/cs1_clear.yaml").read_text()
    p = tmp_path / "twice.yaml"
    p.write_text(text + "seed: 7\nseed: 8\n")
    with pytest.raises(SceneError, match=r"twice.yaml: not valid YAML at line \d+: duplicate key"):
        load_scene(p)
    assert main(["scene", "render", str(p), "--out", str(tmp_path / "r")]) == 2
    assert "duplicate key 'seed'" in _last_line(capsys.readouterr().err)
    assert not (tmp_path / "r").exists()  # nothing written


def test_the_two_loaders_keep_their_own_words_for_a_binary_file(tmp_path):
    blob = tmp_path / "blob.yaml"
    blob.write_bytes(b"\x00\x01")
    with pytest.raises(ConfigError, match=r"blob.yaml: a binary file, not YAML text$"):
        load_config(blob)
    with pytest.raises(SceneError, match=r"blob.yaml: a binary file, not a YAML scene$"):
        load_scene(blob)


@pytest.mark.parametrize("path", SHIPPED)
def test_no_shipped_yaml_file_repeats_a_key(path):
    read_yaml(ROOT / path, ValueError)
