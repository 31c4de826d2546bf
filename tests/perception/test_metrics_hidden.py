"""Completeness of hidden parts split by what a pad could reach (feelable / solid)."""

from __future__ import annotations

import numpy as np
import pytest

from perception.metrics import curve_errors, evaluate_reconstruction

X = np.arange(0.0, 0.3005, 0.001)  # a straight 30 cm cable sampled every mm
TRUTH = np.column_stack([X, np.zeros_like(X), np.zeros_like(X)])
FEELABLE = (X >= 0.10) & (X < 0.16)  # hidden under a see-through sheet
SOLID = (X >= 0.20) & (X < 0.24)  # hidden under a solid block
HIDDEN = FEELABLE | SOLID
# the model follows the cable except across the block, where it detours 2 cm aside
DETOUR = np.array(
    [[0.0, 0, 0], [0.20, 0, 0], [0.20, 0.02, 0], [0.24, 0.02, 0], [0.24, 0, 0], [0.30, 0, 0]]
)


def test_feelable_and_solid_completeness_of_one_cable():
    e = curve_errors(DETOUR, TRUTH, HIDDEN, truth_solid=SOLID)
    # within 3 mm of the detour's legs: the first and last 3 mm of the 40 mm under the block
    assert e["hidden_solid_completeness"] == pytest.approx(6 / 40, abs=0.03)
    assert e["hidden_feelable_completeness"] == pytest.approx(1.0)
    assert e["feelable_completeness"] == pytest.approx(1.0)  # all a camera or a pad reaches
    assert e["completeness"] == pytest.approx((300 - 34) / 300, abs=0.005)
    assert e["hidden_completeness"] == pytest.approx((60 + 6) / 100, abs=0.02)
    assert e["feelable_length_m"] == pytest.approx(0.26, abs=0.002)
    assert e["hidden_solid_length_m"] == pytest.approx(0.04, abs=0.002)


def test_without_solid_flags_everything_is_feelable():
    e = curve_errors(DETOUR, TRUTH, HIDDEN)
    assert e["feelable_completeness"] == pytest.approx(e["completeness"])
    assert e["hidden_feelable_completeness"] == pytest.approx(e["hidden_completeness"])
    assert e["hidden_solid_completeness"] is None


def test_evaluation_aggregates_by_length_and_an_unmatched_cable_counts_zero():
    other = TRUTH[:101] + [0, 0.1, 0]  # a second, 10 cm cable nobody found
    m = evaluate_reconstruction(
        [DETOUR],
        [TRUTH, other],
        truth_hidden=[HIDDEN, np.ones(101, bool)],
        truth_solid=[SOLID, np.zeros(101, bool)],
    )
    assert m["feelable_completeness"] == pytest.approx(0.26 / (0.26 + 0.10), abs=0.01)
    assert m["hidden_feelable_completeness"] == pytest.approx(0.06 / (0.06 + 0.10), abs=0.01)
    assert m["hidden_solid_completeness"] == pytest.approx(6 / 40, abs=0.03)
    assert m["per_cable"][1]["feelable_completeness"] == 0.0
    none = evaluate_reconstruction([], [TRUTH], truth_hidden=[HIDDEN], truth_solid=[SOLID])
    assert none["feelable_completeness"] == 0.0 and none["hidden_solid_completeness"] == 0.0


def test_solid_flags_of_the_wrong_shape_are_refused():
    with pytest.raises(ValueError, match="truth_solid"):
        evaluate_reconstruction([DETOUR], [TRUTH], truth_hidden=[HIDDEN], truth_solid=[])
    with pytest.raises(ValueError, match="hidden/solid flags"):
        evaluate_reconstruction([DETOUR], [TRUTH], truth_hidden=[HIDDEN], truth_solid=[SOLID[:-1]])


@pytest.mark.parametrize("reversed_truth", [False, True])
def test_an_end_under_a_solid_occluder_is_sought_where_the_cable_goes_under(reversed_truth):
    """The last 60 mm lie under a block: no pad or camera finds that end, so the
    feelable topology seeks it where the cable goes under (x = 0.24 m); the strict one
    still wants the true end, 60 mm on."""
    solid = X >= 0.24
    truth, flags = (TRUTH[::-1], solid[::-1]) if reversed_truth else (TRUTH, solid)
    ends = truth[[0, -1]]
    model = TRUTH[X <= 0.2405]  # the whole cable up to where it goes under
    m = evaluate_reconstruction(
        [model], [truth], truth_hidden=[flags], truth_endpoints=[ends], truth_solid=[flags]
    )
    assert not m["topology_ok"] and m["topology_feelable_ok"]
    pc = m["per_cable"][0]
    assert max(pc["end_errors_m"]) == pytest.approx(0.06, abs=0.001)
    assert max(pc["feelable_end_errors_m"]) <= 0.001
    # a model 20 mm short of where the cable goes under is wrong either way
    short = TRUTH[X <= 0.22]
    m = evaluate_reconstruction(
        [short], [truth], truth_hidden=[flags], truth_endpoints=[ends], truth_solid=[flags]
    )
    assert not m["topology_ok"] and not m["topology_feelable_ok"]
    assert max(m["per_cable"][0]["feelable_end_errors_m"]) == pytest.approx(0.02, abs=0.001)


def test_the_feelable_topology_needs_the_right_count_and_no_solid_end_is_the_true_end():
    # nothing under a solid occluder: both figures agree
    m = evaluate_reconstruction([TRUTH], [TRUTH], truth_solid=[np.zeros(len(X), bool)])
    assert m["topology_ok"] and m["topology_feelable_ok"]
    # one model for two cables
    other = TRUTH[:101] + [0, 0.1, 0]
    m = evaluate_reconstruction([TRUTH], [TRUTH, other])
    assert not m["topology_ok"] and not m["topology_feelable_ok"]
    # a cable under a block from end to end keeps its true ends
    m = evaluate_reconstruction([TRUTH[:150]], [TRUTH], truth_solid=[np.ones(len(X), bool)])
    assert not m["topology_feelable_ok"]
    none = evaluate_reconstruction([], [])
    assert none["topology_ok"] and none["topology_feelable_ok"]
