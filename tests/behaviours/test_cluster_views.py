"""What ClusterCables hands the exploration about the rest of the scene, on cs2_occluded:
each cable's view of the other cables (other_cable) and of what stands on the support
(visual_clearance: the red block, 7 mm raised, 30 mm tall)."""

from __future__ import annotations

import numpy as np
import py_trees
from test_one_algorithm1 import VISION_TREE, run_vision_tree

from behaviours.backends import ExplorationParams
from robot.interfaces import RGBDFrame
from robot.sim.renderer import Renderer
from robot.sim.scene import load_scene
from robot.sim.world import World

# the vision leaves of test_one_algorithm1's tree, up to ClusterCables
TREE = VISION_TREE.split("      <ForEachItem")[0] + "    </Sequence>\n  </BehaviorTree>\n</root>\n"


def _clusters(tmp_path, **params) -> tuple[list, RGBDFrame]:
    scene = load_scene("cs2_occluded")
    pose = scene.camera.world_T_camera
    r = Renderer(World.from_scene(scene)).render(pose() if callable(pose) else pose)
    frame = RGBDFrame(r.rgb, r.depth_m, r.K, r.world_T_camera, 0.0)
    run_vision_tree(TREE, frame, ExplorationParams(**params), tmp_path)
    return py_trees.blackboard.Blackboard.get("/cables"), frame


def _pixels(frame: RGBDFrame, pts: np.ndarray) -> np.ndarray:
    T = np.linalg.inv(frame.camera_pose)
    cam = pts @ T[:3, :3].T + T[:3, 3]
    uv = cam @ np.asarray(frame.K, float).T
    return np.round(uv[:, :2] / uv[:, 2:]).astype(int)


def test_each_cable_sees_the_others_and_what_stands_on_the_support(tmp_path):
    cables, frame = _clusters(tmp_path, enabled_ideas=("visual_clearance",))
    assert len(cables) == 2
    for me, other in ((cables[0], cables[1]), (cables[1], cables[0])):
        assert len(me.others_seen) > 500
        uv = _pixels(frame, me.others_seen)
        assert other.mask[uv[:, 1], uv[:, 0]].mean() > 0.99  # the other cable's own pixels
        assert not me.mask[uv[:, 1], uv[:, 0]].any()
    # the block's top: 7 mm raised + 30 mm, seen by the camera; nothing else that high
    standing, heights = cables[0].standing_seen, cables[0].standing_heights
    assert len(standing) > 200 and len(heights) == len(standing)
    assert abs(float(np.median(heights)) - 0.037) < 0.002
    assert heights.min() > 0.015 and heights.max() < 0.040
    assert cables[1].standing_seen is standing  # one view of the scene for every cable


def test_the_views_are_not_made_when_their_ideas_are_off(tmp_path):
    cables, _ = _clusters(tmp_path)  # visual_clearance is off by default
    assert all(len(c.others_seen) > 0 and len(c.standing_seen) == 0 for c in cables)
    cables, _ = _clusters(tmp_path, disabled_ideas=("other_cable",))
    assert all(len(c.others_seen) == 0 and len(c.standing_seen) == 0 for c in cables)
    cables, _ = _clusters(tmp_path, mode="paper")
    assert all(len(c.others_seen) == 0 and len(c.standing_seen) == 0 for c in cables)
