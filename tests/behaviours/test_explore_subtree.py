"""The exploration subtree from XML against the scripted fake cell (a cable on a plane)."""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from fakecell import make_cell, polyline_distance
from py_trees.common import Access, Status

from behaviours.state import CableWork, endpoint_tasks
from perception.ordering import ordering_from_segments
from perception.plane import Plane
from trees.builder import build_tree
from trees.runner import run_tree

PLANE = Plane(np.array([0.42, 0.0, 0.10]), np.array([0.0, 0.0, 1.0]))

TEST_TREE = """<?xml version="1.0"?>
<root BTCPP_format="4" main_tree_to_execute="Test">
  <include path="explore_endpoint.xml"/>
  <BehaviorTree ID="Test" touch_attempts="3">
    <ForEachItem name="ForEachEndpoint" items="{endpoints}" item="{endpoint}">
      <SubTree ID="ExploreEndpoint" name="Explore" endpoint="{endpoint}" plane="{plane}"
               touch_attempts="{touch_attempts}"/>
    </ForEachItem>
  </BehaviorTree>
</root>
"""


def centerline(n: int = 400) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return np.column_stack([0.35 + 0.15 * s, 0.04 * np.sin(np.pi * s)])


def arc_param(points_xy: np.ndarray, s0: float, s1: float, step: float = 0.005) -> np.ndarray:
    seg = np.diff(points_xy, axis=0)
    u = np.r_[0, np.cumsum(np.linalg.norm(seg, axis=1))]
    q = np.arange(s0, s1 + 1e-9, step)
    return np.column_stack([np.interp(q, u, points_xy[:, 0]), np.interp(q, u, points_xy[:, 1])])


def setup_scene(tmp_path, mode="default", gap=(0.05, 0.10), **params):
    line = centerline()
    backends, cable, motion, tactile, clock = make_cell(line, mode=mode, **params)
    z = PLANE.point[2] + (cable.radius if mode == "default" else 0.0)
    total = float(np.sum(np.linalg.norm(np.diff(line, axis=0), axis=1)))
    segs = [arc_param(line, 0.0, gap[0]), arc_param(line, gap[1], total)]
    segs = [np.column_stack([s, np.full(len(s), z)]) for s in segs]
    work = CableWork(index=0, radius_m=cable.radius)
    o = ordering_from_segments(segs, mode, normal=PLANE.normal)
    work.ordering, work.segments, work.endpoints = o, list(o.segments), o.endpoints
    work.sorted_points = o.sorted_points
    tasks = endpoint_tasks(work, o)
    bb = py_trees.blackboard.Client(name="test")
    bb.register_key("/endpoints", access=Access.WRITE)
    bb.register_key("/plane", access=Access.WRITE)
    bb.set("/endpoints", tasks)
    bb.set("/plane", PLANE)
    xml = tmp_path / "test_explore.xml"
    xml.write_text(TEST_TREE)
    tree = build_tree(xml, backends)
    tree.setup()
    return tree, backends, cable, motion, tactile, clock, work, o


@pytest.mark.parametrize("mode", ["default", "paper"])
def test_exploration_bridges_the_gap_and_stops_at_the_other_endpoint(tmp_path, mode):
    tree, backends, cable, motion, tactile, clock, work, o = setup_scene(tmp_path, mode)
    assert len(o.gaps) == 1 and len(o.endpoints) == 4
    status = run_tree(tree, clock, 0.01, max_ticks=20000)
    assert status == Status.SUCCESS
    pts = work.tactile_array()
    # the hidden part is 50 mm long and Δy is 10 mm: at least 3 points felt in it
    assert len(pts) >= 3
    err = [polyline_distance(p[None, :2], cable.line) for p in pts]
    assert max(err) < 1.5e-3, err  # every tactile point on the fake cable (mm level)
    ends = {e["endpoint"]: e["reason"] for e in backends.recorder.kinds("explore_end")}
    gap_a, gap_b = o.gaps[0].endpoints
    # from one side of the gap the exploration reaches the other side ...
    assert ends[gap_a] == f"reached endpoint {gap_b}" or ends[gap_a] == "joined a seen segment"
    # ... which is then no longer an endpoint
    assert "already reached" in ends[gap_b]
    # the outer ends of the cable are true ends (the bounded rotation search found nothing)
    outer = [e for e in range(4) if e not in (gap_a, gap_b)]
    for e in outer:
        assert ends[e].startswith("true end"), ends
    # tactile points fill the gap: none farther than Δy + 3 mm from its neighbours
    chain = np.vstack([o.endpoints[gap_a], pts, o.endpoints[gap_b]])
    assert np.max(np.linalg.norm(np.diff(chain[:, :2], axis=0), axis=1)) < 0.013
    # every touch was recorded with the touches.jsonl schema, pad retracted at the end
    touches = backends.recorder.touches
    assert len(touches) == work.touches >= len(pts)
    assert set(touches[0]) == {"t", "cable", "endpoint", "pad_pose", "tactile_map",
                               "indicator", "decision", "point"}
    assert motion.pose[2, 3] >= PLANE.point[2] + backends.params.safe_height_m - 1e-9
    assert tactile.biases == sum(1 for k, _ in motion.calls if k == "move_to")


def test_default_needs_fewer_touches_than_paper(tmp_path):
    counts = {}
    for mode in ("paper", "default"):
        py_trees.blackboard.Blackboard.clear()
        tree, backends, *_rest, clock, work, _o = setup_scene(tmp_path, mode)
        assert run_tree(tree, clock, 0.01, max_ticks=20000) == Status.SUCCESS
        counts[mode] = (work.touches, clock.now())
    # the outer ends: paper searches ±60° (8 rotations), default ±30° (4) at a likely true end
    assert counts["paper"][0] - counts["default"][0] >= 2 * (8 - 4)
