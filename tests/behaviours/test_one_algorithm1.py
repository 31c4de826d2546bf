"""One Algorithm 1: the tree's vision leaves and ``perceive``'s pipeline give the same points.

Both run on the same render of ``cs1_occluded`` (a cable crossing itself under
a cloth sheet, connectors at both ends): the leaves from ``AcquireImage`` to
``DetectEndpoints`` (the first half of ``reconstruct_cables.xml``) through the
tree builder, and :func:`perception.pipeline.run_visual_pipeline`. Every
cluster's ordered points (P_sorted), endpoints and per-stage clouds must be
identical, in both modes.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import py_trees
import pytest

from behaviours.backends import Backends, ExplorationParams
from behaviours.vision import visual_params
from perception.cloud import arc_length
from perception.pipeline import run_visual_pipeline
from robot.interfaces import RGBDFrame
from robot.sim.renderer import Renderer
from robot.sim.scene import load_scene
from robot.sim.world import World
from trees.builder import build_tree
from trees.runner import run_tree

VISION_TREE = """<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="Vision">
  <BehaviorTree ID="Vision">
    <Sequence name="Vision">
      <AcquireImage name="AcquireImage" frame="{frame}"/>
      <Segment name="Segment" frame="{frame}" segmentation="{segmentation}"/>
      <ProcessMasks name="ProcessMasks" segmentation="{segmentation}"
                    support_mask="{support_mask}" cable_mask="{cable_mask}"/>
      <FitPlane name="FitPlane" frame="{frame}" support_mask="{support_mask}" plane="{plane}"/>
      <ClusterCables name="ClusterCables" frame="{frame}" cable_mask="{cable_mask}"
                     plane="{plane}" cables="{cables}"/>
      <ForEachItem name="ForEachCable" items="{cables}" item="{cable}">
        <Sequence name="Cable">
          <Skeletonize name="Skeletonize" cable="{cable}"/>
          <ToPointCloud name="ToPointCloud" cable="{cable}" frame="{frame}" plane="{plane}"/>
          <DownsampleAndFilter name="DownsampleAndFilter" cable="{cable}"/>
          <ProjectOnPlane name="ProjectOnPlane" cable="{cable}" plane="{plane}"/>
          <DetectEndpoints name="DetectEndpoints" cable="{cable}" plane="{plane}"
                           endpoints="{endpoints}"/>
        </Sequence>
      </ForEachItem>
    </Sequence>
  </BehaviorTree>
</root>
"""


class FrameCamera:
    """A camera that returns one fixed capture."""

    def __init__(self, frame: RGBDFrame) -> None:
        self.frame = frame

    def capture(self) -> RGBDFrame:
        return self.frame


@cache
def cs1_occluded_frame() -> RGBDFrame:
    scene = load_scene("cs1_occluded")
    renderer = Renderer(World.from_scene(scene))
    pose = scene.camera.world_T_camera
    r = renderer.render(pose() if callable(pose) else pose)
    return RGBDFrame(r.rgb, r.depth_m, r.K, r.world_T_camera, 0.0)


def run_vision_tree(xml: str, frame: RGBDFrame, params: ExplorationParams, tmp_path) -> None:
    """Build ``xml`` with a camera returning ``frame`` and no arm or pad, run it to SUCCESS;
    its outputs are on the blackboard."""
    from robot.clock import VirtualClock

    path = tmp_path / "vision.xml"
    path.write_text(xml)
    py_trees.blackboard.Blackboard.clear()
    backends = Backends(
        camera=FrameCamera(frame),
        motion=None,
        tactile=None,  # type: ignore[arg-type]
        clock=VirtualClock(),
        params=params,
    )
    tree = build_tree(path, backends)
    status = run_tree(tree, backends.clock, tick_period_s=0.02, max_ticks=200)
    assert status == py_trees.common.Status.SUCCESS


def run_vision_leaves(frame: RGBDFrame, mode: str, tmp_path) -> tuple[list, object]:
    run_vision_tree(VISION_TREE, frame, ExplorationParams(mode=mode), tmp_path)
    bb = py_trees.blackboard.Blackboard
    return bb.get("/cables"), bb.get("/plane")


@pytest.mark.parametrize("mode", ["default", "paper"])
def test_tree_leaves_and_pipeline_give_identical_ordered_points(mode, tmp_path):
    frame = cs1_occluded_frame()
    cables, plane = run_vision_leaves(frame, mode, tmp_path)
    res = run_visual_pipeline(
        frame.rgb,
        frame.depth_m,
        frame.K,
        frame.camera_pose,
        visual_params(ExplorationParams(mode=mode)),
    )
    np.testing.assert_array_equal(plane.normal, res.plane.normal)
    np.testing.assert_array_equal(plane.point, res.plane.point)
    assert len(cables) == len(res.cluster_results) >= 1
    for c, cr in zip(cables, res.cluster_results, strict=True):
        np.testing.assert_array_equal(c.mask, cr.mask)
        assert c.radius_m == cr.radius_m
        np.testing.assert_array_equal(c.skeleton_points, cr.points_skeleton)
        np.testing.assert_array_equal(c.down_points, cr.points_down)
        np.testing.assert_array_equal(c.proj_points, cr.points_proj)
        np.testing.assert_array_equal(c.sorted_points, cr.ordering.sorted_points)
        np.testing.assert_array_equal(c.endpoints, cr.ordering.endpoints)
        assert len(c.segments) == len(cr.ordering.segments)
    # and the stages did their job: one cable, 33 cm of it seen in pieces around the cloth
    # (default; the paper's voxel sort splits it and loses more at the crossing)
    assert len(cables) == 1
    seen_m = sum(float(arc_length(s)[-1]) for s in cables[0].segments)
    assert seen_m > (0.30 if mode == "default" else 0.25)
