"""The stop test after a registration probe, and the touch count, on the fake cell."""

from __future__ import annotations

import math

import numpy as np
import py_trees
from fakecell import (
    PLANE,
    TEST_TREE,
    FakeCable,
    FakeHandle,
    arc_param,
    centerline,
    make_cell,
    polyline_distance,
    setup_scene,
)
from py_trees.common import Access, Status

from behaviours.state import CableWork, endpoint_tasks
from perception.ordering import OrderingParams, ordering_from_segments
from robot.interfaces import MotionResult, MotionStatus
from trees.builder import build_tree
from trees.runner import run_tree


def _short_gap_scene(tmp_path, gap: tuple[float, float], **params):
    """The fake cell's cable seen in two segments across ``gap`` (arc, m), kept a gap by the
    ordering (its join of continuing ends below 30 mm turned off)."""
    line = centerline()
    # a safe height of 12 mm (over a crossing of 9 mm): shorter descents, a faster test
    backends, cable, _motion, _tactile, clock = make_cell(
        line, mode="default", safe_height_m=0.012, **params
    )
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
    gap_ends = set(o.gaps[0].endpoints) if o.gaps else set()
    # only the two ends facing the gap are explored (the outer ends' searches cost time)
    bb.set("/endpoints", [t for t in endpoint_tasks(work, o) if t.index in gap_ends])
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
    bb = py_trees.blackboard.Client(name="test-outer-end")
    bb.register_key("/endpoints", access=Access.WRITE)
    outer = int(np.argmax(o.endpoints[:, 0]))  # the end next to the hole (x = 0.5)
    bb.set("/endpoints", [t for t in endpoint_tasks(work, o) if t.index == outer])
    assert run_tree(tree, clock, 0.01, max_ticks=20000) == Status.SUCCESS
    decisions = [t["decision"] for t in backends.recorder.touches]
    assert "none" in decisions  # the pad went down past the cable's end into the hole
    assert work.touches == len(decisions)


