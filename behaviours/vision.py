"""Leaves of the visual part of Algorithm 1: image → masks → plane → clusters.

Thin adapters: each calls the stage function of :mod:`perception.pipeline`
that ``cabletouch perceive`` runs, with :func:`visual_params` (the pipeline's
parameters with the configured mode, d_m and t_P), so the tree and
``perceive`` run one Algorithm 1.
"""

from __future__ import annotations

import dataclasses
import importlib
import typing

import numpy as np
from py_trees.common import Status
from py_trees.ports import PortInformation

from behaviours.base import Leaf
from behaviours.state import CableWork
from perception import deprojection, masks, pipeline
from perception import plane as plane_fit
from robot.interfaces import RGBDFrame

VISUAL = pipeline.VisualParams()  # the visual pipeline's own defaults


def visual_params(params: typing.Any) -> pipeline.VisualParams:
    """The visual pipeline's parameters for a run: its defaults with the configured
    ``mode``, ``d_m`` and ``t_P`` (the seed's table)."""
    return dataclasses.replace(
        VISUAL, mode=params.mode, d_m=float(params.d_m), t_P=float(params.t_P)
    )


class AcquireImage(Leaf):
    """``AcquireImage``: one aligned RGB-D capture; SUCCESS with ``frame``, FAILURE "camera: …"."""

    INPUT_PORTS: typing.ClassVar = {}
    OUTPUT_PORTS: typing.ClassVar = {"frame": PortInformation(RGBDFrame)}
    STAGE = "acquire"

    def step(self) -> Status:
        try:
            frame = self.backends.camera.capture()
        except (OSError, RuntimeError, TimeoutError) as e:
            return self.fail(f"camera: {type(e).__name__}: {e}")
        rec = self.backends.recorder
        rec.save_image("frames/rgb.png", frame.rgb)
        rec.save_image("frames/depth.png", np.round(frame.depth_m * 1000.0).astype(np.uint16))
        K = np.asarray(frame.K, dtype=float)
        h, w = frame.rgb.shape[:2]
        rec.save_json(
            "frames/intrinsics.json",
            {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2], "width": w, "height": h},
        )
        rec.save_json("frames/camera_pose.json", np.asarray(frame.camera_pose).tolist())
        self._set_output("frame", frame)
        return Status.SUCCESS


class Segment(Leaf):
    """``SemanticSegmentation`` with the prompt: support and cable masks.

    Uses the injected ``segmenter`` (else ``perception.segmenters.segment``).
    SUCCESS with ``segmentation`` (a ``warning`` event when most of what stood out
    was taken for obstacles); FAILURE "segmentation: no cable found" (with the
    obstacle note when there is one) or the segmenter's error.
    """

    INPUT_PORTS: typing.ClassVar = {"frame": PortInformation(RGBDFrame)}
    OUTPUT_PORTS: typing.ClassVar = {"segmentation": PortInformation(object)}
    STAGE = "segment"

    def step(self) -> Status:
        frame: RGBDFrame = self.get_input("frame")
        segment = self.backends.segmenter
        if segment is None:
            segment = importlib.import_module("perception.segmenters").segment
        result = segment(frame.rgb, frame.depth_m, frame.K, self.backends.prompt)
        rec = self.backends.recorder
        rec.save_image("masks/support.png", np.asarray(result.support_mask, dtype=np.uint8) * 255)
        rec.save_image("masks/cables.png", np.asarray(result.cable_mask, dtype=np.uint8) * 255)
        note = result.obstacle_note()
        if not np.any(result.cable_mask):
            return self.fail("segmentation: no cable found" + (f": {note}" if note else ""))
        if note:
            rec.event("warning", node=self.name, reason=note)
        if not np.any(result.support_mask):
            return self.fail("segmentation: no support surface found")
        self._set_output("segmentation", result)
        return Status.SUCCESS


class ProcessMasks(Leaf):
    """``MaskProcessing``: blur and contour removal of the cable mask; SUCCESS with both masks."""

    INPUT_PORTS: typing.ClassVar = {"segmentation": PortInformation(object)}
    OUTPUT_PORTS: typing.ClassVar = {
        "support_mask": PortInformation(np.ndarray),
        "cable_mask": PortInformation(np.ndarray),
    }
    STAGE = "masks"

    def step(self) -> Status:
        seg = self.get_input("segmentation")
        cable = masks.process_cable_mask(seg.cable_mask, VISUAL.blur_kernel_px, VISUAL.min_area_px)
        if not cable.any():
            return self.fail("masks: the cable mask is empty after processing")
        self._set_output("support_mask", masks.binarize(seg.support_mask, "support mask"))
        self._set_output("cable_mask", cable)
        return Status.SUCCESS


