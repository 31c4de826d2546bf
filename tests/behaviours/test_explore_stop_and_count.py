"""The stop test after a registration probe, and the touch count, on the fake cell."""

from __future__ import annotations

import numpy as np
import py_trees
from fakecell import (
    PLANE,
    TEST_TREE,
    FakeCable,
    arc_param,
    centerline,
    make_cell,
    polyline_distance,
    setup_scene,
)
from py_trees.common import Access, Status

from behaviours.state import CableWork, endpoint_tasks
from perception.ordering import OrderingParams, ordering_from_segments
from trees.builder import build_tree
from trees.runner import run_tree


def _short_gap_scene(tmp_path, gap: tuple[float, float]):
    """The fake cell's cable seen in two segments across ``gap`` (arc, m), kept a gap by the
    ordering (its join of continuing ends below 30 mm turned off)."""
    line = centerline()
    backends, cable, _motion, _tactile, clock = make_cell(line, mode="default")
    z = PLANE.point[2] + cable.radius
    total = float(np.sum(np.linalg.norm(np.diff(line, axis=0), axis=1)))
    segs = [arc_param(line, 0.0, gap[0]), arc_param(line, gap[1], total)]
    segs = [np.column_stack([s, np.full(len(s), z)]) for s in segs]
    o = ordering_from_segments(
        segs, "default", params=OrderingParams(join_gap_m=0.001), normal=PLANE.normal
    )
    work = CableWork(index=0, radius_m=cable.radius)
    work.ordering, work.segments, work.endpoints = o, list(o.segments), o.endpoints
    work.sorted_points = o.sorted_points
    bb = py_trees.blackboard.Client(name="test")
    bb.register_key("/endpoints", access=Access.WRITE)
    bb.register_key("/plane", access=Access.WRITE)
    bb.set("/endpoints", endpoint_tasks(work, o))
    bb.set("/plane", PLANE)
    xml = tmp_path / "test_explore.xml"
    xml.write_text(TEST_TREE)
    tree = build_tree(xml, backends)
    tree.setup()
    return tree, backends, cable, clock, work, o


def _ends(backends) -> dict[int, dict]:
    return {e["endpoint"]: e for e in backends.recorder.kinds("explore_end")}


def test_a_gap_shorter_than_d_min_is_felt_before_it_is_closed(tmp_path):
    """The registration probe is a step that adds no point: the stop test must not take the
    endpoint itself for a felt point and close a 12 mm gap (d_min is 15 mm) untouched."""
    py_trees.blackboard.Blackboard.clear()
    tree, backends, cable, clock, work, o = _short_gap_scene(tmp_path, (0.05, 0.062))
    assert len(o.gaps) == 1 and backends.params.d_min > 0.012
    gap_a, gap_b = o.gaps[0].endpoints
    assert run_tree(tree, clock, 0.01, max_ticks=20000) == Status.SUCCESS
    end = _ends(backends)[gap_a]
    assert end["reason"] == f"reached endpoint {gap_b}"
    walk = [w for w in work.walks if w[0] == gap_a]
    assert len(walk) == 1 and walk[0][1] == gap_b
    felt = np.array(walk[0][2]).reshape(-1, 3)
    assert len(felt) >= 1  # at least one point felt in the gap before it was closed
    assert end["steps"] >= 2  # the probe, then a step into the gap
    assert max(polyline_distance(p[None, :2], cable.line) for p in felt) < 1.5e-3
    touched_gap = [
        t
        for t in backends.recorder.touches
        if t["endpoint"] == gap_a and t["decision"] == "cable" and t is not None
    ]
    assert len(touched_gap) >= 2  # the probe and the felt point in the gap


class _HoleCable(FakeCable):
    """The fake cable, and no support beyond x > ``hole_x``: a descent there meets nothing."""

    hole_x = 0.49

    def surface_height(self, xy):
        return -1.0 if xy[0] > self.hole_x else super().surface_height(xy)


def test_the_tree_counts_every_recorded_touch_also_a_descent_without_contact(tmp_path):
    py_trees.blackboard.Blackboard.clear()
    tree, backends, cable, motion, tactile, clock, work, o = setup_scene(tmp_path, "default")
    hole = _HoleCable(cable.line[:, :2], radius=cable.radius, plane_z=cable.plane_z)
    motion.cable = tactile.cable = hole
    assert run_tree(tree, clock, 0.01, max_ticks=20000) == Status.SUCCESS
    decisions = [t["decision"] for t in backends.recorder.touches]
    assert "none" in decisions  # the pad went down past the cable's end into the hole
    assert work.touches == len(decisions)
