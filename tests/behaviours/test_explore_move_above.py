"""MoveAbove on the fake cell: straight up after a touch, and (visual_clearance) no touch
on top of what the camera sees standing."""

from __future__ import annotations

import numpy as np
import py_trees
from fakecell import PLANE, arc_param, centerline, setup_scene
from py_trees.common import Access, Status

from behaviours.state import endpoint_tasks
from trees.runner import run_tree

GAP = (0.05, 0.10)  # arc (m) of the fake cable hidden from the camera


def _explore_gap(tmp_path, standing: np.ndarray, height_m: float, **params):
    """Explore the two ends facing the gap, with ``standing`` (N, 2) world xy seen standing
    ``height_m`` above the support; (recorder, motion)."""
    py_trees.blackboard.Blackboard.clear()
    tree, backends, _cable, motion, _t, clock, work, o = setup_scene(
        tmp_path, "default", gap=GAP, safe_height_m=0.012, **params
    )
    pts = np.column_stack([standing, np.full(len(standing), PLANE.point[2] + height_m)])
    work.standing_seen, work.standing_heights = pts, np.full(len(pts), height_m)
    bb = py_trees.blackboard.Client(name="test-clearance")
    bb.register_key("/endpoints", access=Access.WRITE)
    ends = set(o.gaps[0].endpoints)
    bb.set("/endpoints", [t for t in endpoint_tasks(work, o) if t.index in ends])
    assert run_tree(tree, clock, 0.01, max_ticks=20000) == Status.SUCCESS
    return backends.recorder, motion


def _box_over_the_gap(size_m: float = 0.006) -> np.ndarray:
    """A box's top (xy grid) over the middle of the gap, 12 mm across."""
    mid = arc_param(centerline(), 0.075, 0.075)[0]
    g = np.arange(-size_m, size_m + 1e-9, 0.002)
    return np.array([mid + [dx, dy] for dx in g for dy in g])


def _lowest_pass_over(motion, xy: np.ndarray, radius_m: float) -> float:
    """The lowest pad height over the plane of any commanded pose within ``radius_m`` of xy."""
    zs = [
        T[2, 3] - PLANE.point[2]
        for _kind, T in motion.calls
        if np.min(np.linalg.norm(xy - T[:2, 3], axis=1)) <= radius_m
    ]
    return min(zs) if zs else np.inf


def test_no_touch_on_top_of_what_the_camera_sees_standing(tmp_path):
    box = _box_over_the_gap()
    rec, motion = _explore_gap(tmp_path, box, 0.030, enabled_ideas=("visual_clearance",))
    refused = [e for e in rec.kinds("skip_point") if "camera sees standing 30 mm" in e["reason"]]
    assert refused  # the steps over the box were refused before anything moved
    # no pose of the pad within the clearance radius of the box came below its top
    assert _lowest_pass_over(motion, box, 0.013) > 0.030
    # the ends beside the box are still explored: the walks felt the cable up to it
    assert len(rec.kinds("explore_end")) == 2
    # off (the default), the walk steps onto the box's place (here the fake cell has no box)
    rec_off, motion_off = _explore_gap(tmp_path, box, 0.030)
    assert not [e for e in rec_off.kinds("skip_point") if "camera sees" in e["reason"]]
    assert _lowest_pass_over(motion_off, box, 0.013) < 0.030


def test_an_endpoints_first_move_comes_over_the_tallest_thing_seen(tmp_path):
    far = np.array([[0.9, 0.3]])  # far from the cable: no point is refused
    on = {"enabled_ideas": ("visual_clearance",)}
    rec, motion = _explore_gap(tmp_path, far, 0.080, **on)
    first = [T for kind, T in motion.calls if kind == "move_linear"][0]
    assert abs(first[2, 3] - PLANE.point[2] - 0.082) < 1e-12  # 80 mm + the 2 mm margin
    assert not rec.kinds("skip_point")
    # lower than the transit height less the margin: the transit height as before
    _rec, motion_low = _explore_gap(tmp_path, far, 0.030, **on)
    first_low = [T for kind, T in motion_low.calls if kind == "move_linear"][0]
    assert abs(first_low[2, 3] - PLANE.point[2] - 0.05) < 1e-12


def test_after_a_touch_the_pad_rises_straight_up_before_it_moves_on(tmp_path):
    rec, motion = _explore_gap(tmp_path, np.zeros((0, 2)), 0.0)
    calls = motion.calls
    descents = [i for i, (kind, _T) in enumerate(calls) if kind == "guarded"]
    assert len(descents) >= 4
    for i in descents[:-1]:
        kind, nxt = calls[i + 1]
        # the move after a descent stays over where the pad went down (the descent's
        # start: the fake pad descends straight), up to the safe height
        assert kind == "move_linear"
        assert np.linalg.norm(nxt[:2, 3] - calls[i][1][:2, 3]) < 1e-9
        assert abs(nxt[2, 3] - PLANE.point[2] - 0.012) < 1e-9
