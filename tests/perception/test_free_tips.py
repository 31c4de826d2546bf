"""A cable's model ends at its cut where the tip lies in plain view, and goes on where it does not.

Rendered by the simulator (ray-cast tubes with flat cut ends, a box over one end), not
drawn around an assumed tip: the skeleton tracer carries a free end on to the mask's tip,
which lies past the cut face, and the model used to overshoot the cut by about a radius.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from perception import pipeline
from perception.free_tips import TipView, tip_is_free
from perception.pipeline import VisualParams, run_visual_pipeline
from perception.plane import Plane
from perception.skeleton import radius_px, skeletonize
from perception.skeleton_graph import trace_skeleton
from robot.sim.ground_truth import compute_ground_truth
from robot.sim.renderer import Renderer
from robot.sim.scene import scene_from_dict
from robot.sim.world import World

RADIUS_M = 0.004
# cs2's black cable (3 mm, curved): the traced skeleton alone ends 3.0-3.2 mm past each cut
CURVED = [[-0.16, -0.06], [-0.08, -0.09], [0.0, -0.05], [0.08, -0.08], [0.16, -0.04]]
STRAIGHT = [[0.03, -0.06], [0.03, 0.0], [0.03, 0.06]]


def _scene(box: bool):
    """Without ``box``: cs2's black cable alone; with it, a straight 4 mm cable along the
    world x with a box over its end at the plane's y = +0.06 (the plane is turned 90°)."""
    spec = {
        "name": "straight_box" if box else "curved",
        "seed": 7,
        "plane": {"center": [0.42, 0.0, 0.1], "rpy_deg": [0.0, 0.0, 90.0], "size": [0.4, 0.3]},
        "cables": [
            {
                "name": "cable0",
                "control_points": STRAIGHT if box else CURVED,
                "radius": RADIUS_M if box else 0.003,
                "color": [22, 22, 24],
            }
        ],
        "camera": {"position": [0.42, 0.0, 0.52], "look_at": [0.42, 0.0, 0.1]},
    }
    if box:
        spec["occluders"] = [
            {"name": "box0", "kind": "box", "center": [0.03, 0.07], "size": [0.05, 0.04, 0.03]}
        ]
    return scene_from_dict(spec, "test")


@cache
def _run(box: bool):
    scene = _scene(box)
    renderer = Renderer(World.from_scene(scene))
    pose = scene.camera.world_T_camera
    pose = pose() if callable(pose) else pose
    frame = renderer.render(pose)
    truth = compute_ground_truth(renderer, pose)
    return (
        frame,
        truth,
        run_visual_pipeline(frame.rgb, frame.depth_m, frame.K, frame.world_T_camera),
    )


def _overshoot_m(points: np.ndarray, centerline: np.ndarray) -> list[float]:
    """For each true end: how far the model's nearest end lies past it along the tip's
    tangent (m; negative: short of it)."""
    out = []
    for tip, before in ((centerline[0], centerline[5]), (centerline[-1], centerline[-6])):
        t = (tip - before) / np.linalg.norm(tip - before)
        end = points[[0, -1]][np.argmin(np.linalg.norm(points[[0, -1]] - tip, axis=1))]
        out.append(float((end - tip) @ t))
    return out


def test_a_cable_in_plain_view_ends_at_its_cuts():
    _, truth, res = _run(False)
    assert len(res.cables) == 1
    over = _overshoot_m(res.cables[0].points, truth.cables[0].centerline)
    # the traced skeleton alone ends 3.0-3.2 mm past each cut (beyond the mask's tip)
    assert all(abs(o) <= 0.0015 for o in over), [f"{o * 1e3:+.1f} mm" for o in over]


def test_an_end_under_a_box_is_left_where_vision_loses_the_cable():
    frame, truth, res = _run(True)
    assert len(res.cables) == 1
    mask = res.cluster_results[0].mask
    skel = skeletonize(mask)
    r = radius_px(mask, skel)
    raw = trace_skeleton(skel, r)
    assert len(raw.chains) == 1
    chain = raw.chains[0]
    plane = res.plane
    radius = res.cluster_results[0].radius_m
    free = [
        tip_is_free(
            chain, s, TipView(frame.depth_m, frame.K, frame.world_T_camera, plane, radius), r
        )
        for s in (True, False)
    ]
    # one end is in plain view, the other goes on under the box
    assert sorted(free) == [False, True]
    tips = pipeline.TipView(frame.depth_m, frame.K, frame.world_T_camera, plane, radius)
    clipped = pipeline.skeleton_trace(mask, skel, VisualParams(), r, tips).chains[0]
    hidden_end = 0 if not free[0] else -1
    free_end = -1 - hidden_end
    assert np.array_equal(clipped[hidden_end], chain[hidden_end])  # left as it is
    cut = np.linalg.norm(clipped[free_end] - chain[free_end])
    assert 2.0 <= cut <= 3.0 * r, f"free tip cut back {cut:.1f} px"
    over = _overshoot_m(res.cables[0].points, truth.cables[0].centerline)
    assert min(abs(o) for o in over) <= 0.0015  # the free end at its cut


