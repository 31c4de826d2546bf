"""MotorosArm against the MotoROS emulator on 127.0.0.1, both byte orders, with faults."""

from __future__ import annotations

import socket
import struct
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from robot.interfaces import Arm, MotionStatus
from robot.kinematics import SIA5F
from robot.motoros.client import MotorosArm, MotorosError
from robot.motoros.messages import (
    Command,
    CommType,
    JointFeedback,
    JointTrajPtFull,
    MotoMotionReply,
    ProtocolError,
    RobotStatus,
    decode,
    encode,
    length_of,
)
from robot.sim.arm import NOMINAL_Q_HOME, NOMINAL_TOOL_FRAMES
from robot.trajectory import TrajectoryPlanner

sys.path.insert(0, str(Path(__file__).parent))
from motoros_emulator import MotorosEmulator  # noqa: E402

pytestmark = pytest.mark.timeout(30)
ARM = SIA5F(tool_frames=NOMINAL_TOOL_FRAMES)
PLANNER = TrajectoryPlanner(ARM)
BYTE_ORDERS = ["little", "big"]


@pytest.fixture(params=BYTE_ORDERS)
def cell(request):
    emu = MotorosEmulator(request.param, q_start=NOMINAL_Q_HOME, queue_limit=4).start()
    arm = MotorosArm(
        "127.0.0.1",
        emu.motion_port,
        emu.state_port,
        byte_order=request.param,
        reply_timeout_s=0.5,
        connect_timeout_s=1.0,
        settle_timeout_s=1.0,
        point_period_s=0.02,
    )
    arm.connect()
    yield emu, arm
    arm.close()
    emu.stop()


def _wait_for(condition, timeout_s: float = 1.0) -> None:
    end = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < end, "condition not met in time"
        time.sleep(0.005)


def _short_move(arm: MotorosArm, dq: float = 0.15):
    q0 = arm.joint_positions()
    return PLANNER.point_to_point(q0, q0 + np.array([dq, -dq, 0, dq, 0, dq, -dq]))


# -- codec ------------------------------------------------------------------------------------
@pytest.mark.parametrize("order", BYTE_ORDERS)
def test_codec_round_trips_every_message(order) -> None:
    msgs = [
        RobotStatus(1, 0, 0, 0, 1, 2, 1),
        JointTrajPtFull(0, 5, 7, 0.25, np.arange(7.0), np.ones(7), np.zeros(7)),
        JointFeedback(0, 6, 1.5, -np.arange(7.0), np.ones(7)),
        MotoMotionReply(0, 3, Command.START_TRAJ_MODE, 5, 5003),
    ]
    for body in msgs:
        raw = encode(body, order, CommType.SERVICE_REQUEST)
        assert length_of(raw[:4], order) == len(raw) - 4
        back = decode(raw[4:], order)
        assert back.comm_type == CommType.SERVICE_REQUEST
        for name, value in vars(body).items():
            got = np.atleast_1d(getattr(back.body, name))
            value = np.atleast_1d(value)
            np.testing.assert_allclose(got[: len(value)], value, rtol=1e-6)
            assert not np.any(got[len(value) :])  # unused joints are 0


def test_byte_order_is_on_the_wire() -> None:
    raw = encode(RobotStatus(1, 0, 0, 0, 0, 2, 1), "big")
    assert raw[:4] == struct.pack(">i", 12 + 28)
    assert raw[4:8] == struct.pack(">i", 13)
    with pytest.raises(ProtocolError, match="wrong byte order"):
        length_of(raw[:4], "little")
    with pytest.raises(ValueError, match="byte_order"):
        MotorosArm("127.0.0.1", byte_order="middle")


# -- client against the emulator --------------------------------------------------------------
def test_streams_a_trajectory_with_busy_retries(cell) -> None:
    emu, arm = cell
    assert isinstance(arm, Arm)
    traj = _short_move(arm)
    h = arm.execute(traj)
    assert h.wait(traj.duration + 3.0)
    r = h.result()
    assert r.status == MotionStatus.SUCCEEDED, r.reason
    np.testing.assert_allclose(arm.joint_positions(), traj.positions[-1], atol=1e-5)
    # protocol: point 0 = the current position at t = 0, consecutive sequences, times rising
    pts = emu.points
    assert pts[0].sequence == 0 and pts[0].time == 0.0
    np.testing.assert_allclose(pts[0].positions[:7], traj.positions[0], atol=1e-6)
    assert [p.sequence for p in pts] == list(range(len(pts)))
    assert np.all(np.diff([p.time for p in pts]) > 0)
    assert pts[-1].time == pytest.approx(traj.duration, abs=1e-6)
    assert emu.busy_replies > 0  # the 4-point queue filled and the client retried
    assert emu.commands[-1] == Command.STOP_TRAJ_MODE
    assert Command.START_TRAJ_MODE in emu.commands


@pytest.mark.parametrize(
    "state, message",
    [
        ({"e_stopped": True}, "e-stop is pressed"),
        ({"in_error": True, "error_code": 4107}, "alarm 4107 is active"),
        ({"drives_powered": False}, "servo power is off"),
        ({"mode": 1}, "teach mode"),
    ],
)
def test_not_ready_states_are_refused_naming_the_state(cell, state, message) -> None:
    emu, arm = cell
    for k, v in state.items():
        setattr(emu, k, v)
    _wait_for(lambda: arm.robot_status().motion_possible == 0)
    with pytest.raises(MotorosError, match=message):
        arm.execute(_short_move(arm))
    assert emu.points == []


def test_check_motion_ready_sub_code_is_named(cell) -> None:
    emu, arm = cell
    emu.hold = True
    with pytest.raises(MotorosError, match=r"not ready \(sub-code 5007: hold active\)"):
        arm.execute(_short_move(arm))
    assert emu.points == [] and Command.START_TRAJ_MODE not in emu.commands