class FitPlane(Leaf):
    """``RANSAC`` on the support cloud → the plane and its normal ẑ (toward the camera).

    ``pipeline.support_plane`` on every ``pixel_step`` support pixel. SUCCESS
    with ``plane``; FAILURE "plane: …" when the depth cannot give one.
    """

    INPUT_PORTS: typing.ClassVar = {
        "frame": PortInformation(RGBDFrame),
        "support_mask": PortInformation(np.ndarray),
    }
    OUTPUT_PORTS: typing.ClassVar = {"plane": PortInformation(plane_fit.Plane)}
    STAGE = "plane"

    def __init__(
        self, name: str, backends, pixel_step: int = VISUAL.plane_step_px, **kwargs
    ) -> None:
        super().__init__(name=name, backends=backends, **kwargs)
        self.pixel_step = int(pixel_step)

    def step(self) -> Status:
        frame: RGBDFrame = self.get_input("frame")
        mask = self.get_input("support_mask")
        p = dataclasses.replace(visual_params(self.params), plane_step_px=self.pixel_step)
        try:
            plane = pipeline.support_plane(mask, frame.depth_m, frame.K, frame.camera_pose, p)
        except deprojection.InvalidDepthError as e:
            return self.fail(f"plane: {e}")
        pts_c, _ = deprojection.depth_to_camera_points(
            frame.depth_m, frame.K, mask, step=self.pixel_step
        )
        pts = deprojection.to_world(pts_c, frame.camera_pose)
        if len(pts) >= 3:  # the points RANSAC ran on (else it fell back to the whole image)
            self.backends.recorder.save_cloud("clouds/support.ply", pts[plane.inliers])
        self.backends.recorder.event(
            "plane",
            point=plane.point.tolist(),
            normal=plane.normal.tolist(),
            inliers=len(plane.inliers),
        )
        self._set_output("plane", plane)
        return Status.SUCCESS


# every how many pixels a cluster's seen body is kept for the other clusters (other_cable)
_SEEN_STEP_PX = 2


def _seen_cloud(frame: RGBDFrame, mask: np.ndarray) -> np.ndarray:
    """A cluster's seen pixels (every ``_SEEN_STEP_PX``-th, valid depth) in the world (N, 3)."""
    pts_c, _ = deprojection.depth_to_camera_points(
        frame.depth_m, np.asarray(frame.K, float), mask, step=_SEEN_STEP_PX
    )
    return deprojection.to_world(pts_c, frame.camera_pose).reshape(-1, 3)


def _standing_cloud(
    frame: RGBDFrame, cable_mask: np.ndarray, plane: plane_fit.Plane, params
) -> tuple[np.ndarray, np.ndarray]:
    """The seen pixels that are not cable and stand higher above the plane than a lateral
    move's clearance allows (``safe_height_m - clearance_margin_m``): boxes, raised
    sheets. World points (N, 3) and their heights (N,)."""
    pts = _seen_cloud(frame, ~np.asarray(cable_mask, bool))
    h = (pts - plane.point) @ plane.normal
    keep = h > params.safe_height_m - params.clearance_margin_m
    return pts[keep], h[keep]


class ClusterCables(Leaf):
    """Cable instances of the cable mask → one :class:`CableWork` per cluster.

    ``pipeline.find_clusters`` (connector-sized pieces measured at the plane's
    distance; in default mode one cluster per cable, also for cables of one colour).
    SUCCESS with ``cables``; FAILURE "clustering: no cable cluster".
    """

    INPUT_PORTS: typing.ClassVar = {
        "frame": PortInformation(RGBDFrame),
        "cable_mask": PortInformation(np.ndarray),
        "plane": PortInformation(plane_fit.Plane, description="the support plane"),
    }
    OUTPUT_PORTS: typing.ClassVar = {"cables": PortInformation(list)}
    STAGE = "cluster"

    def step(self) -> Status:
        frame: RGBDFrame = self.get_input("frame")
        found = pipeline.find_clusters(
            frame.rgb,
            self.get_input("cable_mask"),
            self.get_input("plane"),
            np.asarray(frame.K, float),
            frame.camera_pose,
            visual_params(self.params),
            frame.depth_m,
        )
        if len(found) == 0:
            return self.fail("clustering: no cable cluster")
        cables = []
        for i, m in enumerate(found.masks):
            self.backends.recorder.save_image(f"masks/cluster_{i}.png", m.astype(np.uint8) * 255)
            cables.append(CableWork(index=i, mask=m, color=found.centres_lab[i]))
        if self.policy.uses("other_cable") and len(cables) > 1:
            seen = [_seen_cloud(frame, c.mask) for c in cables]
            for i, c in enumerate(cables):
                c.others_seen = np.vstack([s for k, s in enumerate(seen) if k != i])
        if self.policy.uses("visual_clearance"):
            standing, heights = _standing_cloud(
                frame, self.get_input("cable_mask"), self.get_input("plane"), self.params
            )
            for c in cables:
                c.standing_seen, c.standing_heights = standing, heights
        self.feedback_message = f"{len(cables)} clusters"
        self._set_output("cables", cables)
        return Status.SUCCESS
