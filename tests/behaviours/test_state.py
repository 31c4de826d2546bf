"""Endpoint tasks, gap re-pairing and splicing the walks into one ordered cable."""

from __future__ import annotations

import numpy as np
import pytest

from behaviours.backends import ExplorationParams
from behaviours.policy import policy_for
from behaviours.state import CableWork, endpoint_tasks, splice_walks
from perception.ordering import ordering_from_segments
from perception.splicing import SpliceTolerances, felt_at_endpoints, repair_partners, trim_end

Z = np.array([0.0, 0.0, 1.0])


def line(x0, x1, y=0.0, step=0.005):
    x = np.arange(x0, x1 + 1e-9, step)
    return np.column_stack([x, np.full(len(x), y), np.zeros(len(x))])


def two_segment_cable():
    segs = [line(0.0, 0.05), line(0.09, 0.15)]
    c = CableWork(index=0)
    o = ordering_from_segments(segs, "default", normal=Z)
    c.ordering, c.segments, c.endpoints = o, list(o.segments), o.endpoints
    return c, o


def test_endpoint_tasks_know_the_previous_point_and_the_other_side_of_the_gap():
    c, o = two_segment_cable()
    tasks = endpoint_tasks(c, o)
    assert len(tasks) == 4 and len(o.gaps) == 1
    a, b = o.gaps[0].endpoints
    assert c.partner == {a: b, b: a}
    ta = tasks[a]
    assert np.allclose(ta.target, o.endpoints[b])
    assert np.allclose(ta.history[-1], ta.point)  # the chain ends at the endpoint
    assert np.linalg.norm(ta.point - ta.previous_point) < 0.02
    # the tangent at the target points on into the far segment
    far = o.segments[b // 2]
    inward = far[1] - far[0] if b % 2 == 0 else far[-2] - far[-1]
    assert ta.target_tangent @ inward > 0
    outer = [t for t in tasks if t.index not in (a, b)]
    assert all(t.target is None for t in outer)


def test_repair_pairs_the_former_partners_of_a_surprising_bridge():
    partner = {1: 2, 2: 1, 3: 4, 4: 3}
    repair_partners(partner, 1, 3)  # 1 was expected to meet 2, but the touches led to 3
    assert partner == {1: 3, 3: 1, 2: 4, 4: 2}
    partner = {1: 2, 2: 1}
    repair_partners(partner, 1, 2)  # the expected bridge: nothing else changes
    assert partner == {1: 2, 2: 1}


def test_splice_follows_the_walks_through_the_gap_and_extends_true_ends():
    c, o = two_segment_cable()
    endpoint_tasks(c, o)
    a, b = o.gaps[0].endpoints
    felt = [np.array([x, 0.0, 0.0]) for x in (0.06, 0.07, 0.08)]
    if o.endpoints[a][0] > o.endpoints[b][0]:
        felt = felt[::-1]
    c.walks = [(a, b, felt)]
    outer = [e for e in range(4) if e not in (a, b)]
    tail_end = max(outer, key=lambda e: o.endpoints[e][0])
    c.walks.append((tail_end, None, [np.array([0.16, 0.0, 0.0])]))
    c.true_ends = {tail_end}
    chain = splice_walks(c)
    x = chain[:, 0]
    assert np.all(np.diff(x) > 0) or np.all(np.diff(x) < 0)  # one monotone pass
    assert len(chain) == sum(len(s) for s in o.segments) + 3 + 1
    assert np.isclose(np.max(x), 0.16)


def test_a_gap_keeps_what_the_walks_into_it_felt_when_they_stopped_short():
    # each side walked into the gap and found "a true end" (under a box, say) before the
    # other side: the felt points are still the cable, between the two segments in order
    c, o = two_segment_cable()
    endpoint_tasks(c, o)
    a, b = o.gaps[0].endpoints
    if o.endpoints[a][0] > o.endpoints[b][0]:
        a, b = b, a  # a: the end at x = 0.05, b: the end at x = 0.09
    c.walks = [
        (a, None, [np.array([0.06, 0.001, 0.0]), np.array([0.065, 0.002, 0.0])]),
        (b, None, [np.array([0.08, 0.001, 0.0])]),
    ]
    c.true_ends = {a, b}
    for bridge in (False, True):
        chain = splice_walks(c, bridge=bridge)
        x = chain[:, 0]
        assert np.all(np.diff(x) > 0) or np.all(np.diff(x) < 0)  # one monotone pass
        for felt in (0.06, 0.065, 0.08):
            assert np.sum(np.isclose(x, felt)) == 1  # each felt point once
        assert np.max(np.diff(np.sort(x))) <= 0.015 + 1e-9  # the gap left is 15 mm, not 40
    # only one side walked: its points, then the bare rest of the gap
    walk_a = c.walks[0]
    c.walks, c.true_ends = [walk_a], {a}
    chain = splice_walks(c)
    assert np.sum(np.isclose(chain[:, 0], 0.065)) == 1
    assert len(chain) == sum(len(s) for s in o.segments) + 2
    # a walk that had turned back (onto another cable, off the cable) when it stopped:
    # the gap stays bare, both sides' points left out
    back = (
        b,
        None,
        [np.array([0.085, 0.0, 0.0]), np.array([0.085, 0.01, 0.0]), np.array([0.095, 0.02, 0.0])],
    )
    c.walks, c.true_ends = [walk_a, back], {a, b}
    chain = splice_walks(c)
    assert len(chain) == sum(len(s) for s in o.segments)
    assert not np.any(np.isclose(chain[:, 0], 0.065))


def test_splice_drops_the_visual_ends_a_walk_crossed():
    c, o = two_segment_cable()
    endpoint_tasks(c, o)
    a, b = o.gaps[0].endpoints
    felt = [np.array([x, 0.0, 0.0]) for x in (0.06, 0.07, 0.08)]
    if o.endpoints[a][0] > o.endpoints[b][0]:
        felt = felt[::-1]
    c.walks = [(a, b, felt)]
    chain = splice_walks(c, bridge=True)
    assert len(chain) == len(splice_walks(c)) - 2  # both endpoints at the gap dropped
    assert not np.any(np.isclose(chain[:, 0], 0.05)) and not np.any(np.isclose(chain[:, 0], 0.09))


def test_splice_refuses_a_graph_that_is_not_one_chain():
    c, o = two_segment_cable()
    endpoint_tasks(c, o)
    c.partner = {}  # nothing joins the two segments
    assert splice_walks(c) is None


def test_a_visual_end_is_cut_back_to_its_felt_point_after_a_walk_else_loses_its_endpoint():
    head = line(0.0, 0.05)
    head[-2:, 1] += 0.004  # the skeleton bends where the occluder cuts the cable
    felt = np.array([0.04, 0.0005, 0.0])
    h = trim_end(head, felt, walked=True)  # a walk felt its way on: its points take over
    assert np.allclose(h[-1], felt) and np.all(np.abs(h[:, 1]) < 0.001)
    # nothing felt past the probe: the seen points up to the gap stay, the bent end goes
    assert np.allclose(trim_end(head, felt), head[:-1])
    assert np.allclose(trim_end(head, None), head)
    assert np.allclose(trim_end(head, None, walked=True), head[:-1])
    far = np.array([0.04, 0.02, 0.0])  # a probe that felt something else: ignored
    assert np.allclose(trim_end(head, far, walked=True), head)
    assert np.allclose(trim_end(head[:3], felt, walked=True), head[:3])
    assert np.allclose(trim_end(head[:3], felt), head[:3])


def test_splice_keeps_the_seen_ends_of_a_gap_nothing_was_felt_in():
    c, o = _gap_cable_with_probes()
    plain, trimmed = splice_walks(c), splice_walks(c, bridge=True)
    assert len(trimmed) == len(plain) - 2  # only the two endpoints at the gap dropped
    x = trimmed[:, 0]
    assert np.all(np.diff(x) > 0) or np.all(np.diff(x) < 0)
    assert np.max(np.abs(trimmed[:, 1])) == 0.0  # no felt point spliced in
    assert np.isclose(np.min(np.abs(x - 0.07)), 0.025)  # seen up to 45 and from 95 mm


def test_splice_cuts_the_seen_end_a_walk_felt_its_way_on_from_back_to_the_probe():
    c, o = _gap_cable_with_probes()
    a, b = o.gaps[0].endpoints
    ea, eb = o.endpoints[a], o.endpoints[b]
    into_a = ea + 0.4 * (eb - ea)  # a walk from a felt the cable 16 mm into the gap
    c.walks, c.true_ends = [(a, None, [into_a])], {a}
    plain, trimmed = splice_walks(c), splice_walks(c, bridge=True)
    # a's end cut back to its probe (the seen points at 40, 45 and 50 mm for the felt one);
    # b's, where nothing was felt, loses only its endpoint
    assert len(trimmed) == len(plain) - 3
    assert np.isclose(np.max(np.abs(trimmed[:, 1])), 0.0003)
    felt_a = c.registration_pairs[0][1] if ea[0] < eb[0] else c.registration_pairs[1][1]
    assert np.any(np.all(np.isclose(trimmed, felt_a), axis=1))
    assert np.any(np.all(np.isclose(trimmed, into_a), axis=1))


def _gap_cable_with_probes(across_m=0.0003):
    """The two-segment cable, a bare gap, one registration probe 12 mm before each end."""
    c, o = two_segment_cable()
    endpoint_tasks(c, o)
    a, b = o.gaps[0].endpoints
    xa, xb = sorted([o.endpoints[a][0], o.endpoints[b][0]])
    c.registration_pairs = [
        (np.array([xa - 0.012, 0, 0]), np.array([xa - 0.012, across_m, 0]), np.array([1.0, 0, 0])),
        (np.array([xb + 0.012, 0, 0]), np.array([xb + 0.012, across_m, 0]), np.array([-1.0, 0, 0])),
    ]
    return c, o


def test_the_tolerances_decide_where_a_visual_end_is_cut():
    head = line(0.0, 0.05)  # 11 points 5 mm apart
    head[-2:, 1] += 0.004  # the bend where the occluder cuts the cable
    felt = np.array([0.04, 0.0005, 0.0])  # 0.5 mm from the seen point at x = 40 mm
    cut = trim_end(head, felt, walked=True)
    assert len(cut) == 9 and np.allclose(cut[-1], felt)  # x = 0 .. 35 mm, then the felt point
    tight = SpliceTolerances(max_off_m=0.0004)
    assert np.allclose(trim_end(head, felt, True, tight), head)
    # only the last 5 mm of arc searched: the bent points are 6.1 mm off, farther than 6 mm
    assert np.allclose(trim_end(head, felt, True, SpliceTolerances(window_m=0.005)), head)
    wider = trim_end(head, felt, True, SpliceTolerances(min_gap_m=0.006))
    assert len(wider) == 8 and np.isclose(wider[-2, 0], 0.03)  # x = 35 mm is 5.02 mm away


def test_a_probe_belongs_to_an_endpoint_only_within_the_tolerances():
    c, o = _gap_cable_with_probes()
    a, b = o.gaps[0].endpoints
    assert set(felt_at_endpoints(o.segments, c.registration_pairs)) == {a, b}
    assert (
        felt_at_endpoints(o.segments, c.registration_pairs, SpliceTolerances(probe_back_m=0.01))
        == {}
    )
    off = [(v + [0, 0.003, 0], f, t) for v, f, t in c.registration_pairs]  # seen 3 mm across
    assert set(felt_at_endpoints(o.segments, off)) == {a, b}
    assert felt_at_endpoints(o.segments, off, SpliceTolerances(probe_near_m=0.002)) == {}


@pytest.mark.parametrize("bad", [0.0, -0.001, 1.5, float("nan"), float("inf"), True, "5 mm"])
def test_splice_tolerances_refuse_what_is_not_a_length(bad):
    with pytest.raises(ValueError, match="SpliceTolerances.window_m must be finite"):
        SpliceTolerances(window_m=bad)


def test_the_policy_splices_with_the_configured_tolerances_and_paper_resorts():
    c, o = _gap_cable_with_probes()
    a, b = o.gaps[0].endpoints
    ea, eb = o.endpoints[a], o.endpoints[b]
    # walks from both sides felt the cable in the gap (10 mm in) and stopped
    c.walks = [(a, None, [ea + 0.25 * (eb - ea)]), (b, None, [eb + 0.25 * (ea - eb)])]
    c.true_ends = {a, b}
    plain = splice_walks(c)
    assert len(policy_for(ExplorationParams()).splice(c)) == len(plain) - 4  # both ends cut
    # the felt points are 2.0 mm from the nearest seen point: within 1 mm nothing is cut
    loose = policy_for(ExplorationParams(splice_max_off_m=0.001)).splice(c)
    assert np.allclose(loose, plain)
    assert policy_for(ExplorationParams(mode="paper")).splice(c) is None
    assert policy_for(ExplorationParams(disabled_ideas=("splice_order",))).splice(c) is None
    assert policy_for(ExplorationParams()).registers_touches
    assert not policy_for(ExplorationParams(mode="paper")).registers_touches
    off = ExplorationParams(disabled_ideas=("touch_registration",))
    assert not policy_for(off).registers_touches


def test_ideas_switch_on_and_off():
    import pytest

    from behaviours.backends import IDEAS, ExplorationParams

    default = ExplorationParams()
    assert all(default.uses(i) for i in IDEAS if i not in ("firm_press", "visual_clearance"))
    for idea in ("firm_press", "visual_clearance"):  # measured not to pay: off unless enabled
        assert not default.uses(idea)
        assert ExplorationParams(enabled_ideas=(idea,)).uses(idea)
    assert not ExplorationParams(disabled_ideas=("prediction",)).uses("prediction")
    assert not any(ExplorationParams(mode="paper").uses(i) for i in IDEAS)
    with pytest.raises(ValueError, match="unknown"):
        ExplorationParams(enabled_ideas=("telepathy",))
