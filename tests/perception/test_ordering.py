"""Endpoint detection by sorting (paper and default modes), with property tests."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.cloud import merge_close_points
from perception.ordering import OrderingParams, detect_endpoints, ordering_from_segments
from perception.pipeline import VisualParams


def smooth_curve(
    length_m: float, amplitudes: list[float], phases: list[float], heading0: float, spacing_m: float
) -> np.ndarray:
    """A planar curve (z = 0) whose heading stays within ±60° of ``heading0``
    (so it never comes back on itself), sampled every ``spacing_m``."""
    s = np.arange(0.0, length_m + 1e-9, spacing_m)
    theta = np.full_like(s, heading0)
    for k, (a, ph) in enumerate(zip(amplitudes, phases, strict=True), start=1):
        theta += a * np.sin(k * np.pi * s / length_m + ph)
    theta = heading0 + np.clip(theta - heading0, -np.pi / 3, np.pi / 3)
    xy = np.cumsum(np.column_stack([np.cos(theta), np.sin(theta)]) * spacing_m, axis=0)
    return np.column_stack([xy, np.zeros(len(s))])


def _ends_match(found: np.ndarray, true: np.ndarray, tol: float) -> bool:
    d1 = np.linalg.norm(found - true, axis=1).max()
    d2 = np.linalg.norm(found[::-1] - true, axis=1).max()
    return min(d1, d2) <= tol


@settings(max_examples=50, deadline=None)
@given(
    length=st.floats(0.15, 0.6),
    amps=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
    phases=st.lists(st.floats(0, 2 * np.pi), min_size=3, max_size=3),
    heading=st.floats(-np.pi, np.pi),
    noise=st.floats(0.0, 0.001),
    seed=st.integers(0, 10**6),
)
def test_default_sort_returns_one_ordered_curve_with_its_true_ends(
    length, amps, phases, heading, noise, seed
):
    rng = np.random.default_rng(seed)
    curve = smooth_curve(length, amps, phases, heading, 0.01)
    pts = curve + np.column_stack([rng.normal(0, noise, (len(curve), 2)), np.zeros(len(curve))])
    perm = rng.permutation(len(pts))
    o = detect_endpoints(pts[perm], "default")
    assert len(o.chains) == 1 and len(o.segments) == 1, [len(s) for s in o.segments]
    seg = o.segments[0]
    assert seg.shape[0] == len(pts)
    assert _ends_match(seg[[0, -1]], pts[[0, -1]], 1e-9)
    # ordered: consecutive sorted points are neighbours along the true curve
    idx = np.argsort(perm)  # position in shuffled -> original index
    original = np.array([np.flatnonzero(np.all(pts == p, axis=1))[0] for p in seg])
    assert np.all(np.abs(np.diff(original)) == 1), idx[:0]


def test_default_sort_goes_straight_through_a_crossing():
    # an X: two straight strands crossing at 40 degrees, sampled every 10 mm
    s = np.arange(-0.15, 0.1501, 0.01)
    a = np.column_stack([s, np.zeros_like(s), np.zeros_like(s)])
    ang = np.deg2rad(40)
    b = np.column_stack([s * np.cos(ang), s * np.sin(ang) + 0.0005, np.zeros_like(s)])
    pts = np.vstack([a, b])
    pts = merge_close_points(pts, 0.008)  # as DownsampleAndFilter leaves them
    paper = detect_endpoints(pts, "paper")
    o = detect_endpoints(pts, "default")
    assert len(o.chains) == 2, o.chains
    dir_b = np.array([np.cos(ang), np.sin(ang), 0.0])
    for c in range(2):
        chain = o.chain_points(c)
        d_a = np.abs(chain[:, 1])
        d_b = np.linalg.norm(chain - np.outer(chain @ dir_b, dir_b), axis=1)
        on_a, on_b = np.mean(d_a < 0.002), np.mean(d_b < 0.002)
        # each curve follows one strand through the crossing (the merge moves the two
        # points next to the crossing by ~3 mm) and ends on the strand it started on
        assert max(on_a, on_b) >= 0.9
        strand = d_a if on_a > on_b else d_b
        assert strand[0] < 0.002 and strand[-1] < 0.002
        assert len(chain) >= 27  # of 31 per strand, the crossing points are shared
    assert len(paper.segments) >= 2
    ends = o.endpoints[[i for c in range(2) for i in o.chain_endpoints(c)]]
    true_ends = np.vstack([a[[0, -1]], b[[0, -1]]])
    for e in true_ends:
        assert np.linalg.norm(ends - e, axis=1).min() < 0.011


def test_gap_is_reported_with_facing_directions_and_previous_points():
    t = np.arange(0, 0.4, 0.008)
    curve = np.column_stack([t, 0.03 * np.sin(8 * t), np.zeros_like(t)])
    visible = (t < 0.15) | (t > 0.22)
    for mode in ("paper", "default"):
        o = detect_endpoints(curve[visible], mode)
        assert len(o.segments) == 2 and len(o.chains) == 1 and len(o.gaps) == 1, mode
        g = o.gaps[0]
        assert g.length_m == pytest.approx(np.linalg.norm(curve[18] - curve[28]), abs=0.01)
        chord = g.points[1] - g.points[0]
        assert g.directions[0] @ chord > 0.9 * np.linalg.norm(chord)  # facing each other
        assert g.directions[1] @ -chord > 0.9 * np.linalg.norm(chord)
        ea, eb = g.endpoints
        # the previous point is the sorted point before the endpoint, behind it
        for e in (ea, eb):
            back = o.endpoints[e] - o.previous_points[e]
            assert 0.005 < np.linalg.norm(back) < 0.012
            assert back @ o.directions[e] > 0
        # outer ends point away from the cable
        e0, e1 = o.chain_endpoints(0)
        assert {round(float(o.endpoints[e0][0]), 3), round(float(o.endpoints[e1][0]), 3)} == {
            0.0,
            round(float(t[-1]), 3),
        }


def test_far_apart_segments_are_not_gaps_and_empty_input_is_no_cable():
    a = np.column_stack([np.linspace(0, 0.1, 11), np.zeros(11), np.zeros(11)])
    b = a + [0.0, 0.5, 0.0]
    o = ordering_from_segments([a, b], "default", OrderingParams())
    assert len(o.chains) == 2 and o.gaps == []
    empty = detect_endpoints(np.zeros((0, 3)), "paper")
    assert not empty.found and empty.endpoints.shape == (0, 3)
    with pytest.raises(ValueError, match="mode"):
        detect_endpoints(a, "fancy")
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        detect_endpoints(np.zeros((4, 2)), "paper")


def test_a_gap_round_a_gentle_bend_is_linked_a_tight_one_is_not():
    # a cable bending under a box (random_1016): one end leaves 74 degrees off the
    # chord, the other 58, 76 mm apart: a bend of 42 mm radius (their mean under 70
    # degrees, each under 85)
    p = OrderingParams(
        max_gap_m=0.30, join_gap_m=0.012, max_gap_angle_rad=np.deg2rad(70.0), min_bend_radius_m=0.02
    )

    def piece(end: np.ndarray, out_deg: float) -> np.ndarray:
        d = np.array([np.cos(np.deg2rad(out_deg)), np.sin(np.deg2rad(out_deg)), 0.0])
        return end - np.outer(np.linspace(0.04, 0.0, 9), d)  # ends at ``end``, heading d

    a_end, b_end = np.zeros(3), np.array([0.064, 0.040, 0.0])
    chord = np.rad2deg(np.arctan2(0.040, 0.064))  # 32 degrees
    a = piece(a_end, chord - 74)
    b = piece(b_end, 180 + chord + 58)  # b's end, heading out of b
    o = ordering_from_segments([a, b], "default", p)
    assert len(o.chains) == 1 and len(o.gaps) == 1
    assert o.gaps[0].length_m == pytest.approx(np.linalg.norm(b_end - a_end), abs=1e-9)
    # an end 88 degrees off the chord does not face it, whatever the other does
    c = piece(b_end, 180 + chord + 40)
    o = ordering_from_segments([piece(a_end, chord - 88), c], "default", p)
    assert len(o.chains) == 2 and o.gaps == []
    # the same angles 18 mm apart would need a 10 mm bend (random_1013: two tips in
    # plain view): no gap
    near = b_end * 0.018 / np.linalg.norm(b_end)
    o = ordering_from_segments([a, piece(near, 180 + chord + 58)], "default", p)
    assert len(o.chains) == 2 and o.gaps == []
    # without a bend radius (paper mode's sort) the 76 mm bend is not linked either
    o = ordering_from_segments([a, b], "default", replace(p, min_bend_radius_m=None))
    assert len(o.chains) == 2 and o.gaps == []
    assert VisualParams().paper_ordering.min_bend_radius_m is None


def test_default_joins_side_by_side_ends_and_drops_duplicates():
    # a cable seen in two pieces whose ends overlap by 2 mm, 4 mm apart sideways
    # (either side of another cable passing over it), plus three duplicate points
    a = np.column_stack([np.arange(0.0, 0.1001, 0.005), np.zeros(21), np.zeros(21)])
    b = np.column_stack([np.arange(0.098, 0.2001, 0.005), np.full(21, 0.004), np.zeros(21)])
    dup = a[5:8] + [0.0, 0.002, 0.0]
    o = ordering_from_segments([a, b, dup], "default", OrderingParams(join_gap_m=0.012))
    assert len(o.segments) == 1 and o.gaps == [] and o.dropped_points == 3
    xs = o.segments[0][:, 0]
    assert np.all(np.diff(xs) > 0) or np.all(np.diff(xs) < 0)  # trimmed: no step back
    paper = ordering_from_segments([a, b, dup], "paper")
    assert len(paper.segments) == 3


def test_default_inserts_a_lone_point_into_the_nearest_edge():
    a = np.column_stack([np.arange(0.0, 0.1001, 0.01), np.zeros(11), np.zeros(11)])
    lone = np.array([[0.055, 0.003, 0.0]])
    o = ordering_from_segments([a, lone], "default")
    assert len(o.segments) == 1 and o.dropped_points == 0
    seg = o.segments[0]
    assert len(seg) == 12
    k = int(np.flatnonzero(np.all(np.isclose(seg, lone[0]), axis=1))[0])
    assert {round(seg[k - 1, 0], 3), round(seg[k + 1, 0], 3)} == {0.05, 0.06}
    assert ordering_from_segments([a, lone], "paper").dropped_points == 1
