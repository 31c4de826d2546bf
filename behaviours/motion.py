"""The exploration leaves that move the pad: over the point, down to the touch, back up."""

from __future__ import annotations

import typing

import numpy as np
from py_trees.common import Status
from py_trees.ports import NoDataAvailable, PortInformation

from behaviours.explore_base import MotionLeaf, StateLeaf
from behaviours.state import ExplorationState, FailureKind
from perception import exploration as geo
from perception import tactile
from perception.walk import pose_over
from robot.interfaces import MotionHandle, MotionResult, MotionStatus, SensorUnavailable


class MoveAbove(MotionLeaf):
    """Go to the safe height over the exploration point, orientation R_d.

    With ``visual_clearance`` (off by default: ``enabled_ideas``) the camera's view of
    what stands on the support (``CableWork.standing_seen``: not cable, higher than the
    safe height less a margin) shapes the move: a point within the pad's reach of it is
    refused as unreachable before anything moves (the pad would land on top of it, or run
    into its side at the safe height), and an endpoint's first move comes over the
    tallest of it.

    Every move is a straight line, so the pad never dips toward the plane (a
    joint-space move between two poses above the plane can): if the pad may
    be down (after a touch) it first rises straight up to the safe height; the
    first step of an endpoint (the pad comes from elsewhere) goes over at
    ``transit_height_m`` and comes down onto the safe height. RUNNING while
    moving; SUCCESS there; FAILURE "unreachable: …" (IK/limits, nothing
    moved) or "fault: …". Preempted: the motion is cancelled. When the last try of
    this step was unreachable and the policy ``flips_pad`` here, this try turns the pad a
    half turn about ẑ (the wrist's last joint has a limit; the pad is symmetric).
    """

    _refused = ""  # visual_clearance: why this try moves nothing (the target is on top of it)

    def motions(self) -> list:
        st, p = self.state, self.params
        mc, frame = self.backends.motion, self.backends.pad_frame
        plane = st.plane
        self._refused = ""
        if st.failure == FailureKind.UNREACHABLE and self.policy.flips_pad(st):
            st.pose_above = st.pose_above.copy()
            st.pose_above[:3, :2] *= -1.0  # R R_z(pi): x and y reversed, z kept
            st.failure, st.failure_reason = FailureKind.NONE, ""
            self.backends.recorder.event(
                "pad_flip",
                cable=st.task.cable.index,
                endpoint=st.task.index,
                point=st.target_point.tolist(),
            )
        poses = []
        down = st.contact_pose if st.contact_pose is not None else st.down_pose
        if st.pad_down and down is not None:  # straight up first, where the pad is
            poses.append(pose_over(down, plane.point, plane.normal, p.safe_height_m))
        transit = p.transit_height_m
        if self.policy.uses("visual_clearance"):
            self._refused, transit = self._clearance(st)
            if self._refused:
                return []
        if st.steps <= 1 and not st.pad_down:
            poses.append(pose_over(st.pose_above, plane.point, plane.normal, transit))
        poses.append(st.pose_above)
        return [lambda T=T: mc.move_linear(T, frame) for T in poses]

    def _clearance(self, st: ExplorationState) -> tuple[str, float]:
        """(why the target is refused, or ""; the height to come over at on an endpoint's
        first step). The camera's standing points within ``clearance_radius_m`` of the
        target refuse it: the pad would land on top of them. The first step comes from
        anywhere over ``transit_height_m``, raised over the tallest of them when it is
        not clear by ``clearance_margin_m``. (A later step moves Δy from a point the pad
        reached, both ends clear by the radius: its way is clear too.)"""
        cable, p, plane = st.task.cable, self.params, st.plane
        pts, heights = cable.standing_seen, cable.standing_heights
        if len(pts) == 0:
            return "", p.transit_height_m
        away2 = geo.squared_distances_in_plane(pts, st.pose_above[:3, 3], plane.normal)
        near = away2 <= p.clearance_radius_m**2
        if near.any():
            top = 1e3 * float(heights[near].max())
            return f"unreachable: on top of something the camera sees standing {top:.0f} mm", 0.0
        return "", max(p.transit_height_m, float(heights.max()) + p.clearance_margin_m)

    def finished(self) -> Status:
        if self._refused:
            return self.fail_as(FailureKind.UNREACHABLE, self._refused)
        self.state.pad_down, self.state.down_pose = False, None
        return Status.SUCCESS


