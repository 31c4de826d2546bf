"""Leaves of Algorithm 1's per-cluster chain: skeleton → cloud → sort → merge → B-spline.

Each reads and updates the ``cable`` port (a :class:`CableWork`) and records
the point cloud of its stage (``clouds/cable<i>_<stage>.ply``). The visual
stages (skeleton to the first sort) are thin adapters over the stage
functions of :mod:`perception.pipeline`, the ones ``cabletouch perceive`` runs.
"""

from __future__ import annotations

import dataclasses
import typing

import numpy as np
from py_trees.common import Status
from py_trees.ports import PortInformation

from behaviours.base import Leaf
from behaviours.state import CableWork, endpoint_tasks
from behaviours.vision import VISUAL, visual_params
from perception import cloud, ordering, pipeline, registration, skeleton, spline
from perception.plane import Plane
from robot.interfaces import RGBDFrame

CABLE_IN = {"cable": PortInformation(CableWork, description="the cluster being rebuilt")}


class _CableLeaf(Leaf):
    INPUT_PORTS: typing.ClassVar = CABLE_IN
    OUTPUT_PORTS: typing.ClassVar = {}
    STAGE = "cable"

    @property
    def cable(self) -> CableWork:
        return self.get_input("cable")

    def save(self, stage: str, points: np.ndarray) -> None:
        """Record the stage's cloud (an empty cloud is not written: PLY needs points)."""
        if len(points) == 0:
            return
        self.backends.recorder.save_cloud(f"clouds/cable{self.cable.index}_{stage}.ply", points)


class Skeletonize(_CableLeaf):
    """``Skeletonization`` (scikit-image) of the cluster mask; FAILURE "empty skeleton"."""

    def step(self) -> Status:
        c = self.cable
        c.skeleton = skeleton.skeletonize(c.mask)
        c.skeleton_px = skeleton.skeleton_pixels(c.skeleton)
        if len(c.skeleton_px) < 2:
            return self.fail(f"cable {c.index}: empty skeleton")
        return Status.SUCCESS


class ToPointCloud(_CableLeaf):
    """``ImageToPointCloud`` of the skeleton, and the cable radius.

    ``pipeline.image_to_point_cloud`` and ``pipeline.cable_radius_m``.
    ``paper``: every skeleton pixel with its depth (the ray on the plane where
    depth is missing). ``default``: the skeleton traced into ordered chains
    through crossings, a chain's tip in plain view on the support cut back to the
    cable's cut (``perception.free_tips``), each chain pixel's ray intersected with
    the plane lifted to the cable's axis (and by the crossing lift the depth shows
    where the pass lies over a cable). SUCCESS with ``skeleton_points`` (and ``chains``);
    FAILURE "no 3-D points".
    """

    INPUT_PORTS: typing.ClassVar = {
        **CABLE_IN,
        "frame": PortInformation(RGBDFrame),
        "plane": PortInformation(Plane),
    }

    def step(self) -> Status:
        c, f, plane = self.cable, self.get_input("frame"), self.get_input("plane")
        p = visual_params(self.params)
        c.radius_m = pipeline.cable_radius_m(
            c.mask, c.skeleton, f.depth_m, f.K, f.camera_pose, plane
        )
        tips = pipeline.TipView(f.depth_m, f.K, f.camera_pose, plane, c.radius_m)
        trace = pipeline.skeleton_trace(c.mask, c.skeleton, p, tips=tips)
        _store(
            c,
            "skeleton",
            pipeline.image_to_point_cloud(
                c.skeleton, trace, f.depth_m, f.K, f.camera_pose, plane, c.radius_m, p, c.mask
            ),
        )
        self.save("skeleton", c.skeleton_points)
        if len(c.skeleton_points) < 2:
            return self.fail(f"cable {c.index}: no 3-D points")
        return Status.SUCCESS


class DownsampleAndFilter(_CableLeaf):
    """``DownsampleAndFilter`` (``pipeline.downsample_stage``); always SUCCESS.

    ``paper``: voxel centroids of edge d_m, then points closer than t_P merged.
    ``default``: each ordered chain resampled every ``step_m`` of arc length
    (keeps the order and the chain's ends).
    """

    def step(self) -> Status:
        c = self.cable
        _store(
            c, "down", pipeline.downsample_stage(_cloud(c, "skeleton"), visual_params(self.params))
        )
        self.save("down", c.down_points)
        return Status.SUCCESS


