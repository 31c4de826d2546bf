"""Leaves at the end of the run: evaluate, publish the result, hover along the cables."""

from __future__ import annotations

import typing

import numpy as np
from py_trees.common import Access, Status
from py_trees.ports import PortInformation
from scipy.spatial import cKDTree

from behaviours.base import Leaf
from behaviours.state import CableWork
from perception import metrics, walk
from robot.interfaces import MotionHandle, MotionStatus

RESULT_CABLES = "/result/cables"
RESULT_METRICS = "/result/metrics"
RESULT_TOUCHES = "/result/touches"
RESULT_REASONS = "/result/reasons"


def cable_result(c: CableWork) -> dict:
    """The ``result.json`` entry of one cable (arrays as numpy; the app serialises)."""
    s = c.spline
    samples = np.asarray(s.samples)
    length = walk.polyline_length(samples)
    tact = c.tactile_array()
    touched = 0.0
    if len(tact) and len(c.merged_points) and len(samples):
        labels = np.r_[np.zeros(len(c.sorted_points)), np.ones(len(tact))]
        _, nearest = cKDTree(c.merged_points).query(samples)
        touched = float(labels[nearest].mean())
    return {
        "index": c.index,
        "points": np.asarray(c.final_points),
        "spline": {
            "knots": np.asarray(s.knots),
            "coefficients": np.asarray(s.coefficients),
            "degree": int(s.degree),
            **({"floor": s.floor.to_dict()} if s.floor is not None else {}),
        },
        "samples": samples,
        "length_m": length,
        "touched_fraction": touched,
        "tactile_points": tact,
        "reasons": list(c.reasons),
    }


def _truth_items(gt: typing.Any) -> list:
    items = getattr(gt, "cables", gt)
    if isinstance(items, dict):
        items = items.get("cables", [])
    return list(items)


def _any_none(values: list) -> bool:
    return any(v is None for v in values)


def _field(item: typing.Any, name: str) -> typing.Any:
    return item.get(name) if isinstance(item, dict) else getattr(item, name, None)


class Evaluate(Leaf):
    """Compare the cable models with the ground truth when there is one.

    SUCCESS with ``metrics`` (``evaluate_reconstruction``'s dict, or an empty
    dict without ground truth). Cables without a spline are left out.
    """

    INPUT_PORTS: typing.ClassVar = {"cables": PortInformation(list)}
    OUTPUT_PORTS: typing.ClassVar = {"metrics": PortInformation(dict)}
    STAGE = "evaluate"

    def step(self) -> Status:
        gt = self.backends.ground_truth
        if gt is None:
            self._set_output("metrics", {})
            return Status.SUCCESS
        cables = [c for c in self.get_input("cables") if c.spline is not None]
        truth = _truth_items(gt)
        hidden = [_field(t, "hidden") for t in truth]
        solid = [_field(t, "hidden_solid") for t in truth]  # under a solid occluder
        ends = [_field(t, "endpoints") for t in truth]
        lines = [np.asarray(_field(t, "centerline")) for t in truth]
        m = metrics.evaluate_reconstruction(
            [c.spline.samples for c in cables],
            lines,
            truth_hidden=None if _any_none(hidden) else [np.asarray(h) for h in hidden],
            truth_endpoints=None if _any_none(ends) else [np.asarray(e) for e in ends],
            truth_solid=None if _any_none(solid) else [np.asarray(h, bool) for h in solid],
        )
        self._set_output("metrics", m)
        self.feedback_message = ", ".join(
            f"{k}={m[k]}" for k in ("centerline_mean_m", "completeness") if k in m
        )
        return Status.SUCCESS