def _gap_frame(line: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Point and unit tangent (xy) of the polyline ``line`` at arc ``s``."""
    seg = np.diff(line[:, :2], axis=0)
    u = np.r_[0, np.cumsum(np.linalg.norm(seg, axis=1))]
    p = np.array([np.interp(s, u, line[:, 0]), np.interp(s, u, line[:, 1])])
    k = min(int(np.searchsorted(u, s)), len(seg)) - 1
    return p, seg[k] / np.linalg.norm(seg[k])


class _CrossedCable(FakeCable):
    """The fake cable with another cable (radius ``upper_r``) lying across it at ``mid``."""

    def __init__(self, line_xy, mid, tangent, upper_r=0.0025, **kw):
        super().__init__(line_xy, **kw)
        self.mid, self.along, self.upper_r = mid, np.array([-tangent[1], tangent[0]]), upper_r

    def surface_height(self, xy):
        rel = np.asarray(xy)[:2] - self.mid
        d = float(np.linalg.norm(rel - (rel @ self.along) * self.along))
        r = self.upper_r
        if d < r:  # the upper cable: over the lower one here
            return 2 * self.radius + r + np.sqrt(r * r - d * d)
        return super().surface_height(xy)


class _CutCable(FakeCable):
    """The fake cable, cut over the arc ``(s0, s1)``: two cable ends facing each other."""

    def __init__(self, line_xy, s0, s1, **kw):
        super().__init__(line_xy, **kw)
        seg = np.diff(self.line[:, :2], axis=0)
        u = np.r_[0, np.cumsum(np.linalg.norm(seg, axis=1))]
        near = 0.04  # only the cable this near the cut can be under the pad of a gap walk
        self.pieces = [
            self.line[(u <= s0) & (u >= s0 - near)],
            self.line[(u >= s1) & (u <= s1 + near)],
        ]

        a = np.vstack([p[:-1, :2] for p in self.pieces])  # the segments of both pieces
        self.seg_a, self.seg_ab = a, np.vstack([np.diff(p[:, :2], axis=0) for p in self.pieces])

    def surface_height(self, xy):
        rel = np.asarray(xy)[:2] - self.seg_a
        ab = self.seg_ab
        t = np.clip(np.einsum("ij,ij->i", rel, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
        d = float(np.min(np.linalg.norm(rel - t[:, None] * ab, axis=1)))
        r = self.radius
        return r + np.sqrt(r * r - d * d) if d < r else 0.0


def _with_world(tmp_path, gap, world_of, **params):
    tree, backends, cable, clock, work, o = _short_gap_scene(tmp_path, gap, **params)
    world = world_of(cable)
    backends.motion.cable = backends.tactile.cable = world
    return tree, backends, clock, work, o


def test_a_short_gap_under_a_crossing_cable_is_stepped_over_and_closed(tmp_path):
    """Vision lost the cable for 12 mm under another one: the first step into the gap meets
    a contact as high as two cables (a crossing), steps over it and reaches the other end."""
    py_trees.blackboard.Blackboard.clear()
    gap = (0.05, 0.062)

    def crossed(c):
        mid, tan = _gap_frame(c.line, 0.5 * sum(gap))
        return _CrossedCable(c.line[:, :2], mid, tan, radius=c.radius, plane_z=c.plane_z)

    tree, backends, clock, work, o = _with_world(tmp_path, gap, crossed)
    gap_a, gap_b = o.gaps[0].endpoints
    assert run_tree(tree, clock, 0.01, max_ticks=20000) == Status.SUCCESS
    ends = _ends(backends)
    assert ends[gap_a]["reason"] == f"reached endpoint {gap_b}"
    assert ends[gap_a]["steps"] <= 3  # the probe, (a flat top: plane,) a step over it
    assert [e["endpoint"] for e in backends.recorder.kinds("crossing")] == [gap_a]


def test_a_short_gap_where_the_cable_does_not_go_on_is_refused(tmp_path):
    """Two cable ends 12 mm apart, vision linked them: touch feels no cable between them, so
    both walks end as true ends and no walk reaches the other end (it used to close untouched)."""
    py_trees.blackboard.Blackboard.clear()
    gap = (0.05, 0.062)
    tree, backends, clock, work, o = _with_world(
        tmp_path,
        gap,
        lambda c: _CutCable(c.line[:, :2], *gap, radius=c.radius, plane_z=c.plane_z),
        rotation_cone=math.radians(30.0),  # 4 rotations a side, not 8: a faster test
    )
    gap_a, gap_b = o.gaps[0].endpoints
    assert run_tree(tree, clock, 0.01, max_ticks=20000) == Status.SUCCESS
    ends = _ends(backends)
    assert ends[gap_a]["reason"].startswith("true end"), ends[gap_a]
    assert ends[gap_b]["reason"].startswith("true end"), ends[gap_b]
    assert all(w[1] is None for w in work.walks)


def _wrist_limited(tmp_path, **params):
    """The fake cell whose arm cannot reach a pose with the pad's y axis toward +x (a wrist
    limit); only the two ends facing the gap are explored."""
    py_trees.blackboard.Blackboard.clear()
    tree, backends, cable, motion, _t, clock, work, o = setup_scene(
        tmp_path, "default", safe_height_m=0.008, **params
    )
    go = motion._go

    def limited(kind, target):
        T = np.asarray(target, dtype=float)
        if T[0, 1] > 0.3:  # world x of the pad's y axis
            return FakeHandle(clock, clock.now(), MotionResult(MotionStatus.UNREACHABLE, "joint 7"))
        return go(kind, target)

    motion._go = limited
    bb = py_trees.blackboard.Client(name="test-gap-ends")
    bb.register_key("/endpoints", access=Access.WRITE)
    gap = set(o.gaps[0].endpoints)
    bb.set("/endpoints", [t for t in endpoint_tasks(work, o) if t.index in gap])
    assert run_tree(tree, clock, 0.01, max_ticks=20000) == Status.SUCCESS
    return backends, work, o


def test_an_unreachable_pose_is_tried_with_the_pad_turned_half_round(tmp_path):
    backends, work, o = _wrist_limited(tmp_path)
    gap_a, gap_b = o.gaps[0].endpoints
    assert backends.recorder.kinds("pad_flip")  # the walk toward +x needed the half turn
    assert not backends.recorder.kinds("skip_point")
    assert _ends(backends)[gap_a]["reason"] in (
        f"reached endpoint {gap_b}",
        "joined a seen segment",
    )
    felt = work.tactile_array()
    assert len(felt) >= 3  # the 50 mm gap felt at Δy = 10 mm
    backends_off, work_off, _ = _wrist_limited(tmp_path, disabled_ideas=("pad_flip",))
    assert backends_off.recorder.kinds("skip_point") and not backends_off.recorder.kinds("pad_flip")
