"""Exploration policies: registered by name, chosen by the mode, each idea an option."""

from __future__ import annotations

import math

import numpy as np
import pytest

from behaviours.backends import IDEAS, ExplorationParams
from behaviours.policy import (
    DefaultPolicy,
    ExplorationPolicy,
    PaperPolicy,
    policy_for,
    policy_names,
    register_policy,
)
from behaviours.state import CableWork, Decision, EndpointTask, ExplorationState
from perception import exploration as geo
from perception.plane import Plane

Z = np.array([0.0, 0.0, 1.0])
PLANE = Plane(point=np.zeros(3), normal=Z)


def _state(
    params: ExplorationParams, contact_height_m: float | None = None, gap: bool = True
) -> ExplorationState:
    cable = CableWork(index=0, radius_m=0.002)
    h = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.02, 0.0, 0.0]])
    target = np.array([0.06, 0.0, 0.0]) if gap else None
    task = EndpointTask(
        cable=cable,
        index=1,
        point=h[-1],
        previous_point=h[-2],
        history=h,
        target=target,
        target_tangent=np.array([1.0, 0, 0]) if gap else None,
    )
    R = geo.orientation_from(Z, h[-2], h[-1])
    search = policy_for(params).search(task, R)
    st = ExplorationState(
        task=task,
        plane=PLANE,
        schedule=search.schedule,
        R_d=R,
        last_point=h[-1].copy(),
        history=list(h),
        target=search.target,
        target_tangent=search.target_tangent,
    )
    st.target_point = np.array([0.03, 0.0, 0.0])
    if contact_height_m is not None:
        st.contact_pose = np.eye(4)
        st.contact_pose[:3, 3] = [0.03, 0.0, contact_height_m]
    return st


def test_the_mode_chooses_the_registered_policy():
    assert set(policy_names()) >= {"paper", "default"}
    assert type(policy_for(ExplorationParams(mode="paper"))) is PaperPolicy
    assert type(policy_for(ExplorationParams())) is DefaultPolicy
    assert policy_for(ExplorationParams()) is policy_for(ExplorationParams())  # cached


def test_a_new_policy_registers_by_name_and_a_name_is_taken_once():
    @register_policy("test-greedy")
    class Greedy(ExplorationPolicy):
        pass

    assert "test-greedy" in policy_names() and Greedy.name == "test-greedy"
    with pytest.raises(ValueError, match="already registered"):
        register_policy("paper")(Greedy)


def test_paper_uses_no_idea_and_descends_in_delta_z_steps():
    paper = policy_for(ExplorationParams(mode="paper"))
    assert not any(paper.uses(i) for i in IDEAS)
    d = paper.descent()
    assert not d.guarded
    assert d.max_travel_m == pytest.approx(0.02 + 0.003)  # safe height + depth below plane
    assert paper.search(_state(ExplorationParams()).task, np.eye(3)).schedule.mode == "paper"


def test_every_default_idea_is_an_option_an_ablation_switches_off():
    full = policy_for(ExplorationParams())
    assert full.ideas == frozenset(IDEAS) - {"firm_press", "visual_clearance"}
    assert full.descent().guarded
    off = policy_for(ExplorationParams(disabled_ideas=("guarded_descent", "averaged_map")))
    assert not off.descent().guarded and not off.averages_map
    firm = policy_for(ExplorationParams(enabled_ideas=("firm_press",)))
    assert firm.descent().touch_threshold_m == pytest.approx(0.001)  # press_depth_m


def test_end_cone_narrows_the_search_only_at_a_likely_true_end():
    params = ExplorationParams()
    at_gap = _state(params, gap=True)
    at_end = _state(params, gap=False)
    at_gap.task.cable.partner.update({1: 2, 2: 1})
    policy = policy_for(params)
    assert policy.search(at_gap.task, np.eye(3)).schedule.cone == pytest.approx(math.radians(60))
    assert policy.search(at_end.task, np.eye(3)).schedule.cone == pytest.approx(math.radians(30))


