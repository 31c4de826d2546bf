"""``MotorosArm``: the SIA5F on its FS100 through MotoROS (simple messages over TCP).

Two sockets: *motion* (requests, each answered by MOTO_MOTION_REPLY) and
*state* (JOINT_FEEDBACK and ROBOT_STATUS topics, read by a thread).

``execute(traj)``:
1. reconnects if a socket dropped, then checks ROBOT_STATUS — e-stop, alarm,
   servo power off, not in play/remote — and CHECK_MOTION_READY; a controller
   that is not ready raises :class:`MotorosError` naming the state, before
   anything is sent;
2. START_TRAJ_MODE; then a thread streams JOINT_TRAJ_PT_FULL points (sequence
   0 = the current position at time 0, then the trajectory every
   ``point_period_s``, the last sample always), resending on BUSY (queue full)
   every ``busy_retry_s``;
3. watches JOINT_FEEDBACK until the last point is reached and the robot is at
   rest, then STOP_TRAJ_MODE → ``succeeded``.

An alarm or e-stop seen during the motion ends it as ``fault`` (reason names
the alarm code); a dropped connection ends it as ``fault`` ("connection to
the controller lost") and the next ``execute`` reconnects. ``stop()`` sends
STOP_MOTION (the controller's own stop) → ``cancelled``. MotoROS cannot
replace a queued trajectory, so ``supports_preempt`` is False: the motion
layer's guarded move calls ``stop()`` when its predicate fires.
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time

import numpy as np

from robot.interfaces import JointTrajectory, MotionResult, MotionStatus
from robot.motoros.messages import (
    Command,
    CommType,
    JointFeedback,
    JointTrajPtFull,
    MessageStream,
    MotoMotionCtrl,
    MotoMotionReply,
    ProtocolError,
    Result,
    RobotStatus,
)

_VALID_TIME_POS_VEL = 1 | 2 | 4
_STATE_RESULTS = (Result.ALARM, Result.NOT_READY)  # replies that ROBOT_STATUS explains


class MotorosError(RuntimeError):
    """The controller refused or is not in a state to move; the message says which."""


def describe_not_ready(status: RobotStatus) -> str | None:
    """Why ROBOT_STATUS forbids motion, or None when it allows it."""
    if status.e_stopped == 1:
        return "e-stop is pressed"
    if status.in_error == 1:
        return f"alarm {status.error_code} is active (reset it on the pendant)"
    if status.drives_powered == 0:
        return "servo power is off"
    if status.mode == 1:
        return "controller is in teach mode, not play/remote"
    if status.motion_possible == 0:
        return "controller reports motion not possible"
    return None


class MotorosMotionHandle:
    """One trajectory streamed to the controller (MotionHandle)."""

    def __init__(self, arm: MotorosArm, trajectory: JointTrajectory) -> None:
        self._arm = arm
        self.trajectory = trajectory
        self.t_start = time.monotonic()
        self._result: MotionResult | None = None
        self._cancel = threading.Event()

    def done(self) -> bool:
        return self._result is not None

    def cancel(self) -> None:
        if self._result is None:
            self._cancel.set()
            self._arm._stop_motion()

    def result(self) -> MotionResult:
        return self._result or MotionResult(status="running", reason="streaming to the FS100")

    def wait(self, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while self._result is None and time.monotonic() < end:
            time.sleep(0.002)
        return self._result is not None

    def _finish(self, status: str, reason: str) -> None:
        if self._result is None:
            q = self._arm._latest_q()
            self._result = MotionResult(status, reason, q, time.monotonic() - self.t_start)


class MotorosArm:
    """Arm over MotoROS's simple-message protocol (see module docstring). SI units."""

    supports_preempt = False

    def __init__(
        self,
        host: str,
        motion_port: int = 50240,
        state_port: int = 50241,
        byte_order: str = "little",
        group: int = 0,
        n_joints: int = 7,
        connect_timeout_s: float = 2.0,
        reply_timeout_s: float = 1.0,
        busy_retry_s: float = 0.005,
        busy_timeout_s: float = 10.0,
        point_period_s: float = 0.02,
        start_tolerance_rad: float = 1e-3,
        goal_tolerance_rad: float = 1e-3,
        settle_timeout_s: float = 2.0,
    ) -> None:
        if byte_order not in ("little", "big"):
            raise ValueError(f"byte_order must be 'little' or 'big', got {byte_order!r}")
        if point_period_s <= 0:
            raise ValueError(f"point_period_s must be > 0, got {point_period_s}")
        self.host = host
        self.motion_port = motion_port
        self.state_port = state_port
        self.byte_order = byte_order
        self.group = group
        self.n_joints = n_joints
        self.connect_timeout_s = connect_timeout_s
        self.reply_timeout_s = reply_timeout_s
        self.busy_retry_s = busy_retry_s
        self.busy_timeout_s = busy_timeout_s
        self.point_period_s = point_period_s
        self.start_tolerance_rad = start_tolerance_rad
        self.goal_tolerance_rad = goal_tolerance_rad
        self.settle_timeout_s = settle_timeout_s
        self._motion: MessageStream | None = None
        self._state_sock: socket.socket | None = None
        self._motion_lock = threading.Lock()
        self._state_lock = threading.Lock()
        self._feedback: JointFeedback | None = None
        self._status: RobotStatus | None = None
        self._link_error: str | None = None
        self._reader: threading.Thread | None = None
        self._active: MotorosMotionHandle | None = None
        self._sequence = 0

    # -- connection ----------------------------------------------------------------------------
    def connect(self) -> None:
        """Open the motion and state sockets and wait for the first feedback and status."""
        self.close()
        try:
            motion = socket.create_connection(
                (self.host, self.motion_port), timeout=self.connect_timeout_s
            )
            state = socket.create_connection(
                (self.host, self.state_port), timeout=self.connect_timeout_s
            )
        except OSError as e:
            raise MotorosError(
                f"cannot connect to MotoROS at {self.host} "
                f"(ports {self.motion_port}, {self.state_port}): {e}"
            ) from e
        for s in (motion, state):
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        motion.settimeout(self.reply_timeout_s)
        state.settimeout(max(self.reply_timeout_s, 0.5))
        with self._state_lock:
            self._feedback, self._status, self._link_error = None, None, None
        self._motion = MessageStream(motion, self.byte_order)
        self._state_sock = state
        self._reader = threading.Thread(
            target=self._read_state, args=(MessageStream(state, self.byte_order),), daemon=True
        )
        self._reader.start()
        end = time.monotonic() + self.connect_timeout_s
        while time.monotonic() < end:
            with self._state_lock:
                if self._link_error is not None:
                    break
                if self._feedback is not None and self._status is not None:
                    return
            time.sleep(0.002)
        err = self._link_error or "no JOINT_FEEDBACK/ROBOT_STATUS on the state port"
        self.close()
        raise MotorosError(f"MotoROS state stream: {err}")

    def close(self) -> None:
        if self._motion is not None:
            with contextlib.suppress(OSError):
                self._motion.sock.close()
        if self._state_sock is not None:
            with contextlib.suppress(OSError):
                self._state_sock.shutdown(socket.SHUT_RDWR)
            with contextlib.suppress(OSError):
                self._state_sock.close()
        if self._reader is not None and self._reader is not threading.current_thread():
            self._reader.join(timeout=1.0)
        self._motion = None
        self._state_sock = None
        self._reader = None

    @property
    def connected(self) -> bool:
        return self._motion is not None and self._link_error is None

    def _read_state(self, stream: MessageStream) -> None:
        while True:
            try:
                msg = stream.read()
            except TimeoutError:
                continue
            except (OSError, ConnectionError, ProtocolError, ValueError) as e:
                with self._state_lock:
                    if self._link_error is None:
                        self._link_error = f"connection to the controller lost ({e})"
                return
            with self._state_lock:
                if isinstance(msg.body, JointFeedback) and msg.body.group == self.group:
                    self._feedback = msg.body
                elif isinstance(msg.body, RobotStatus):
                    self._status = msg.body

    # -- state ----------------------------------------------------------------------------------
    def robot_status(self) -> RobotStatus:
        with self._state_lock:
            if self._status is None:
                raise MotorosError("no ROBOT_STATUS received (not connected?)")
            return self._status

    def _latest_q(self) -> np.ndarray | None:
        with self._state_lock:
            fb = self._feedback
        return None if fb is None else fb.positions[: self.n_joints].copy()

    def joint_positions(self) -> np.ndarray:
        """The fed-back joints; after a dropped link it reconnects first (never stale)."""
        if self._motion is not None and self._link_error is not None:
            self.connect()
        q = self._latest_q()
        if q is None:
            raise MotorosError("no JOINT_FEEDBACK received (not connected?)")
        return q

    def joint_velocities(self) -> np.ndarray:
        with self._state_lock:
            fb = self._feedback
        if fb is None:
            raise MotorosError("no JOINT_FEEDBACK received (not connected?)")
        return fb.velocities[: self.n_joints].copy()

    # -- requests -------------------------------------------------------------------------------
    def _request(self, body: object) -> MotoMotionReply:
        if self._motion is None:
            raise MotorosError("not connected to MotoROS (call connect())")
        with self._motion_lock:
            try:
                self._motion.send(body, CommType.SERVICE_REQUEST)
                while True:
                    msg = self._motion.read()
                    if isinstance(msg.body, MotoMotionReply):
                        return msg.body
            except (OSError, ConnectionError, ProtocolError) as e:
                with self._state_lock:
                    self._link_error = f"connection to the controller lost ({e})"
                raise MotorosError(self._link_error) from e

    def _command(self, command: int) -> MotoMotionReply:
        self._sequence += 1
        return self._request(MotoMotionCtrl(self.group, self._sequence, command))

    def _stop_motion(self) -> None:
        with contextlib.suppress(MotorosError):
            self._command(Command.STOP_MOTION)

    def check_ready(self) -> None:
        """Raise :class:`MotorosError` naming the state that forbids motion."""
        why = describe_not_ready(self.robot_status())
        if why is not None:
            raise MotorosError(f"FS100 not ready: {why}")
        reply = self._command(Command.CHECK_MOTION_READY)
        if reply.result != Result.SUCCESS:
            raise MotorosError(f"FS100 not ready: CHECK_MOTION_READY answered {reply.describe()}")

    # -- Arm protocol ---------------------------------------------------------------------------
    def execute(self, trajectory: JointTrajectory) -> MotorosMotionHandle:
        if self._active is not None and not self._active.done():
            raise MotorosError("a trajectory is still running; stop() it first")
        if not self.connected:
            self.connect()  # reconnect after a drop
        P = np.asarray(trajectory.positions, dtype=float)
        if P.ndim != 2 or P.shape[1] != self.n_joints or len(P) != len(trajectory.times):
            raise ValueError(f"MotorosArm.execute: trajectory positions have shape {P.shape}")
        q_now = self.joint_positions()
        gap = float(np.max(np.abs(P[0] - q_now)))
        if gap > self.start_tolerance_rad:
            raise ValueError(
                f"MotorosArm.execute: trajectory starts {gap:.4f} rad away from the robot"
            )
        self.check_ready()
        reply = self._command(Command.START_TRAJ_MODE)
        if reply.result != Result.SUCCESS:
            raise MotorosError(f"START_TRAJ_MODE refused: {reply.describe()}")
        handle = MotorosMotionHandle(self, trajectory)
        self._active = handle
        threading.Thread(target=self._run, args=(handle, q_now), daemon=True).start()
        return handle

    def stop(self) -> None:
        """STOP_MOTION: the controller stops and clears its queue; the motion ends cancelled."""
        if self._active is not None and not self._active.done():
            self._active.cancel()
        else:
            self._stop_motion()

    # -- streaming ------------------------------------------------------------------------------
    def _stream_indices(self, times: np.ndarray) -> list[int]:
        idx, next_t = [], self.point_period_s
        for i in range(1, len(times)):
            if times[i] >= next_t - 1e-9 or i == len(times) - 1:
                idx.append(i)
                next_t = times[i] + self.point_period_s
        return idx

    def _fault_reason(self) -> str | None:
        with self._state_lock:
            if self._link_error is not None:
                return self._link_error
            st = self._status
        if st is not None and (st.in_error == 1 or st.e_stopped == 1):
            return f"controller fault during motion: {describe_not_ready(st)}"
        return None

    def _wait_fault_reason(self, timeout_s: float) -> str | None:
        """The fault ROBOT_STATUS explains, waiting a little for the state port to tell it."""
        end = time.monotonic() + timeout_s
        while True:
            fault = self._fault_reason()
            if fault is not None or time.monotonic() >= end:
                return fault
            time.sleep(0.002)

    def _run(self, handle: MotorosMotionHandle, q_now: np.ndarray) -> None:
        try:
            outcome = self._stream(handle, q_now)
            if outcome is None:
                outcome = self._settle(handle)
        except MotorosError as e:
            outcome = (MotionStatus.FAULT, str(e))
        status, reason = outcome
        if status == MotionStatus.CANCELLED:
            self._settle_after_stop()
        if status != MotionStatus.FAULT or self._link_error is None:
            with contextlib.suppress(MotorosError):
                self._command(Command.STOP_TRAJ_MODE)
        handle._finish(status, reason)

    def _send_point(self, handle: MotorosMotionHandle, point: JointTrajPtFull) -> tuple | None:
        """Send one point, retrying on BUSY; None when accepted, else the outcome."""
        deadline = time.monotonic() + self.busy_timeout_s
        while True:
            if handle._cancel.is_set():
                return (MotionStatus.CANCELLED, "stopped (STOP_MOTION)")
            fault = self._fault_reason()
            if fault is not None:
                return (MotionStatus.FAULT, fault)
            reply = self._request(point)
            if reply.result == Result.SUCCESS:
                return None
            if reply.result == Result.BUSY and time.monotonic() < deadline:
                time.sleep(self.busy_retry_s)
                continue
            if handle._cancel.is_set():  # STOP_MOTION cleared the queue under this point
                return (MotionStatus.CANCELLED, "stopped (STOP_MOTION)")
            fault = self._wait_fault_reason(0.25 if reply.result in _STATE_RESULTS else 0.0)
            if fault is not None:
                return (MotionStatus.FAULT, fault)
            return (
                MotionStatus.FAULT,
                f"JOINT_TRAJ_PT_FULL {point.sequence} refused: {reply.describe()}",
            )

    def _stream(self, handle: MotorosMotionHandle, q_now: np.ndarray) -> tuple | None:
        traj = handle.trajectory
        V = np.asarray(traj.velocities, dtype=float)
        zero = np.zeros_like(q_now)
        first = JointTrajPtFull(self.group, 0, _VALID_TIME_POS_VEL, 0.0, q_now, zero)
        outcome = self._send_point(handle, first)
        if outcome is not None:
            return outcome
        for seq, i in enumerate(self._stream_indices(traj.times), start=1):
            v = np.zeros(self.n_joints) if i == len(traj.times) - 1 else V[i]
            p = JointTrajPtFull(
                self.group, seq, _VALID_TIME_POS_VEL, float(traj.times[i]), traj.positions[i], v
            )
            outcome = self._send_point(handle, p)
            if outcome is not None:
                return outcome
        return None

    def _settle(self, handle: MotorosMotionHandle) -> tuple:
        goal = np.asarray(handle.trajectory.positions[-1], dtype=float)
        deadline = handle.t_start + handle.trajectory.duration + self.settle_timeout_s
        while time.monotonic() < deadline:
            if handle._cancel.is_set():
                return (MotionStatus.CANCELLED, "stopped (STOP_MOTION)")
            fault = self._fault_reason()
            if fault is not None:
                return (MotionStatus.FAULT, fault)
            q = self._latest_q()
            with self._state_lock:
                st = self._status
            at_goal = q is not None and float(np.max(np.abs(q - goal))) <= self.goal_tolerance_rad
            if at_goal and st is not None and st.in_motion != 1:
                return (MotionStatus.SUCCEEDED, "reached the goal")
            time.sleep(0.002)
        return (MotionStatus.FAULT, "the robot did not reach the last point in time")

    def _settle_after_stop(self) -> None:
        end = time.monotonic() + self.settle_timeout_s
        while time.monotonic() < end:
            with self._state_lock:
                st = self._status
            if st is None or st.in_motion != 1:
                return
            time.sleep(0.002)
