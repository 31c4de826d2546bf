"""MotoROS simple-message codec (the subset the SIA5F on an FS100 needs).

Framing: int32 length (bytes that follow) | int32 msg_type | int32 comm_type |
int32 reply_type | body. Every field is 4 bytes (int32 or float32) in the
configured byte order (``"little"`` or ``"big"``; the FS100 needs the swap
relative to the DX100, so it is configuration, see
``shared/reference/motoman-interface.md``). Joint arrays are 10 wide; unused
joints are 0.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np

MAX_JOINTS = 10
HEADER_BYTES = 12


class MsgType:
    PING = 1
    ROBOT_STATUS = 13
    JOINT_TRAJ_PT_FULL = 14
    JOINT_FEEDBACK = 15
    MOTO_MOTION_CTRL = 2001
    MOTO_MOTION_REPLY = 2002


class CommType:
    TOPIC = 1
    SERVICE_REQUEST = 2
    SERVICE_REPLY = 3


class ReplyType:
    INVALID = 0
    SUCCESS = 1
    FAILURE = 2


class Command:
    CHECK_MOTION_READY = 200101
    CHECK_QUEUE_CNT = 200102
    STOP_MOTION = 200111
    START_SERVOS = 200112
    STOP_SERVOS = 200113
    RESET_ALARM = 200114
    START_TRAJ_MODE = 200121
    STOP_TRAJ_MODE = 200122
    DISCONNECT = 200130


class Result:
    SUCCESS = 0
    BUSY = 1
    FAILURE = 2
    INVALID = 3
    ALARM = 4
    NOT_READY = 5
    MP_FAILURE = 6


RESULT_NAMES = {
    0: "success",
    1: "busy",
    2: "failure",
    3: "invalid",
    4: "alarm",
    5: "not ready",
    6: "MotoPlus failure",
}

# Sub-codes (MotoROS's own numbering): 3000+ explain "invalid", 5000+ "not ready".
SUBCODE_NAMES = {
    3000: "invalid (unspecified)",
    3001: "invalid message size",
    3002: "invalid message header",
    3003: "invalid message type",
    3004: "invalid group number",
    3005: "invalid sequence number",
    3006: "invalid command",
    3007: "invalid data",
    3008: "invalid data: start position does not match the robot",
    3009: "invalid data: position",
    3010: "invalid data: speed",
    3011: "invalid data: acceleration",
    3012: "invalid data: insufficient trajectory data",
    3013: "invalid data: time",
    5000: "not ready (unspecified)",
    5001: "alarm active",
    5002: "error active",
    5003: "e-stop pressed",
    5004: "not in play mode",
    5005: "not in remote mode",
    5006: "servo power off",
    5007: "hold active",
    5008: "MotoROS job not started",
    5009: "MotoROS job not on the wait command",
    5010: "PFL active",
    5011: "increment move not ready",
}


class ProtocolError(RuntimeError):
    """A malformed or unexpected simple message."""


@dataclass(frozen=True)
class RobotStatus:
    drives_powered: int = -1
    e_stopped: int = -1
    error_code: int = -1
    in_error: int = -1
    in_motion: int = -1
    mode: int = -1  # 1 teach, 2 play
    motion_possible: int = -1


@dataclass(frozen=True)
class JointTrajPtFull:
    group: int
    sequence: int
    valid_fields: int  # 1 time, 2 position, 4 velocity, 8 acceleration
    time: float
    positions: np.ndarray = field(default_factory=lambda: np.zeros(MAX_JOINTS))
    velocities: np.ndarray = field(default_factory=lambda: np.zeros(MAX_JOINTS))
    accelerations: np.ndarray = field(default_factory=lambda: np.zeros(MAX_JOINTS))


@dataclass(frozen=True)
class JointFeedback:
    group: int
    valid_fields: int
    time: float
    positions: np.ndarray = field(default_factory=lambda: np.zeros(MAX_JOINTS))
    velocities: np.ndarray = field(default_factory=lambda: np.zeros(MAX_JOINTS))
    accelerations: np.ndarray = field(default_factory=lambda: np.zeros(MAX_JOINTS))


@dataclass(frozen=True)
class MotoMotionCtrl:
    group: int
    sequence: int
    command: int
    data: np.ndarray = field(default_factory=lambda: np.zeros(MAX_JOINTS))


@dataclass(frozen=True)
class MotoMotionReply:
    group: int
    sequence: int
    command: int
    result: int
    subcode: int
    data: np.ndarray = field(default_factory=lambda: np.zeros(MAX_JOINTS))

    def describe(self) -> str:
        name = RESULT_NAMES.get(self.result, f"result {self.result}")
        sub = SUBCODE_NAMES.get(self.subcode, "")
        return f"{name} (sub-code {self.subcode}{': ' + sub if sub else ''})"


@dataclass(frozen=True)
class Ping:
    pass


@dataclass(frozen=True)
class Message:
    """One decoded simple message: header fields and the body."""

    msg_type: int
    comm_type: int
    reply_type: int
    body: object


_ARRAYS = 3 * MAX_JOINTS
_FORMATS = {
    MsgType.PING: "",
    MsgType.ROBOT_STATUS: "7i",
    MsgType.JOINT_TRAJ_PT_FULL: f"3if{_ARRAYS}f",
    MsgType.JOINT_FEEDBACK: f"2if{_ARRAYS}f",
    MsgType.MOTO_MOTION_CTRL: f"3i{MAX_JOINTS}f",
    MsgType.MOTO_MOTION_REPLY: f"5i{MAX_JOINTS}f",
}
_TYPES = {
    Ping: MsgType.PING,
    RobotStatus: MsgType.ROBOT_STATUS,
    JointTrajPtFull: MsgType.JOINT_TRAJ_PT_FULL,
    JointFeedback: MsgType.JOINT_FEEDBACK,
    MotoMotionCtrl: MsgType.MOTO_MOTION_CTRL,
    MotoMotionReply: MsgType.MOTO_MOTION_REPLY,
}


def _prefix(byte_order: str) -> str:
    if byte_order == "little":
        return "<"
    if byte_order == "big":
        return ">"
    raise ValueError(f"byte_order must be 'little' or 'big', got {byte_order!r}")


def _joints(a: np.ndarray, what: str) -> list[float]:
    a = np.asarray(a, dtype=float).ravel()
    if len(a) > MAX_JOINTS:
        raise ValueError(f"{what} has {len(a)} joints; simple messages carry at most {MAX_JOINTS}")
    return np.pad(a, (0, MAX_JOINTS - len(a))).tolist()


def _values(body: object) -> list:
    if isinstance(body, Ping):
        return []
    if isinstance(body, RobotStatus):
        return [
            body.drives_powered,
            body.e_stopped,
            body.error_code,
            body.in_error,
            body.in_motion,
            body.mode,
            body.motion_possible,
        ]
    if isinstance(body, JointTrajPtFull):
        return [
            body.group,
            body.sequence,
            body.valid_fields,
            body.time,
            *_joints(body.positions, "positions"),
            *_joints(body.velocities, "velocities"),
            *_joints(body.accelerations, "accelerations"),
        ]
    if isinstance(body, JointFeedback):
        return [
            body.group,
            body.valid_fields,
            body.time,
            *_joints(body.positions, "positions"),
            *_joints(body.velocities, "velocities"),
            *_joints(body.accelerations, "accelerations"),
        ]
    if isinstance(body, MotoMotionCtrl):
        return [body.group, body.sequence, body.command, *_joints(body.data, "data")]
    if isinstance(body, MotoMotionReply):
        return [
            body.group,
            body.sequence,
            body.command,
            body.result,
            body.subcode,
            *_joints(body.data, "data"),
        ]
    raise TypeError(f"cannot encode {type(body).__name__} as a simple message")


def encode(
    body: object,
    byte_order: str,
    comm_type: int = CommType.TOPIC,
    reply_type: int = ReplyType.INVALID,
) -> bytes:
    """Length prefix + header + body of one message."""
    p = _prefix(byte_order)
    msg_type = _TYPES.get(type(body))
    if msg_type is None:
        raise TypeError(f"cannot encode {type(body).__name__} as a simple message")
    payload = struct.pack(p + _FORMATS[msg_type], *_values(body))
    header = struct.pack(p + "3i", msg_type, comm_type, reply_type)
    return struct.pack(p + "i", HEADER_BYTES + len(payload)) + header + payload


def decode(frame: bytes, byte_order: str) -> Message:
    """Decode header + body (the bytes after the length prefix)."""
    p = _prefix(byte_order)
    if len(frame) < HEADER_BYTES:
        raise ProtocolError(f"simple message of {len(frame)} bytes is shorter than its header")
    msg_type, comm_type, reply_type = struct.unpack(p + "3i", frame[:HEADER_BYTES])
    fmt = _FORMATS.get(msg_type)
    if fmt is None:
        raise ProtocolError(f"unknown simple-message type {msg_type}")
    size = struct.calcsize(p + fmt)
    body_bytes = frame[HEADER_BYTES:]
    if len(body_bytes) != size:
        raise ProtocolError(
            f"message type {msg_type} has a {len(body_bytes)}-byte body, expected {size}"
        )
    v = struct.unpack(p + fmt, body_bytes)
    body: object
    if msg_type == MsgType.PING:
        body = Ping()
    elif msg_type == MsgType.ROBOT_STATUS:
        body = RobotStatus(*v)
    elif msg_type == MsgType.JOINT_TRAJ_PT_FULL:
        a = np.asarray(v[4:], dtype=float).reshape(3, MAX_JOINTS)
        body = JointTrajPtFull(v[0], v[1], v[2], float(v[3]), a[0], a[1], a[2])
    elif msg_type == MsgType.JOINT_FEEDBACK:
        a = np.asarray(v[3:], dtype=float).reshape(3, MAX_JOINTS)
        body = JointFeedback(v[0], v[1], float(v[2]), a[0], a[1], a[2])
    elif msg_type == MsgType.MOTO_MOTION_CTRL:
        body = MotoMotionCtrl(v[0], v[1], v[2], np.asarray(v[3:], dtype=float))
    else:
        body = MotoMotionReply(v[0], v[1], v[2], v[3], v[4], np.asarray(v[5:], dtype=float))
    return Message(msg_type, comm_type, reply_type, body)


def length_of(prefix: bytes, byte_order: str) -> int:
    """The byte count a 4-byte length prefix announces (sanity-checked)."""
    (n,) = struct.unpack(_prefix(byte_order) + "i", prefix)
    if not HEADER_BYTES <= n <= 4096:
        raise ProtocolError(f"simple-message length prefix {n} is implausible (wrong byte order?)")
    return n


class MessageStream:
    """Reads whole simple messages from a socket (blocking, with the socket's timeout)."""

    def __init__(self, sock, byte_order: str) -> None:
        self.sock = sock
        self.byte_order = byte_order
        _prefix(byte_order)

    def _read_exact(self, n: int) -> bytes:
        chunks = []
        while n > 0:
            chunk = self.sock.recv(n)
            if not chunk:
                raise ConnectionError("the peer closed the connection")
            chunks.append(chunk)
            n -= len(chunk)
        return b"".join(chunks)

    def read(self) -> Message:
        n = length_of(self._read_exact(4), self.byte_order)
        return decode(self._read_exact(n), self.byte_order)

    def send(self, body: object, comm_type: int = CommType.TOPIC, reply_type: int = 0) -> None:
        self.sock.sendall(encode(body, self.byte_order, comm_type, reply_type))