def test_connection_dropped_mid_trajectory_is_a_fault_then_reconnects(cell) -> None:
    emu, arm = cell
    emu.drop_after_points = 3
    traj = _short_move(arm)
    h = arm.execute(traj)
    assert h.wait(traj.duration + 3.0)
    r = h.result()
    assert r.status == MotionStatus.FAULT
    assert "connection to the controller lost" in r.reason
    # reading the joints reconnects (no stale state), the next motion runs from there
    q = arm.joint_positions()
    _wait_for(lambda: emu.connections == 2)  # the emulator accepts the motion socket
    np.testing.assert_allclose(q, emu.q, atol=1e-6)
    traj2 = _short_move(arm, -0.05)
    h2 = arm.execute(traj2)
    assert h2.wait(traj2.duration + 3.0)
    assert h2.result().status == MotionStatus.SUCCEEDED, h2.result().reason
    assert emu.connections == 2


def test_alarm_mid_motion_is_a_fault_naming_the_alarm(cell) -> None:
    emu, arm = cell
    emu.alarm_after_points = 3
    traj = _short_move(arm)
    h = arm.execute(traj)
    assert h.wait(traj.duration + 3.0)
    r = h.result()
    assert r.status == MotionStatus.FAULT
    assert "alarm 4107" in r.reason
    assert np.max(np.abs(arm.joint_positions() - traj.positions[-1])) > 1e-2  # it halted
    with pytest.raises(MotorosError, match="alarm 4107"):
        arm.execute(_short_move(arm))


def test_stop_sends_stop_motion_and_cancels(cell) -> None:
    emu, arm = cell
    traj = _short_move(arm, 0.4)
    h = arm.execute(traj)
    time.sleep(traj.duration / 3)
    arm.stop()
    assert h.wait(2.0)
    assert h.result().status == MotionStatus.CANCELLED
    assert Command.STOP_MOTION in emu.commands
    q = arm.joint_positions()
    time.sleep(0.05)
    np.testing.assert_allclose(arm.joint_positions(), q)  # at rest
    assert np.max(np.abs(q - traj.positions[-1])) > 0.05


def test_connect_to_nothing_names_the_address() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(MotorosError, match=f"127.0.0.1 \\(ports {port}"):
        MotorosArm("127.0.0.1", port, port, connect_timeout_s=0.2).connect()


class _FeedbackSurface:
    """Tactile stand-in: "touch" once the pad, at the arm's fed-back joints, is below z."""

    def __init__(self, arm: MotorosArm, surface_z: float) -> None:
        self.arm, self.surface_z = arm, surface_z

    def latest(self):
        from robot.interfaces import TactileFrame

        depth = max(0.0, self.surface_z - ARM.fk(self.arm.joint_positions(), "pad")[2, 3])
        m = np.full((6, 2), depth)
        return TactileFrame(time.monotonic(), m, m)


@pytest.mark.parametrize("order", BYTE_ORDERS)
def test_motion_controller_guarded_move_runs_on_the_motoros_arm(order) -> None:
    from robot.clock import WallClock
    from robot.motion import MotionController
    from robot.safety import SafetyEnvelope

    emu = MotorosEmulator(order, q_start=NOMINAL_Q_HOME, feedback_period_s=0.002).start()
    arm = MotorosArm("127.0.0.1", emu.motion_port, emu.state_port, byte_order=order)
    try:
        arm.connect()
        z0 = ARM.fk(NOMINAL_Q_HOME, "pad")[2, 3]
        tactile = _FeedbackSurface(arm, z0 - 0.004)
        mc = MotionController(arm, ARM, SafetyEnvelope(ARM), WallClock(), tactile)
        h = mc.guarded_move([0, 0, -1], 0.02, 0.015, lambda f: f.deformation_m.max() > 0)
        end = time.monotonic() + 5.0
        while not h.done() and time.monotonic() < end:
            time.sleep(0.005)
        r = h.result()
        assert r.status == MotionStatus.TRIGGERED, r.reason
        assert Command.STOP_MOTION in emu.commands
        # stopped by STOP_MOTION soon after the pad crossed 4 mm, well before the 15 mm
        # (wall-clock latencies: the bounds leave room for a loaded CI machine)
        assert 0.004 <= r.extra["trigger_travel_m"] < 0.006
        assert r.extra["trigger_travel_m"] <= r.extra["travel_m"] < 0.008
    finally:
        arm.close()
        emu.stop()


def test_a_retract_right_after_a_cancel_waits_for_the_controller_to_settle() -> None:
    from robot.clock import WallClock
    from robot.motion import MotionController
    from robot.safety import SafetyEnvelope

    emu = MotorosEmulator("big", q_start=NOMINAL_Q_HOME).start()
    arm = MotorosArm("127.0.0.1", emu.motion_port, emu.state_port, byte_order="big")
    try:
        arm.connect()
        mc = MotionController(arm, ARM, SafetyEnvelope(ARM), WallClock())
        first = mc.move_joints(NOMINAL_Q_HOME + np.array([0.3, 0.0, 0.0, 0.1, 0.0, 0.1, 0.3]))
        time.sleep(0.15)
        first.cancel()
        back = mc.move_joints(NOMINAL_Q_HOME)  # no "trajectory still running" error
        _wait_for(back.done, timeout_s=5.0)
        assert first.result().status == MotionStatus.CANCELLED
        assert back.result().status == MotionStatus.SUCCEEDED, back.result().reason
        np.testing.assert_allclose(arm.joint_positions(), NOMINAL_Q_HOME, atol=1e-5)
    finally:
        arm.close()
        emu.stop()
