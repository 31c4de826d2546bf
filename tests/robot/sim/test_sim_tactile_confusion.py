"""The t_H test on 1000 random simulated contacts (bench/tactile_confusion.py)."""

import importlib.util
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[3] / "bench" / "tactile_confusion.py"


@pytest.fixture(scope="module")
def confusion():
    spec = importlib.util.spec_from_file_location("tactile_confusion", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


def test_t_h_separates_plane_from_cable_on_1000_contacts(confusion, capsys):
    r = confusion.evaluate(n=1000, seed=0)
    with capsys.disabled():
        print("\n" + confusion.format_report(r))
    m = r["confusion"]
    assert sum(m["plane"].values()) == 500 and sum(m["cable"].values()) == 500
    assert r["accuracy"] >= 0.99
    assert r["indicator_m"]["plane"][2] < r["t_H"] < r["indicator_m"]["cable"][0]
    ce = r["centroid_error_mm"]
    assert ce["inner_max"] <= 1.0  # cable within 8 mm of the pad centre
    assert ce["outer_max"] <= 1.0  # cable over an end row
    assert ce["within_1mm"] == 1.0


def test_shallow_presses_are_where_the_paper_threshold_fails(confusion):
    r = confusion.evaluate(n=200, seed=1, press_m=0.0005)
    assert r["accuracy"] < 0.95  # documents why the map is read at a 2 mm press
    assert r["indicator_m"]["plane"][2] < 0.3 * r["t_H"]


def test_script_exit_status_reflects_the_target(confusion, capsys):
    assert confusion.main(["--n", "100", "--seed", "2"]) == 0
    out = capsys.readouterr().out
    assert "truth \\ decision" in out and "accuracy" in out
    assert confusion.main(["--n", "100", "--press-mm", "0.5"]) == 1