class ProjectOnPlane(_CableLeaf):
    """``PlaneProjection`` along ẑ (``pipeline.plane_projection``); always SUCCESS.

    ``default``: onto the cable axis (a crossing's lift kept); chains shorter than
    ``min_chain_length_m`` along the plane are dropped.
    """

    INPUT_PORTS: typing.ClassVar = {**CABLE_IN, "plane": PortInformation(Plane)}

    def step(self) -> Status:
        c = self.cable
        _store(
            c,
            "proj",
            pipeline.plane_projection(
                _cloud(c, "down"), self.get_input("plane"), c.radius_m, visual_params(self.params)
            ),
        )
        self.save("proj", c.proj_points)
        return Status.SUCCESS


class DetectEndpoints(_CableLeaf):
    """``EndpointsDetection`` (first sort) → P_sorted, E and the endpoint tasks.

    ``paper``: the seed's sort of P_proj; ``default``: the traced chains
    linked by ``ordering_from_segments``. SUCCESS with ``endpoints`` (list of
    :class:`EndpointTask`); FAILURE "no segment found".
    """

    INPUT_PORTS: typing.ClassVar = {**CABLE_IN, "plane": PortInformation(Plane)}
    OUTPUT_PORTS: typing.ClassVar = {"endpoints": PortInformation(list)}

    def step(self) -> Status:
        c = self.cable
        o = pipeline.endpoints_detection(
            _cloud(c, "proj"), self.get_input("plane"), visual_params(self.params)
        )
        if not o.found:
            return self.fail(f"cable {c.index}: no segment found")
        longest = max(float(cloud.arc_length(s)[-1]) for s in o.segments)
        if longest < VISUAL.min_cable_length_m:  # e.g. the cluster of the connectors
            return self.fail(
                f"cable {c.index}: no segment as long as "
                f"{VISUAL.min_cable_length_m * 1e3:.0f} mm: not a cable"
            )
        c.ordering, c.segments = o, list(o.segments)
        c.sorted_points, c.endpoints = o.sorted_points, np.asarray(o.endpoints)
        self.save("sorted", c.sorted_points)
        self.backends.recorder.save_json(f"endpoints/cable{c.index}_first.json", _ordering_json(o))
        tasks = endpoint_tasks(c, o)
        self.feedback_message = f"{len(o.segments)} segments, {len(tasks)} endpoints"
        self._set_output("endpoints", tasks)
        return Status.SUCCESS


class MergeTactile(_CableLeaf):
    """P_merged ← P_sorted ∪ P_tactile."""

    def step(self) -> Status:
        c = self.cable
        c.merged_points = np.vstack([c.sorted_points.reshape(-1, 3), c.tactile_array()])
        self.save("tactile", c.tactile_array())
        self.save("merged", c.merged_points)
        return Status.SUCCESS


class RegisterTouch(Leaf):
    """Shift every cable's visual points onto where the pad felt the cables (``default``).

    Runs once, after every exploration and before the merges. The camera's
    calibration error is the same for every cable, so the registration probes
    of all cables (one on the seen cable just before each endpoint, see
    ``BeginExploration``; :func:`perception.registration.probe_groups`) estimate one in-plane
    offset (:func:`perception.registration.estimate_planar_offset`),
    applied to all visual points, endpoints and segments. A policy that does not
    register touches (``paper``, or the idea switched off; its
    :attr:`~behaviours.policy.ExplorationPolicy.registers_touches`): SUCCESS,
    nothing changed. Always SUCCESS; the estimate is recorded as a
    ``touch_registration`` event.
    """

    INPUT_PORTS: typing.ClassVar = {
        "cables": PortInformation(list, description="every CableWork of the run"),
        "plane": PortInformation(Plane),
    }
    OUTPUT_PORTS: typing.ClassVar = {}
    STAGE = "register"

    def step(self) -> Status:
        if not self.policy.registers_touches:
            return Status.SUCCESS
        cables = [c for c in self.get_input("cables") if c.ordering is not None]
        groups = [g for c in cables for g in registration.probe_groups(c.registration_pairs)]
        z = self.get_input("plane").normal
        fit = registration.estimate_planar_offset(
            groups, z, extend_m=0.0, min_points=2, min_points_2d=2
        )
        across = registration.across_offsets(groups, z)
        self.backends.recorder.event(
            "touch_registration",
            offset=fit.offset.tolist(),
            used=fit.used,
            rank=fit.rank,
            rms_before_m=fit.rms_before_m,
            rms_after_m=fit.rms_after_m,
            probes=[
                {"visual": piece.mean(axis=0).tolist(), "felt": felt[0].tolist(), "across_m": a}
                for (piece, felt), a in zip(groups, across, strict=True)
            ],
        )
        if not fit.applied:
            self.feedback_message = f"no correction ({fit.used} touches next to the visual cloud)"
            return Status.SUCCESS
        for c in cables:
            shift_visual(c, fit.offset)
        self.feedback_message = (
            f"visual clouds shifted {np.linalg.norm(fit.offset) * 1e3:.1f} mm by {fit.used} touches"
        )
        return Status.SUCCESS


