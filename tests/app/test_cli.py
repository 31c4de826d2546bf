"""The command line: exit statuses and messages without tracebacks."""

from __future__ import annotations

import subprocess
import sys

import yaml

from app.cli import main
from app.config import DEFAULT_CONFIG


def test_config_show_prints_effective_configuration(capsys):
    assert main(["config", "show"]) == 0
    shown = yaml.safe_load(capsys.readouterr().out)
    assert shown["parameters"]["t_H"] == 0.0011
    assert shown["tactile"]["rows"] == 6


def test_config_check_ok(capsys):
    assert main(["config", "check", str(DEFAULT_CONFIG)]) == 0
    assert "ok" in capsys.readouterr().out


def test_config_check_bad_file_exits_2_naming_the_key(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("parameters:\n  t_H: -1\n")
    assert main(["config", "check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml: parameters.t_H" in err and "Traceback" not in err


def test_missing_config_exits_2(tmp_path, capsys):
    assert main(["config", "show", "--config", str(tmp_path / "none.yaml")]) == 2
    assert "not found" in capsys.readouterr().err


def test_console_script_usage_error_is_status_2():
    res = subprocess.run(
        [sys.executable, "-m", "app.cli", "no-such-command"], capture_output=True, text=True
    )
    assert res.returncode == 2
    assert "invalid choice" in res.stderr


def test_console_script_bad_config_no_traceback(tmp_path):
    bad = tmp_path / "c.yaml"
    bad.write_text("camera: {width: wide}\n")
    res = subprocess.run(
        [sys.executable, "-m", "app.cli", "config", "check", str(bad)],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2
    assert "camera.width" in res.stderr and "Traceback" not in res.stderr


def test_run_unknown_scene_exits_2(tmp_path, capsys):
    assert main(["run", "--scene", "no_such_scene", "--out", str(tmp_path / "r")]) == 2
    assert "no scene named" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()  # bad input leaves no record behind


def test_run_bad_tree_exits_2_naming_file_line_and_node(tmp_path, capsys):
    xml = tmp_path / "mine.xml"
    xml.write_text(
        '<root BTCPP_format="4" main_tree_to_execute="T">\n<BehaviorTree ID="T">\n'
        '<Sequence>\n<NoSuchLeaf name="x"/>\n</Sequence>\n</BehaviorTree>\n</root>\n'
    )
    assert main(["run", "--tree", str(xml), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert f"{xml}:4" in err and "NoSuchLeaf" in err


def test_run_rerun_without_the_viz_extra_exits_2(tmp_path, capsys):
    import importlib.util

    if importlib.util.find_spec("rerun") is not None:
        import pytest

        pytest.skip("rerun-sdk is installed here")
    assert main(["run", "--rerun", str(tmp_path / "x.rrd"), "--out", str(tmp_path / "r")]) == 2
    assert "viz" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_run_draws_figures_unless_told_not_to():
    from app.cli import build_parser

    assert build_parser().parse_args(["run"]).figures is True
    assert build_parser().parse_args(["run", "--no-figures"]).figures is False


def test_help_and_the_parsers_import_no_heavy_library():
    """`cabletouch --help` (and every parser) stays light: the cell, the configuration,
    the renderer and the plotting libraries load with the command that uses them."""
    code = (
        "import sys; from app.cli import build_parser; build_parser(); "
        "heavy = ('open3d', 'matplotlib', 'pinocchio', 'pydantic', 'cv2', 'ruckig',"
        " 'app.runner', 'app.config', 'behaviours', 'perception', 'scipy', 'hdbscan');"
        "print(sorted(m for m in heavy if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
