"""A MotoROS (FS100) emulator on 127.0.0.1 for the client's tests.

It implements the subset of the controller side that :mod:`robot.motoros.client`
uses, faithfully to the simple-message protocol:

* motion port: MOTO_MOTION_CTRL requests (check motion ready, check queue
  count, start/stop trajectory mode, stop motion, start/stop servos, reset
  alarm) and JOINT_TRAJ_PT_FULL requests, each answered by a
  MOTO_MOTION_REPLY (comm type service reply). Points go into a queue of
  ``queue_limit`` entries; a full queue answers BUSY. Sequence 0 must equal
  the current position; sequences are consecutive; times increase.
  Not-ready states answer NOT_READY with MotoROS's sub-codes (5001 alarm,
  5003 e-stop, 5004 not in play, 5006 servo off).
* state port: JOINT_FEEDBACK and ROBOT_STATUS topics every ``feedback_period_s``.
* the robot: joints interpolate linearly between the queued points by their
  time stamps (robot time starts when point 0 arrives), points leave the queue
  as they are passed.
* faults: ``drop_after_points`` closes both connections after that many points
  (the controller dropping the link mid-trajectory); ``alarm_after_points``
  raises an alarm (motion halts, queue cleared) after that many points.

Byte order (``"little"``/``"big"``) applies to every field, length prefix included.
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
import time

import numpy as np

from robot.motoros.messages import (
    MAX_JOINTS,
    Command,
    CommType,
    JointFeedback,
    JointTrajPtFull,
    MessageStream,
    MotoMotionCtrl,
    MotoMotionReply,
    MsgType,
    ReplyType,
    Result,
    RobotStatus,
)


class MotorosEmulator:
    """FS100 running MotoROS, as far as the client can tell (see module docstring)."""

    def __init__(
        self,
        byte_order: str = "little",
        q_start: np.ndarray | None = None,
        n_joints: int = 7,
        queue_limit: int = 200,
        feedback_period_s: float = 0.005,
        start_tolerance_rad: float = 1e-3,
    ) -> None:
        self.byte_order = byte_order
        self.n_joints = n_joints
        self.queue_limit = queue_limit
        self.feedback_period_s = feedback_period_s
        self.start_tolerance_rad = start_tolerance_rad
        self.q = np.zeros(n_joints) if q_start is None else np.asarray(q_start, float).copy()
        self.v = np.zeros(n_joints)
        # controller state
        self.drives_powered = True
        self.e_stopped = False
        self.mode = 2  # play
        self.error_code = 0
        self.in_error = False
        self.hold = False  # HOLD pressed: CHECK_MOTION_READY says 5007 (ROBOT_STATUS has no field)
        self.traj_mode = False
        # faults
        self.drop_after_points: int | None = None
        self.alarm_after_points: int | None = None
        self.alarm_code = 4107
        # bookkeeping for tests
        self.points: list[JointTrajPtFull] = []
        self.commands: list[int] = []
        self.busy_replies = 0
        self.connections = 0
        # internals
        self._queue: list[JointTrajPtFull] = []
        self._last: JointTrajPtFull | None = None
        self._next_seq = 0
        self._t0: float | None = None
        self._lock = threading.RLock()
        self._running = False
        self._threads: list[threading.Thread] = []
        self._clients: dict[str, socket.socket | None] = {"motion": None, "state": None}
        self._listeners: dict[str, socket.socket] = {}

    # -- life cycle ---------------------------------------------------------------------------
    def start(self) -> MotorosEmulator:
        self._running = True
        for name in ("motion", "state"):
            srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            srv.bind(("127.0.0.1", 0))
            srv.listen(1)
            srv.settimeout(0.05)
            self._listeners[name] = srv
        for target in (self._serve_motion, self._serve_state, self._integrate):
            th = threading.Thread(target=target, daemon=True, name=f"emulator-{target.__name__}")
            th.start()
            self._threads.append(th)
        return self

    def stop(self) -> None:
        self._running = False
        for th in self._threads:
            th.join(timeout=2.0)
        self.drop_connections()
        for srv in self._listeners.values():
            srv.close()

    @property
    def motion_port(self) -> int:
        return self._listeners["motion"].getsockname()[1]

    @property
    def state_port(self) -> int:
        return self._listeners["state"].getsockname()[1]

    def drop_connections(self) -> None:
        """Close both client connections, as a controller reboot or cable pull does."""
        with self._lock:
            for name, sock in self._clients.items():
                if sock is not None:
                    with contextlib.suppress(OSError):
                        sock.shutdown(socket.SHUT_RDWR)
                    sock.close()
                    self._clients[name] = None
            self._halt()
            self.traj_mode = False

    def raise_alarm(self, code: int | None = None) -> None:
        with self._lock:
            self.in_error = True
            self.error_code = self.alarm_code if code is None else code
            self._halt()
            self.traj_mode = False

    # -- robot ----------------------------------------------------------------------------------
    def _robot_time(self) -> float:
        return 0.0 if self._t0 is None else time.monotonic() - self._t0

    def _halt(self) -> None:
        self._queue.clear()
        self._last = None
        self._t0 = None
        self._next_seq = 0
        self.v[:] = 0.0

    def in_motion(self) -> bool:
        return bool(self._queue)

    def _integrate(self) -> None:
        while self._running:
            with self._lock:
                if self._t0 is not None and self._last is not None:
                    t = self._robot_time()
                    while self._queue and self._queue[0].time <= t:
                        self._last = self._queue.pop(0)
                    if self._queue:
                        a, b = self._last, self._queue[0]
                        w = (t - a.time) / max(b.time - a.time, 1e-9)
                        pa, pb = a.positions[: self.n_joints], b.positions[: self.n_joints]
                        self.q = pa + w * (pb - pa)
                        self.v = (pb - pa) / max(b.time - a.time, 1e-9)
                    else:
                        self.q = self._last.positions[: self.n_joints].copy()
                        self.v[:] = 0.0
            time.sleep(0.0005)

    def _not_ready_subcode(self) -> int | None:
        if self.in_error:
            return 5001
        if self.e_stopped:
            return 5003
        if self.mode != 2:
            return 5004
        if not self.drives_powered:
            return 5006
        if self.hold:
            return 5007
        return None

    # -- state port -----------------------------------------------------------------------------
    def _serve_state(self) -> None:
        while self._running:
            sock = self._accept("state")
            if sock is None:
                continue
            stream = MessageStream(sock, self.byte_order)
            try:
                while self._running and self._clients["state"] is sock:
                    with self._lock:
                        t = self._robot_time()
                        fb = JointFeedback(0, 2 | 4, t, self.q.copy(), self.v.copy())
                        st = self._status()
                    stream.send(fb, CommType.TOPIC)
                    stream.send(st, CommType.TOPIC)
                    time.sleep(self.feedback_period_s)
            except OSError:
                pass
            self._forget("state", sock)

    def _status(self) -> RobotStatus:
        ready = self._not_ready_subcode() in (None, 5007)
        return RobotStatus(
            drives_powered=int(self.drives_powered),
            e_stopped=int(self.e_stopped),
            error_code=self.error_code,
            in_error=int(self.in_error),
            in_motion=int(self.in_motion()),
            mode=self.mode,
            motion_possible=int(ready),
        )

    # -- motion port ----------------------------------------------------------------------------
    def _serve_motion(self) -> None:
        while self._running:
            sock = self._accept("motion")
            if sock is None:
                continue
            self.connections += 1
            sock.settimeout(2.0)
            stream = MessageStream(sock, self.byte_order)
            while self._running and self._clients["motion"] is sock:
                try:
                    readable, _, _ = select.select([sock], [], [], 0.05)
                    if not readable:
                        continue
                    msg = stream.read()
                except (OSError, ConnectionError, ValueError):
                    break
                reply = self._handle(msg.body)
                if reply is None:
                    continue
                try:
                    stream.send(reply, CommType.SERVICE_REPLY, ReplyType.SUCCESS)
                except OSError:
                    break
                self._after_point_faults()
            self._forget("motion", sock)
            with self._lock:  # MotoROS stops the motion when the motion client goes away
                self._halt()
                self.traj_mode = False

    def _accept(self, name: str) -> socket.socket | None:
        try:
            sock, _ = self._listeners[name].accept()
        except (TimeoutError, OSError):
            return None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        with self._lock:
            self._clients[name] = sock
        return sock

    def _forget(self, name: str, sock: socket.socket) -> None:
        with self._lock:
            if self._clients[name] is sock:
                self._clients[name] = None
        with contextlib.suppress(OSError):
            sock.close()

    def _reply(self, req, result: int, subcode: int = 0, data=None) -> MotoMotionReply:
        d = np.zeros(MAX_JOINTS) if data is None else np.asarray(data, float)
        cmd = req.command if isinstance(req, MotoMotionCtrl) else MsgType.JOINT_TRAJ_PT_FULL
        return MotoMotionReply(req.group, req.sequence, cmd, result, subcode, d)

    def _handle(self, body) -> MotoMotionReply | None:
        with self._lock:
            if isinstance(body, MotoMotionCtrl):
                return self._handle_ctrl(body)
            if isinstance(body, JointTrajPtFull):
                return self._handle_point(body)
        return None

    def _handle_ctrl(self, req: MotoMotionCtrl) -> MotoMotionReply:
        self.commands.append(req.command)
        c = req.command
        not_ready = self._not_ready_subcode()
        if c == Command.CHECK_MOTION_READY:
            if not_ready is not None:
                return self._reply(req, Result.NOT_READY, not_ready)
            return self._reply(req, Result.SUCCESS)
        if c == Command.CHECK_QUEUE_CNT:
            return self._reply(req, Result.SUCCESS, 0, [len(self._queue)])
        if c == Command.START_TRAJ_MODE:
            if not_ready is not None:
                return self._reply(req, Result.NOT_READY, not_ready)
            self.traj_mode = True
            self._halt()
            return self._reply(req, Result.SUCCESS)
        if c in (Command.STOP_TRAJ_MODE, Command.STOP_MOTION):
            self._halt()
            if c == Command.STOP_TRAJ_MODE:
                self.traj_mode = False
            return self._reply(req, Result.SUCCESS)
        if c == Command.START_SERVOS:
            self.drives_powered = True
            return self._reply(req, Result.SUCCESS)
        if c == Command.STOP_SERVOS:
            self.drives_powered = False
            self._halt()
            return self._reply(req, Result.SUCCESS)
        if c == Command.RESET_ALARM:
            self.in_error, self.error_code = False, 0
            return self._reply(req, Result.SUCCESS)
        return self._reply(req, Result.INVALID, 3006)

    def _handle_point(self, p: JointTrajPtFull) -> MotoMotionReply:
        if self.in_error:
            return self._reply(p, Result.ALARM, 5001)
        not_ready = self._not_ready_subcode()
        if not_ready is not None:
            return self._reply(p, Result.NOT_READY, not_ready)
        if not self.traj_mode:
            return self._reply(p, Result.NOT_READY, 5000)
        if p.sequence != self._next_seq:
            return self._reply(p, Result.INVALID, 3005)
        if len(self._queue) >= self.queue_limit:
            self.busy_replies += 1
            return self._reply(p, Result.BUSY)
        if p.sequence == 0:
            gap = np.max(np.abs(p.positions[: self.n_joints] - self.q))
            if gap > self.start_tolerance_rad or p.time != 0.0:
                return self._reply(p, Result.INVALID, 3008)
            self._last = p
            self._t0 = time.monotonic()
        else:
            previous = self._queue[-1] if self._queue else self._last
            if previous is None or p.time <= previous.time:
                return self._reply(p, Result.INVALID, 3013)
            self._queue.append(p)
        self._next_seq += 1
        self.points.append(p)
        return self._reply(p, Result.SUCCESS)

    def _after_point_faults(self) -> None:
        n = len(self.points)
        if self.drop_after_points is not None and n >= self.drop_after_points:
            self.drop_after_points = None
            self.drop_connections()
        if self.alarm_after_points is not None and n >= self.alarm_after_points:
            self.alarm_after_points = None
            self.raise_alarm()