def shift_visual(c: CableWork, t: np.ndarray) -> None:
    """Translate a cable's visual points (ordering, sorted points, segments, endpoints) by t."""
    o = c.ordering
    c.ordering = dataclasses.replace(
        o,
        segments=[s + t for s in o.segments],
        endpoints=o.endpoints + t,
        previous_points=o.previous_points + t,
        gaps=[dataclasses.replace(g, points=g.points + t) for g in o.gaps],
    )
    c.sorted_points = c.sorted_points + t
    c.segments = [s + t for s in c.segments]
    c.endpoints = c.endpoints + t


class SortMerged(_CableLeaf):
    """Second ``EndpointsDetection`` on P_merged → the ordered points of the cable.

    The ordered points are the longest chain's segments in order (gaps
    bridged by the spline). ``default`` first splices the visual segments and
    the explorations' walks (the topology the touches found: the policy's
    :meth:`~behaviours.policy.ExplorationPolicy.splice`) and re-sorts only when
    that is not one open chain. FAILURE when nothing can be sorted.
    """

    INPUT_PORTS: typing.ClassVar = {**CABLE_IN, "plane": PortInformation(Plane)}

    def step(self) -> Status:
        c = self.cable
        spliced = self.policy.splice(c)
        if spliced is not None and len(spliced) >= 2:
            c.final_points = spliced
            self.feedback_message = f"spliced {len(c.walks)} walks"
            self.backends.recorder.save_json(
                f"endpoints/cable{c.index}_second.json",
                {
                    "mode": "splice",
                    "points": spliced.tolist(),
                    "walks": [[j, k, len(p)] for j, k, p in c.walks],
                },
            )
            return Status.SUCCESS
        o = ordering.detect_endpoints(
            c.merged_points,
            self.params.mode,
            _ordering_params(self.params.mode),
            normal=self.get_input("plane").normal,
        )
        if not o.found:
            return self.fail(f"cable {c.index}: merged cloud could not be sorted")
        c.final_ordering = o
        lengths = [sum(len(o.segments[k]) for k in ch) for ch in o.chains]
        c.final_points = o.chain_points(int(np.argmax(lengths)))
        self.backends.recorder.save_json(f"endpoints/cable{c.index}_second.json", _ordering_json(o))
        return Status.SUCCESS


class FitBSpline(_CableLeaf):
    """``BSplineInterpolation`` of the sorted merged points → the cable model.

    Always SUCCESS. ``default``: raised onto ``pipeline.support_floor`` where it would dip
    into the support (a smoothing spline overshoots where a cable lying on another drops).
    """

    INPUT_PORTS: typing.ClassVar = {**CABLE_IN, "plane": PortInformation(Plane)}

    def step(self) -> Status:
        c = self.cable
        floor = pipeline.support_floor(self.get_input("plane"), c.radius_m, self.params.mode)
        c.spline = spline.fit_bspline(c.final_points, floor=floor)
        self.save("interpolated", c.spline.samples)
        return Status.SUCCESS


def _cloud(c: CableWork, stage: str) -> pipeline.StageCloud:
    """The cable's cloud after ``stage`` (skeleton, down or proj) as the pipeline holds it."""
    return pipeline.StageCloud(getattr(c, f"{stage}_points"), tuple(c.chains))


def _store(c: CableWork, stage: str, cloud: pipeline.StageCloud) -> None:
    setattr(c, f"{stage}_points", cloud.points)
    c.chains = list(cloud.chains)


def _ordering_params(mode: str) -> ordering.OrderingParams:
    return VISUAL.paper_ordering if mode == "paper" else VISUAL.default_ordering


def _ordering_json(o: ordering.Ordering) -> dict:
    return {
        "mode": o.mode,
        "endpoints": np.asarray(o.endpoints).tolist(),
        "segments": [np.asarray(s).tolist() for s in o.segments],
        "chains": o.chains,
        "gaps": [{"endpoints": list(g.endpoints), "length_m": g.length_m} for g in o.gaps],
    }