class Record(Leaf):
    """Publish the result under ``/result/*`` and into the record; always SUCCESS.

    ``/result/cables`` (one :func:`cable_result` per cable with a spline),
    ``/result/metrics`` (dict or None), ``/result/touches`` (count),
    ``/result/reasons`` (what went wrong, per cable).
    """

    INPUT_PORTS: typing.ClassVar = {
        "cables": PortInformation(list),
        "metrics": PortInformation(dict, required=False, default_value={}),
    }
    OUTPUT_PORTS: typing.ClassVar = {}
    STAGE = "record"

    def __init__(self, name: str, backends, **kwargs) -> None:
        super().__init__(name=name, backends=backends, **kwargs)
        self._result = self.attach_blackboard_client(name=f"{name}.result")
        for key in (RESULT_CABLES, RESULT_METRICS, RESULT_TOUCHES, RESULT_REASONS):
            self._result.register_key(key, access=Access.WRITE)

    def step(self) -> Status:
        cables: list[CableWork] = self.get_input("cables")
        done = [cable_result(c) for c in cables if c.spline is not None]
        m = self.get_input("metrics")
        self._result.set(RESULT_CABLES, done)
        self._result.set(RESULT_METRICS, m or None)
        self._result.set(RESULT_TOUCHES, int(sum(c.touches for c in cables)))
        self._result.set(RESULT_REASONS, {c.index: list(c.reasons) for c in cables})
        self.backends.recorder.event(
            "result", cables=len(done), touches=int(sum(c.touches for c in cables))
        )
        self.feedback_message = f"{len(done)} cables"
        return Status.SUCCESS


class HoverAlong(Leaf):
    """Hover the pad at ``hover_height_m`` over each reconstructed cable, end to end.

    A stand-in for routing. Waypoints every ``spacing_m`` along each spline,
    pad y along the cable, z along ẑ: the first of each cable reached by a joint
    move (the transit from the previous cable), the others by straight lines.
    RUNNING while moving; a waypoint the arm cannot reach is skipped with a
    reason; SUCCESS at the end (FAILURE "fault: …" if a motion faults, or no
    cable to follow).
    """

    INPUT_PORTS: typing.ClassVar = {
        "cables": PortInformation(list),
        "plane": PortInformation(object),
    }
    OUTPUT_PORTS: typing.ClassVar = {}
    STAGE = "inspect"

    def __init__(self, name: str, backends, spacing_m: float = 0.02, **kwargs) -> None:
        super().__init__(name=name, backends=backends, **kwargs)
        self.spacing_m = float(spacing_m)

    def start(self) -> None:
        plane = self.get_input("plane")
        z = np.asarray(plane.normal, dtype=float)
        self._poses: list[tuple[np.ndarray, bool]] = []  # (pose, starts a cable)
        self.skipped: list[str] = []
        self.visited = 0
        for c in self.get_input("cables"):
            if c.spline is not None:
                poses = walk.poses_along(
                    c.spline.samples, plane.point, z, self.spacing_m, self.params.hover_height_m
                )
                self._poses += [(pose, k == 0) for k, pose in enumerate(poses)]
        self._first = True
        self._handle: MotionHandle | None = None

    def step(self) -> Status:
        if not self._poses and self._handle is None:
            return self.fail("no reconstructed cable to follow") if self._first else Status.SUCCESS
        if self._handle is not None:
            if not self._handle.done():
                return Status.RUNNING
            r = self._handle.result()
            if r.unreachable:
                self.skipped.append(f"{r.status}: {r.reason}")
                self.backends.recorder.event("skip_waypoint", reason=f"{r.status}: {r.reason}")
            elif r.status != MotionStatus.SUCCEEDED:
                return self.fail(f"fault: {r.status} {r.reason}")
            else:
                self.visited += 1
            self._handle = None
        if not self._poses:
            self.feedback_message = f"hovered {self.visited} waypoints, skipped {len(self.skipped)}"
            return Status.SUCCESS
        pose, transit = self._poses.pop(0)
        mc, frame = self.backends.motion, self.backends.pad_frame
        self._handle = mc.move_to(pose, frame) if transit else mc.move_linear(pose, frame)
        self._first = False
        return Status.RUNNING

    def cancel(self) -> None:
        if getattr(self, "_handle", None) is not None and not self._handle.done():
            self._handle.cancel()
