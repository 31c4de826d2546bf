"""The exploration leaves that read the pad: bias it, read the tactile map, classify."""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from behaviours.explore_base import StateLeaf
from behaviours.state import Decision, FailureKind
from perception import tactile
from robot.errors import RobotError
from robot.interfaces import SensorUnavailable

_SENSOR = FailureKind.SENSOR


class BiasTactile(StateLeaf):
    """Re-bias the pad in the air, then wait for a fresh frame.

    RUNNING until a frame newer than the bias arrives; SUCCESS then; FAILURE
    "sensor unavailable: …" if the sensor reports so, its bias fails or no
    frame comes within ``timeout_s``.
    """

    def __init__(self, name: str, backends, timeout_s: float = 0.2, **kwargs) -> None:
        super().__init__(name=name, backends=backends, **kwargs)
        self.timeout_s = float(timeout_s)

    def start(self) -> None:
        self._t0 = self.backends.clock.now()
        self._t_bias: float | None = None

    def step(self) -> Status:
        sensor = self.backends.tactile
        latest = sensor.latest()
        if isinstance(latest, SensorUnavailable):
            return self.fail_as(_SENSOR, f"sensor unavailable: {latest.reason}")
        if self._t_bias is None:
            try:
                sensor.compute_bias()
            except (TimeoutError, OSError, RobotError) as e:  # the driver's own I/O errors
                return self.fail_as(_SENSOR, f"sensor unavailable: {e}")
            self._t_bias = self.backends.clock.now()
            return Status.RUNNING
        if latest.timestamp > self._t_bias:
            return Status.SUCCESS
        if self.backends.clock.now() - self._t0 > self.timeout_s:
            return self.fail_as(_SENSOR, f"sensor unavailable: no frame for {self.timeout_s} s")
        return Status.RUNNING


class ReadTactileMap(StateLeaf):
    """``AcquireTactileMap``: the first frame at or after the contact, or (the policy's
    ``averages_map``) the mean of the frames of a ``dwell_s`` pause, less noise.

    SUCCESS at once when there was no contact; RUNNING until the frames are in;
    FAILURE "sensor unavailable: …" when the sensor is down or silent for
    ``timeout_s``.
    """

    def __init__(self, name: str, backends, timeout_s: float = 0.1, **kwargs) -> None:
        super().__init__(name=name, backends=backends, **kwargs)
        self.timeout_s = float(timeout_s)

    def start(self) -> None:
        self._t0 = self.backends.clock.now()
        self._frames: dict[float, np.ndarray] = {}

    def step(self) -> Status:
        st = self.state
        if not st.touched:
            return Status.SUCCESS
        latest = self.backends.tactile.latest()
        if isinstance(latest, SensorUnavailable):
            return self.fail_as(_SENSOR, f"sensor unavailable: {latest.reason}")
        if self.policy.averages_map:
            status = self._averaged(latest)
        elif latest.timestamp >= st.contact_time - 1e-9:
            st.tactile_map = np.asarray(latest.deformation_m, dtype=float).copy()
            status = Status.SUCCESS
        else:
            status = None
        if status is not None:
            return status
        if self.backends.clock.now() - self._t0 > self.timeout_s:
            return self.fail_as(_SENSOR, f"sensor unavailable: no frame for {self.timeout_s} s")
        return Status.RUNNING

    def _averaged(self, latest) -> Status | None:
        st = self.state
        for f in [*self.backends.tactile.frames_since(st.contact_time - 1e-9), latest]:
            if f.timestamp >= st.contact_time - 1e-9:
                self._frames[f.timestamp] = np.asarray(f.deformation_m, dtype=float)
        if not self._frames:
            return None
        if self.backends.clock.now() - self._t0 < self.params.dwell_s:
            return Status.RUNNING
        st.tactile_map = np.mean(list(self._frames.values()), axis=0)
        self.feedback_message = f"mean of {len(self._frames)} frames"
        return Status.SUCCESS


class ClassifyContact(StateLeaf):
    """indicator ‖H‖ vs t_H → decision ``cable`` / ``plane`` (``none`` without contact),
    as the policy classifies (``default``'s ``height_check``: a contact as high as an
    obstacle's edge is ``plane``, as high as two cables a ``crossing``; events
    ``obstacle`` / ``crossing``); a cable contact's felt point into ``new_points``.

    Records the touch (``touches.jsonl`` schema) and counts it in ``cable.touches``,
    a descent that ended without contact (``none``) too: the tree's count and the
    record's agree. Always SUCCESS.
    """

    def step(self) -> Status:
        st, task = self.state, self.state.task
        task.cable.touches += 1  # every descent is a touch (one line of touches.jsonl)
        if not st.touched or st.tactile_map is None:
            st.decision, st.indicator = Decision.NONE, 0.0
        else:
            st.indicator = tactile.indicator(st.tactile_map)
            verdict = self.policy.classify(st, st.indicator)
            st.decision = verdict.decision
            if verdict.event is not None:
                self.backends.recorder.event(**verdict.event)
        point = self.policy.contact_point(st) if st.decision == Decision.CABLE else None
        st.new_points = [] if point is None else [point]
        self.backends.recorder.touch(
            {
                "t": self.backends.clock.now(),
                "cable": task.cable.index,
                "endpoint": task.index,
                "pad_pose": (
                    st.pose_above if st.contact_pose is None else st.contact_pose
                ).tolist(),
                "tactile_map": None if st.tactile_map is None else st.tactile_map.tolist(),
                "indicator": st.indicator,
                "decision": st.decision,
                "point": None if point is None else point.tolist(),
            }
        )
        self.feedback_message = f"{st.decision} (indicator {st.indicator:.5f})"
        return Status.SUCCESS