class Descend(StateLeaf):
    """Descend along -ẑ until the pad touches, as the policy's :class:`Descent` says.

    * guarded (``default``): one guarded move, its stop predicate (the touch
      test) checked by the motion layer at the tactile rate.
    * in steps (``paper``): linear steps of Δz (the last one clamped to the
      limit), each followed by a touch check on the frames of a ``settle_s``
      pause; the motion layer watches each step for pad overload.

    SUCCESS when touched (contact pose stored) or when the full descent found
    nothing (``touched`` false: "no contact"); FAILURE "fault: …" /
    "sensor unavailable: …" (retried by the tree). Preempted: motion cancelled.
    """

    _handle: MotionHandle | None = None  # the running motion (None before start)

    def start(self) -> None:
        st = self.state
        st.pad_down, st.touched, st.down_pose = True, False, None  # down over pose_above
        self._plan = self.policy.descent()
        self._pose = st.pose_above.copy()
        self._travel = 0.0
        self._settle_until: float | None = None
        if self._plan.guarded:
            thr = self._plan.touch_threshold_m
            self._handle = self.backends.motion.guarded_move(
                -st.plane.normal,
                self.params.descent_speed_m_s,
                self._plan.max_travel_m,
                lambda frame: tactile.is_touch(frame.deformation_m, thr),
                self.backends.pad_frame,
            )
        else:
            self._next_step()

    def _next_step(self) -> None:
        dz = min(self.params.delta_z, self._plan.max_travel_m - self._travel)  # never past it
        self._settle_until = None
        self._pose = self._pose.copy()
        self._pose[:3, 3] -= dz * self.state.plane.normal
        self._travel += dz
        self._handle = self.backends.motion.move_linear(self._pose, self.backends.pad_frame)

    def step(self) -> Status:
        if not self._handle.done():
            return Status.RUNNING
        result = self._handle.result()
        if self._plan.guarded:
            return self._guarded_end(result)
        if result.status != MotionStatus.SUCCEEDED:
            return self.fail_motion(result)
        return self._check_step()

    def _guarded_end(self, result: MotionResult) -> Status:
        st = self.state
        if result.status == MotionStatus.TRIGGERED:
            st.touched = True
            st.contact_pose = np.asarray(result.extra.get("stop_pose", self._pose))
            st.contact_time = self.backends.clock.now()
            return Status.SUCCESS
        if result.status in (MotionStatus.MAX_DISTANCE, MotionStatus.SUCCEEDED):
            st.contact_pose = st.pose_above.copy()
            st.contact_pose[:3, 3] -= self._plan.max_travel_m * st.plane.normal
            self.feedback_message = "no contact"
            return Status.SUCCESS
        return self.fail_motion(result)

    def _check_step(self) -> Status:
        # the touch check after a step reads the sensor over a short settle: one sample
        # right after a 1.5 mm step is a jump the driver's glitch filter may drop
        st, now = self.state, self.backends.clock.now()
        if self._settle_until is None:
            self._settle_until = now + self.params.settle_s
        frame = self.backends.tactile.latest()
        if isinstance(frame, SensorUnavailable):
            return self.fail_as(FailureKind.SENSOR, f"sensor unavailable: {frame.reason}")
        if now < self._settle_until - 1e-9:
            return Status.RUNNING
        st.contact_pose = self._pose.copy()
        if tactile.is_touch(frame.deformation_m, self.params.touch_threshold_m):
            st.touched, st.contact_time = True, now
            return Status.SUCCESS
        if self._travel + 1e-9 >= self._plan.max_travel_m:
            self.feedback_message = "no contact"
            return Status.SUCCESS
        self._next_step()
        return Status.RUNNING

    def cancel(self) -> None:
        if self._handle is not None and not self._handle.done():
            self._handle.cancel()


class Retract(MotionLeaf):
    """Bring the pad straight up to the safe height over where it is.

    SUCCESS at once when the pad is not down. RUNNING while rising; FAILURE
    "fault: …" if the motion fails. Used as the post step of the scope.
    """

    INPUT_PORTS: typing.ClassVar = {
        "state": PortInformation(ExplorationState, required=False),
    }

    def motions(self) -> list:
        try:
            st = self.state
        except NoDataAvailable:  # no state yet: nothing was started, nothing to retract
            return []
        if not st.pad_down or st.pose_above is None:
            return []
        where = next(T for T in (st.contact_pose, st.down_pose, st.pose_above) if T is not None)
        pose = pose_over(where, st.plane.point, st.plane.normal, self.params.safe_height_m)
        mc, frame = self.backends.motion, self.backends.pad_frame
        return [lambda: mc.move_linear(pose, frame)]

    def finished(self) -> Status:
        try:
            self.state.pad_down, self.state.down_pose = False, None
        except NoDataAvailable:
            pass
        self.backends.recorder.event("retract", t=self.backends.clock.now())
        return Status.SUCCESS