@pytest.mark.parametrize("depth_kind", ["none", "border"])
def test_a_tip_without_depth_ahead_or_at_the_border_is_not_free(depth_kind):
    frame, _, res = _run(False)
    mask = res.cluster_results[0].mask
    skel = skeletonize(mask)
    r = radius_px(mask, skel)
    chain = trace_skeleton(skel, r).chains[0]
    depth = frame.depth_m.copy()
    plane: Plane = res.plane
    if depth_kind == "none":
        depth[:] = np.nan  # no depth anywhere: nothing says the tip is free
    else:
        chain = chain - chain[0] + np.array([2.0, 2.0])  # the tip at the image's corner
    free = tip_is_free(chain, True, TipView(depth, frame.K, frame.world_T_camera, plane, 0.003), r)
    assert free is False


def test_cutting_free_tips_never_moves_the_line_between_two_cables(monkeypatch):
    """random_1004: two cables of one colour in one colour cluster, split by their traced
    chains. The split reads the chains as traced: with a free tip cut there, the pixels
    near the other cable's end went to the wrong cable and a model lost 15 mm of it."""
    from perception.cloud import arc_length
    from robot.sim.random_scene import generate

    scene = generate(1004)
    renderer = Renderer(World.from_scene(scene))
    pose = scene.camera.world_T_camera
    pose = pose() if callable(pose) else pose
    frame = renderer.render(pose)

    def split():
        res = run_visual_pipeline(frame.rgb, frame.depth_m, frame.K, frame.world_T_camera)
        return res.clusters.masks, [c.points for c in res.cables]

    masks, points = split()
    monkeypatch.setattr(pipeline, "clip_free_tips", lambda trace, *a, **k: trace)
    masks_uncut, points_uncut = split()
    assert len(masks) == len(masks_uncut) == 2 and len(points) == len(points_uncut)
    assert all(np.array_equal(a, b) for a, b in zip(masks, masks_uncut, strict=True))
    # the cut moves the cables' free ends only, by 1.5 half-widths (under 7 mm) at most
    for a, b in zip(points, points_uncut, strict=True):
        assert abs(arc_length(a)[-1] - arc_length(b)[-1]) <= 2 * 0.007


def test_an_end_under_another_cable_is_not_free():
    """A black cable's end lies under a blue cable laid across it: the chain ends at the
    blue cable's edge, which is no cut; its far end, in the open, is free."""
    scene = scene_from_dict(
        {
            "name": "end_under_cable",
            "seed": 7,
            "plane": {"center": [0.42, 0.0, 0.1], "rpy_deg": [0.0, 0.0, 90.0], "size": [0.4, 0.3]},
            "cables": [
                {
                    "name": "black",
                    "control_points": [[0.03, -0.06], [0.03, 0.0], [0.03, 0.045]],
                    "radius": RADIUS_M,
                    "color": [22, 22, 24],
                },
                {
                    "name": "blue",
                    "control_points": [[-0.05, 0.045], [0.03, 0.045], [0.11, 0.045]],
                    "radius": RADIUS_M,
                    "color": [30, 70, 170],
                },
            ],
            "camera": {"position": [0.42, 0.0, 0.52], "look_at": [0.42, 0.0, 0.1]},
        },
        "test",
    )
    renderer = Renderer(World.from_scene(scene))
    pose = scene.camera.world_T_camera
    pose = pose() if callable(pose) else pose
    frame = renderer.render(pose)
    truth = compute_ground_truth(renderer, pose).cables[0]
    res = run_visual_pipeline(frame.rgb, frame.depth_m, frame.K, frame.world_T_camera)
    black = min(
        res.cluster_results,
        key=lambda c: np.median(
            np.linalg.norm(c.points_proj[:, None] - truth.centerline[None], axis=2).min(1)
        ),
    )
    skel = skeletonize(black.mask)
    r = radius_px(black.mask, skel)
    chain = max(trace_skeleton(skel, r).chains, key=len)
    free = [
        tip_is_free(
            chain, s, TipView(frame.depth_m, frame.K, frame.world_T_camera, res.plane, RADIUS_M), r
        )
        for s in (True, False)
    ]
    # which chain end lies at the open tip (nearest the true end at the plane's v = -0.06)
    ends_w = black.points_skeleton[[0, -1]] if len(black.points_skeleton) else None
    assert ends_w is not None
    open_end = int(np.argmin(np.linalg.norm(ends_w - truth.centerline[0], axis=1)))
    assert sorted(free) == [False, True]
    assert free[open_end] is True