def test_height_check_tells_the_cable_from_an_obstacle_and_a_crossing():
    params = ExplorationParams()
    policy = policy_for(params)
    r, margin = 0.002, params.obstacle_margin_m
    on_cable = _state(params, contact_height_m=2 * r - 0.0005)
    assert policy.classify(on_cable, 0.01).decision == Decision.CABLE
    box = _state(params, contact_height_m=4 * r + margin + 0.002)
    verdict = policy.classify(box, 0.01)
    assert verdict.decision == Decision.PLANE and verdict.event["kind"] == "obstacle"
    assert verdict.event["limit_m"] == pytest.approx(2 * r + margin)
    # as low as the support (the indicator over t_H from its texture): not a cable
    flat = _state(params, contact_height_m=0.4 * r)
    verdict = policy.classify(flat, 0.01)
    assert verdict.decision == Decision.PLANE and verdict.event["kind"] == "support"
    assert policy.classify(_state(params, contact_height_m=0.6 * r), 0.01).decision == (
        Decision.CABLE
    )
    # as high as two cables, on a walk across a gap that has felt its cable: a crossing
    over = _state(params, contact_height_m=3 * r + margin)
    over.task.cable.partner.update({1: 2, 2: 1})
    over.added.append(np.array([0.03, 0.0, 0.0]))
    assert policy.classify(over, 0.01).decision == Decision.CROSSING
    # the paper's rule has no height check: indicator only
    paper = policy_for(ExplorationParams(mode="paper"))
    assert paper.classify(box, 0.01).decision == Decision.CABLE
    assert paper.classify(box, 0.0001).decision == Decision.PLANE
    # the tuning is the configuration's: a larger obstacle height lets the box count
    tall = policy_for(ExplorationParams(obstacle_height_radii=20.0, crossing_height_radii=21.0))
    assert tall.classify(box, 0.01).decision == Decision.CABLE


def test_next_heading_follows_the_curve_or_the_last_two_points():
    params = ExplorationParams()
    st = _state(params, gap=False)
    p_new = np.array([0.03, 0.003, 0.0])
    paper = policy_for(ExplorationParams(mode="paper")).next_heading(st, p_new)
    assert np.allclose(paper[:, 1], (p_new - st.last_point) / np.linalg.norm(p_new - st.last_point))
    predicted = policy_for(params).next_heading(st, p_new)
    assert np.allclose(predicted[:, 2], Z)
    # predicted turns on by the mean turn of the curve: more than the last chord
    assert predicted[1, 1] > paper[1, 1]


def test_directed_stop_ignores_endpoints_the_walk_passes_across():
    params = ExplorationParams()
    st = _state(params)
    from perception.ordering import ordering_from_segments

    segs = [
        np.column_stack([np.arange(0, 0.03, 0.005), np.zeros(6), np.zeros(6)]),
        np.column_stack([np.full(6, 0.05), np.arange(-0.03, 0.0, 0.005), np.zeros(6)]),
    ]
    st.task.cable.ordering = ordering_from_segments(segs, "default", normal=Z)
    dirs = st.task.cable.ordering.directions
    exclude = policy_for(params).stop_exclusions(st)  # heading +x
    assert st.task.index in exclude
    for e, d in enumerate(dirs):
        assert (e in exclude) == (float(np.asarray(d) @ [1.0, 0, 0]) > -0.5)
    assert policy_for(ExplorationParams(mode="paper")).stop_exclusions(st) == [st.task.index]


def test_other_cable_refuses_a_contact_on_another_cables_seen_body():
    params = ExplorationParams()
    policy = policy_for(params)
    r = 0.002
    st = _state(params, contact_height_m=2 * r - 0.0005, gap=False)
    # the cable across the pad's middle rows: felt at the pad's centre
    st.tactile_map = np.array([[0, 0], [1, 1], [3, 3], [3, 3], [1, 1], [0, 0]]) * 1e-3
    assert policy.classify(st, 0.01).decision == Decision.CABLE  # nobody else seen
    # another cluster's seen body runs across the felt point (x = 0.03): that cable
    across = np.column_stack([np.full(41, 0.03), np.linspace(-0.02, 0.02, 41), np.full(41, 2 * r)])
    st.task.cable.others_seen = across
    verdict = policy.classify(st, 0.01)
    assert verdict.decision == Decision.PLANE and verdict.event["kind"] == "other_cable"
    assert verdict.event["distance_m"] < 1e-6
    # two radii to the side (cables side by side): still this cable
    st.task.cable.others_seen = across + [2 * r, 0.0, 0.0]
    assert policy.classify(st, 0.01).decision == Decision.CABLE
    # the threshold is the configuration's, in this cable's radii
    wide = policy_for(ExplorationParams(other_cable_near_radii=2.5))
    assert wide.classify(st, 0.01).decision == Decision.PLANE
    # switched off (the ablation) or the paper's rule: the cable
    st.task.cable.others_seen = across
    off = policy_for(ExplorationParams(disabled_ideas=("other_cable",)))
    assert off.classify(st, 0.01).decision == Decision.CABLE
    assert policy_for(ExplorationParams(mode="paper")).classify(st, 0.01).decision == Decision.CABLE
    # a contact higher than one cable on the support is the height checks' (an obstacle here)
    high = _state(params, contact_height_m=4 * r + params.obstacle_margin_m + 0.002, gap=False)
    high.tactile_map, high.task.cable.others_seen = st.tactile_map, across
    assert policy.classify(high, 0.01).event["kind"] == "obstacle"
