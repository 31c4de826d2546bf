"""Simulated SIA5F: executes joint trajectories on the virtual clock.

Also the nominal tool mount of the simulated cell (``NOMINAL_FLANGE_T_CAMERA``,
``NOMINAL_FLANGE_T_PAD``) and its home posture ``NOMINAL_Q_HOME``; the cell
configuration's default calibration carries the same numbers.
"""

from __future__ import annotations

import bisect
from collections.abc import Mapping

import numpy as np
from ruckig import ControlInterface, InputParameter, Ruckig, Trajectory

from robot.clock import VirtualClock
from robot.device import Device
from robot.interfaces import JointTrajectory, MotionResult, MotionStatus
from robot.kinematics import SIA5F
from robot.trajectory import sample_states


def _pose(columns: tuple[list[float], list[float], list[float]], p: list[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.column_stack(columns)
    T[:3, 3] = p
    return T


# Flange axes: x = approach direction (tool0 z), y, z = x × y.
# Camera (OpenCV optical): z along the approach, x = flange -y, y = flange -z;
# 3 cm behind the flange, 5 cm to the side (flange +z, the image's "up").
# As a configuration Pose: xyz (-0.03, 0, 0.05), rpy_deg (-90, 0, -90).
NOMINAL_FLANGE_T_CAMERA = _pose(([0, -1, 0], [0, 0, -1], [1, 0, 0]), [-0.03, 0.0, 0.05])
# Pad: face centre 8.5 cm out along the approach; z back toward the flange,
# x (6-taxel side) = flange y, y = flange -z. Pose: xyz (0.085, 0, 0), rpy_deg (-90, 0, 90).
NOMINAL_FLANGE_T_PAD = _pose(([0, 1, 0], [0, 0, -1], [-1, 0, 0]), [0.085, 0.0, 0.0])
NOMINAL_TOOL_FRAMES = {"camera": NOMINAL_FLANGE_T_CAMERA, "pad": NOMINAL_FLANGE_T_PAD}
# Camera looking straight down from (0.42, 0, 0.52), image x = world -y, image y = world -x
# (the built-in scenes' camera pose: look_at (0.42, 0, 0.10), up_hint +x).
NOMINAL_Q_HOME = np.array([0.0, 0.05624, 0.0, 0.05698, 0.0, -1.57154, 0.0])


class SimMotionHandle:
    """Handle of one trajectory on the :class:`SimArm`: reports, never drives."""

    def __init__(self, arm: SimArm, trajectory: JointTrajectory, t_start: float) -> None:
        self._arm = arm
        self.trajectory = trajectory
        self.t_start = t_start
        self._result: MotionResult | None = None

    def done(self) -> bool:
        return self._result is not None

    def cancel(self) -> None:
        """Stop the arm (jerk-limited); the result becomes ``cancelled`` once at rest."""
        if self._result is None and self._arm._active is self:
            self._arm._stop_active(MotionStatus.CANCELLED, "cancelled")

    def result(self) -> MotionResult:
        if self._result is None:
            return MotionResult(MotionStatus.RUNNING, reason="not finished")
        return self._result

    def _finish(self, status: MotionStatus, reason: str, q: np.ndarray, t: float) -> None:
        if self._result is None:
            self._result = MotionResult(status, reason, q.copy(), t - self.t_start)


class SimArm(Device):
    """The SIA5F in simulation: follows joint trajectories in a virtual-clock stepper.

    ``execute(traj)`` starts at the current clock time (the first sample must be
    the current joint position, within ``start_tolerance_rad``); calling it while a
    trajectory runs *replaces* that trajectory from the current state
    (``supports_preempt``). ``stop()`` brakes jerk-limited in joint space
    (``stop_acceleration`` rad/s², ``stop_jerk`` rad/s³). ``true_frame_pose(name)``
    serves the camera and pad poses with the true calibration ``tool_frames_true``.
    """

    supports_preempt = True

    def __init__(
        self,
        kinematics: SIA5F,
        clock: VirtualClock,
        q_home: np.ndarray,
        tool_frames_true: Mapping[str, np.ndarray] | None = None,
        start_tolerance_rad: float = 1e-3,
        stop_acceleration: float = 3.0,
        stop_jerk: float = 120.0,
    ) -> None:
        self.kinematics = kinematics
        self.clock = clock
        self._q = kinematics.check_q(q_home, "q_home").copy()
        self._v = np.zeros(7)
        self._a = np.zeros(7)
        self.tool_frames_true = {
            k: np.asarray(v, dtype=float).copy() for k, v in (tool_frames_true or {}).items()
        }
        self.start_tolerance_rad = start_tolerance_rad
        self.stop_acceleration = stop_acceleration
        self.stop_jerk = stop_jerk
        self._active: SimMotionHandle | None = None
        self._pending: tuple[MotionStatus, str] | None = None  # status/reason once a stop ends
        self._stop_t0 = 0.0
        self._connected = False
        self.executed: list[JointTrajectory] = []  # every trajectory accepted, for tests/records
        self._true_poses: dict[str, tuple[bytes, np.ndarray]] = {}  # name -> (joints, pose)
        self._times: tuple[object, list[float]] = (None, [])  # _step's trajectory times

    # -- Arm protocol ------------------------------------------------------------------------
    @property
    def is_connected(self) -> bool:
        return self._connected

    def _open(self) -> None:
        self.clock.add_stepper(self._step)
        self._connected = True

    def _close(self) -> None:
        self.clock.remove_stepper(self._step)
        self._connected = False

    def joint_positions(self) -> np.ndarray:
        return self._q.copy()

    def joint_velocities(self) -> np.ndarray:
        return self._v.copy()

    def joint_accelerations(self) -> np.ndarray:
        return self._a.copy()

    def execute(self, trajectory: JointTrajectory) -> SimMotionHandle:
        self.require_connected("execute")
        P = np.asarray(trajectory.positions, dtype=float)
        if P.ndim != 2 or P.shape[1] != 7 or len(P) != len(trajectory.times) or len(P) == 0:
            raise ValueError(f"SimArm.execute: trajectory positions have shape {P.shape}")
        gap = float(np.max(np.abs(P[0] - self._q)))
        if gap > self.start_tolerance_rad:
            raise ValueError(
                f"SimArm.execute: trajectory starts {gap:.4f} rad away from the current joints"
            )
        now = self.clock.now()
        if self._active is not None:
            self._active._finish(
                MotionStatus.CANCELLED, "replaced by a new trajectory", self._q, now
            )
        self._pending = None
        handle = SimMotionHandle(self, trajectory, now)
        self._active = handle
        self.executed.append(trajectory)
        return handle

    def stop(self) -> None:
        """Brake the running trajectory (jerk-limited) and end it as ``cancelled``."""
        if self._active is not None and not self._active.done():
            self._stop_active(MotionStatus.CANCELLED, "stopped")

    # -- poses served to the simulated cell -----------------------------------------------------
    def frame_pose(self, frame: str) -> np.ndarray:
        """``world_T_frame`` with the calibration the application is told."""
        return self.kinematics.fk(self._q, frame)

    def true_frame_pose(self, name: str) -> np.ndarray:
        """``world_T_<name>`` with the true calibration (falls back to the model's frame).

        The last pose of each frame is kept with the joints it was computed at: the
        pad's pose is asked for at every tactile sample, mostly with the arm at rest.
        """
        key = self._q.tobytes()
        cached = self._true_poses.get(name)
        if cached is not None and cached[0] == key:
            return cached[1].copy()
        if name in self.tool_frames_true:
            pose = self.kinematics.fk(self._q, "flange") @ self.tool_frames_true[name]
        else:
            pose = self.kinematics.fk(self._q, name)
        self._true_poses[name] = (key, pose)
        return pose.copy()

    # -- internals ---------------------------------------------------------------------------
    def _stop_active(self, status: MotionStatus, reason: str) -> None:
        handle = self._active
        assert handle is not None
        stop = self._braking_trajectory()
        now = self.clock.now()
        if stop is None:
            self._v[:] = 0.0
            self._a[:] = 0.0
            handle._finish(status, reason, self._q, now)
            self._active = None
            return
        # keep the same handle: it now follows the braking trajectory
        handle.trajectory = stop
        self._pending = (status, reason)
        self._stop_t0 = now

    def _braking_trajectory(self) -> JointTrajectory | None:
        if float(np.max(np.abs(self._v))) < 1e-9 and float(np.max(np.abs(self._a))) < 1e-9:
            return None
        inp = InputParameter(7)
        inp.control_interface = ControlInterface.Velocity
        inp.current_position = self._q.tolist()
        inp.current_velocity = self._v.tolist()
        inp.current_acceleration = self._a.tolist()
        inp.target_velocity = [0.0] * 7
        inp.target_acceleration = [0.0] * 7
        inp.max_velocity = (np.maximum(np.abs(self._v), self.kinematics.velocity_limits)).tolist()
        inp.max_acceleration = np.maximum(np.abs(self._a), self.stop_acceleration).tolist()
        inp.max_jerk = [self.stop_jerk] * 7
        traj = Trajectory(7)
        Ruckig(7).calculate(inp, traj)
        dt = self.clock.step_s
        times = np.append(np.arange(0.0, traj.duration, dt), traj.duration)
        S = sample_states(traj, times)
        P, V, A = (np.ascontiguousarray(S[:, k]) for k in range(3))
        return JointTrajectory(times, P, V, A)

    def _step(self, t: float) -> None:
        handle = self._active
        if handle is None:
            return
        traj = handle.trajectory
        t0 = self._stop_t0 if self._pending is not None else handle.t_start
        elapsed = t - t0
        times = traj.times
        if elapsed >= times[-1] - 1e-12:
            self._q = np.asarray(traj.positions[-1], dtype=float).copy()
            self._v[:] = 0.0
            self._a[:] = 0.0
            status, reason = self._pending or (MotionStatus.SUCCEEDED, "reached the goal")
            handle._finish(status, reason, self._q, t)
            self._active = None
            self._pending = None
            return
        if self._times[0] is not times:  # the sample times as floats, once per trajectory
            self._times = (times, np.asarray(times, dtype=float).tolist())
        listed = self._times[1]
        i = bisect.bisect_right(listed, elapsed) - 1  # np.searchsorted(side="right") - 1
        i = min(max(i, 0), len(listed) - 2)
        w = (elapsed - listed[i]) / max(listed[i + 1] - listed[i], 1e-12)
        P, V = traj.positions, traj.velocities
        self._q = (1 - w) * P[i] + w * P[i + 1]
        self._v = (1 - w) * V[i] + w * V[i + 1]
        if traj.accelerations is not None:
            A = traj.accelerations
            self._a = (1 - w) * A[i] + w * A[i + 1]
