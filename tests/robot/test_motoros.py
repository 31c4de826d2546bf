"""MotorosArm against the FS100/MotoROS emulator on 127.0.0.1, both byte orders, with faults.

Each of issue 12's six findings has a test here (named in its docstring).
"""

from __future__ import annotations

import socket
import struct
import time

import numpy as np
import pytest

from robot.device import Device
from robot.interfaces import Arm, MotionStatus
from robot.kinematics import SIA5F
from robot.motoros.client import MotorosArm, MotorosError
from robot.motoros.emulator import MotorosEmulator
from robot.motoros.messages import (
    FS100_BYTE_ORDER,
    SUBCODE_NAMES,
    Command,
    CommType,
    JointFeedback,
    JointFeedbackEx,
    JointTrajPtFull,
    MotoMotionReply,
    ProtocolError,
    RobotStatus,
    UnknownMessage,
    decode,
    encode,
    length_of,
)
from robot.sim.arm import NOMINAL_Q_HOME, NOMINAL_TOOL_FRAMES
from robot.trajectory import TrajectoryPlanner

pytestmark = pytest.mark.timeout(30)
ARM = SIA5F(tool_frames=NOMINAL_TOOL_FRAMES)
PLANNER = TrajectoryPlanner(ARM)
BYTE_ORDERS = ["big", "little"]


def _arm(emu: MotorosEmulator, **kw) -> MotorosArm:
    kw = {"reply_timeout_s": 0.5, "connect_timeout_s": 1.0, "settle_timeout_s": 1.0} | kw
    return MotorosArm("127.0.0.1", emu.motion_port, emu.state_port, byte_order=emu.byte_order, **kw)


@pytest.fixture(params=BYTE_ORDERS)
def cell(request):
    emu = MotorosEmulator(request.param, q_start=NOMINAL_Q_HOME, servo_on_delay_s=0.2).start()
    arm = _arm(emu)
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


def _run(arm: MotorosArm, traj, slack_s: float = 3.0):
    h = arm.execute(traj)
    assert h.wait(traj.duration + slack_s)
    return h.result()


# -- codec ------------------------------------------------------------------------------------
@pytest.mark.parametrize("order", BYTE_ORDERS)
def test_codec_round_trips_every_message(order) -> None:
    fb = JointFeedback(1, 6, 1.5, -np.arange(7.0), np.ones(7))
    msgs = [
        RobotStatus(1, 0, 0, 0, 1, 2, 1),
        JointTrajPtFull(0, 5, 7, 0.25, np.arange(7.0), np.ones(7), np.zeros(7)),
        fb,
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
    ex = decode(encode(JointFeedbackEx((fb, fb)), order)[4:], order).body
    assert isinstance(ex, JointFeedbackEx) and [g.group for g in ex.groups] == [1, 1]
    np.testing.assert_allclose(ex.groups[1].positions[:7], fb.positions)


def test_sub_codes_are_numbered_as_simple_message_h() -> None:
    """Finding 2: 3010 DATA … 3017 TOOLNO; 5010 SKILLSEND, 5011 PFL, 5012 INC_MOVE_ERROR."""
    expect = {
        3010: "invalid data",
        3011: "start position",
        3012: "position",
        3013: "speed",
        3014: "acceleration",
        3015: "insufficient",
        3016: "time",
        3017: "tool number",
        5010: "SKILLSEND",
        5011: "PFL",
        5012: "increment move error",
        5006: "servo off",
        5007: "hold",
        5003: "e-stop",
    }
    for code, word in expect.items():
        assert word in SUBCODE_NAMES[code], code
    assert not {3007, 3008, 3009} & SUBCODE_NAMES.keys()
    r = MotoMotionReply(0, 1, 14, 3, 3013)
    assert r.describe() == "invalid (sub-code 3013: invalid data: speed)"


def test_byte_order_is_on_the_wire_and_defaults_to_the_fs100s() -> None:
    raw = encode(RobotStatus(1, 0, 0, 0, 0, 2, 1), "big")
    assert raw[:4] == struct.pack(">i", 12 + 28)
    assert raw[4:8] == struct.pack(">i", 13)
    with pytest.raises(ProtocolError, match="wrong byte order"):
        length_of(raw[:4], "little")
    with pytest.raises(ValueError, match="byte_order"):
        MotorosArm("127.0.0.1", byte_order="middle")
    assert FS100_BYTE_ORDER == "big" and MotorosArm("127.0.0.1").byte_order == "big"


def test_unknown_types_decode_instead_of_failing() -> None:
    raw = struct.pack(">4i", 12 + 4, 2099, 1, 0) + b"abcd"
    m = decode(raw[4:], "big")
    assert m.body == UnknownMessage(2099, b"abcd")


# -- life cycle -------------------------------------------------------------------------------
def test_the_arm_is_a_device_and_connect_sends_stop_motion_first(cell) -> None:
    """Finding 5 (first half): STOP_MOTION is the first request of every connection."""
    emu, arm = cell
    assert isinstance(arm, Device) and isinstance(arm, Arm) and arm.is_connected
    assert emu.commands_received(connection=1) == [Command.STOP_MOTION]
    arm.close()
    assert not arm.is_connected
    arm.close()  # idempotent
    arm.connect()
    assert emu.commands_received(connection=2)[0] == Command.STOP_MOTION


def test_a_controller_at_rest_is_enabled_first_then_checked(cell) -> None:
    """Finding 1: servo power off and motion not possible is the normal state at rest."""
    emu, arm = cell
    st = arm.robot_status()
    assert (st.drives_powered, st.motion_possible) == (0, 0)
    r = _run(arm, _short_move(arm))
    assert r.status == MotionStatus.SUCCEEDED, r.reason
    assert emu.commands_received(connection=1)[:3] == [
        Command.STOP_MOTION,
        Command.START_TRAJ_MODE,
        Command.CHECK_MOTION_READY,
    ]
    assert emu.servo and emu.motion_possible


def test_trajectory_mode_stays_on_across_motions_and_ends_with_the_task(cell) -> None:
    """Finding 1 (second half) and 6 (the STOP_TRAJ_MODE reply is checked)."""
    emu, arm = cell
    for dq in (0.1, -0.1, 0.05):
        r = _run(arm, _short_move(arm, dq))
        assert r.status == MotionStatus.SUCCEEDED, r.reason
    cmds = emu.commands_received()
    assert cmds.count(Command.START_TRAJ_MODE) == 1
    assert Command.STOP_TRAJ_MODE not in cmds
    arm.close()
    assert emu.commands_received()[-1] == Command.STOP_TRAJ_MODE
    assert not emu.motion_possible


def test_a_refused_stop_traj_mode_raises(cell) -> None:
    emu, arm = cell
    arm.settle_timeout_s = 0.05
    traj = _short_move(arm, 0.4)
    h = arm.execute(traj)
    _wait_for(lambda: emu.queue_count() > 0)
    with pytest.raises(MotorosError, match="refused STOP_TRAJ_MODE: failure"):
        arm.end_trajectory_mode()
    arm.stop()
    assert h.wait(2.0)


def test_start_traj_mode_waits_for_servo_power_past_the_reply_timeout() -> None:
    """Finding 3: START_TRAJ_MODE blocks while servos power up; its own timeout (>= 6 s)."""
    with pytest.raises(ValueError, match=">= 6 s"):
        MotorosArm("127.0.0.1", start_traj_timeout_s=2.0)
    with MotorosEmulator(q_start=NOMINAL_Q_HOME, servo_on_delay_s=1.2) as emu:
        arm = _arm(emu, reply_timeout_s=0.3)
        with arm:
            t0 = time.monotonic()
            r = _run(arm, _short_move(arm, 0.05))
            assert r.status == MotionStatus.SUCCEEDED, r.reason
            assert time.monotonic() - t0 >= 1.2


def test_streams_a_trajectory_with_busy_as_the_normal_answer(cell) -> None:
    """Finding 6: one point held at a time → most points are answered BUSY and resent."""
    emu, arm = cell
    traj = _short_move(arm)
    r = _run(arm, traj)
    assert r.status == MotionStatus.SUCCEEDED, r.reason
    np.testing.assert_allclose(arm.joint_positions(), traj.positions[-1], atol=1e-5)
    pts = emu.points_received()
    assert pts[0].sequence == 0 and pts[0].time == 0.0
    np.testing.assert_allclose(pts[0].positions[:7], traj.positions[0], atol=1e-6)
    seqs = sorted(set(p.sequence for p in pts))
    assert seqs == list(range(len(seqs)))
    assert pts[-1].time == pytest.approx(traj.duration, abs=1e-6)
    assert emu.busy_replies > len(seqs) / 2


def test_state_stream_rate_is_measured(cell) -> None:
    """The client's rate is the controller's: compared with what the emulator really sent
    over the same second (about 40 Hz; less on a loaded machine, whose thread runs late)."""
    emu, arm = cell
    time.sleep(0.2)
    n0, t0 = emu.state_messages, time.monotonic()
    time.sleep(1.0)
    sent = (emu.state_messages - n0) / (time.monotonic() - t0)
    assert 20 <= sent <= 45
    assert arm.feedback_rate_hz() == pytest.approx(sent, rel=0.15)


# -- refusals named ---------------------------------------------------------------------------
def test_e_stop_alarm_and_teach_are_refused_naming_the_state(cell) -> None:
    emu, arm = cell
    emu.press_estop()
    time.sleep(0.06)
    with pytest.raises(MotorosError, match="e-stop is pressed"):
        arm.execute(_short_move(arm))
    emu.release_estop()
    emu.raise_alarm(4107, resettable=False)
    time.sleep(0.06)
    with pytest.raises(MotorosError, match="alarm 4107 is active"):
        arm.execute(_short_move(arm))
    assert emu.points_received() == []


def test_hold_is_refused_with_its_sub_code(cell) -> None:
    emu, arm = cell
    emu.servo = emu.hold = True  # servo off would be named first (GetNotReadySubcode's order)
    with pytest.raises(
        MotorosError,
        match=r"START_TRAJ_MODE: not ready \(sub-code 5007: "
        r"not ready: hold\)",
    ):
        arm.execute(_short_move(arm))
    assert emu.points_received() == []


def test_a_speed_rejection_reads_speed(cell) -> None:
    emu, arm = cell
    emu.groups[0].max_speed[:] = 0.05
    r = _run(arm, _short_move(arm, 0.3))
    assert r.status == MotionStatus.FAULT
    assert "sub-code 3013: invalid data: speed" in r.reason


# -- faults -----------------------------------------------------------------------------------
def test_unknown_types_are_skipped_and_counted(cell) -> None:
    """Finding 4 (first half): an unknown type no longer drops the link."""
    emu, arm = cell
    emu.send_on_state(emu.unknown_message(2099))
    emu.send_on_state(emu.unknown_message(3))
    _wait_for(lambda: arm.skipped_messages >= 2)
    assert arm.is_connected
    r = _run(arm, _short_move(arm, 0.05))
    assert r.status == MotionStatus.SUCCEEDED, r.reason


def test_a_multi_group_controller_sends_feedback_ex_and_works() -> None:
    """Finding 4 (second half): JOINT_FEEDBACK_EX (2017) every cycle on two groups."""
    emu = MotorosEmulator(q_start=NOMINAL_Q_HOME, extra_groups=(1,), servo_on_delay_s=0.1)
    with emu, _arm(emu) as arm:
        r = _run(arm, _short_move(arm, 0.05))
        assert r.status == MotionStatus.SUCCEEDED, r.reason
        assert arm.is_connected and arm.skipped_messages == 0


def test_replies_are_matched_by_sequence(cell) -> None:
    """Finding 6: a stale reply is dropped, not taken for the answer."""
    emu, arm = cell
    stale = MotoMotionReply(0, 999, Command.STOP_MOTION, 2, 0)
    emu.send_on_motion(encode(stale, emu.byte_order, CommType.SERVICE_REPLY, 1))
    time.sleep(0.05)
    arm.stop()  # STOP_MOTION: reads the stale reply first
    assert arm.unmatched_replies == 1


def test_a_stalled_reply_times_out_and_the_late_reply_is_dropped(cell) -> None:
    emu, arm = cell
    emu.stall_replies_s = 0.8
    with pytest.raises(MotorosError, match="no reply to CHECK_MOTION_READY within 0.5 s"):
        arm.check_motion_ready()
    emu.stall_replies_s = 0.0
    time.sleep(0.5)
    assert "servo off" in arm.check_motion_ready()  # the late reply is not taken for this one
    assert arm.unmatched_replies == 1
    assert arm.is_connected


def test_a_state_stall_during_motion_is_a_fault() -> None:
    emu = MotorosEmulator(q_start=NOMINAL_Q_HOME, servo_on_delay_s=0.1)
    with emu, _arm(emu, state_timeout_s=0.3) as arm:
        traj = _short_move(arm, 0.4)
        h = arm.execute(traj)
        emu.stall_state_s = 1.0
        assert h.wait(traj.duration + 3.0)
        assert h.result().status == MotionStatus.FAULT
        assert "no JOINT_FEEDBACK" in h.result().reason


def test_garbage_on_the_state_port_drops_the_link_then_reconnects(cell) -> None:
    emu, arm = cell
    emu.send_on_state(b"\xff" * 16)
    _wait_for(lambda: not arm.is_connected)
    q = arm.joint_positions()  # reconnects
    assert arm.is_connected and emu.motion_connections == 2
    np.testing.assert_allclose(q, NOMINAL_Q_HOME, atol=1e-6)


def test_a_short_frame_on_the_state_port_drops_the_link_then_reconnects(cell) -> None:
    emu, arm = cell
    p = ">" if emu.byte_order == "big" else "<"
    emu.send_on_state(struct.pack(p + "5i", 12 + 8, 15, 1, 0, 0))  # 8-byte feedback
    _wait_for(lambda: not arm.is_connected)
    arm.connect()
    assert arm.is_connected and emu.commands_received(connection=2) == [Command.STOP_MOTION]


def test_a_dropped_link_mid_trajectory_is_a_fault_and_the_reconnect_stops_the_queue(cell) -> None:
    """Finding 5: MotoROS keeps the queued increments; the reconnect's STOP_MOTION clears
    them before they move the robot."""
    emu, arm = cell
    emu.drop_after_points = 3
    traj = _short_move(arm, 0.4)
    r = _run(arm, traj)
    assert r.status == MotionStatus.FAULT and "connection to the controller lost" in r.reason
    assert emu.queue_count() > 0  # increments survive the drop
    frozen = emu.command_position()
    arm.connect()
    assert emu.commands_received(connection=2)[0] == Command.STOP_MOTION
    assert emu.queue_count() == 0
    # at most a few interpolation periods of the old motion ran before STOP_MOTION
    assert np.max(np.abs(emu.command_position() - frozen)) < 0.02
    _wait_for(lambda: np.allclose(arm.joint_positions(), emu.command_position(), atol=1e-6))
    r2 = _run(arm, _short_move(arm, -0.05))
    assert r2.status == MotionStatus.SUCCEEDED, r2.reason


def test_alarm_mid_motion_is_a_fault_naming_the_alarm(cell) -> None:
    emu, arm = cell
    emu.alarm_after_points = 3
    emu.alarm_on_fault = 4107
    traj = _short_move(arm, 0.3)
    r = _run(arm, traj)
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
    assert Command.STOP_MOTION in emu.commands_received(connection=1)[1:]
    q = arm.joint_positions()
    time.sleep(0.1)
    np.testing.assert_allclose(arm.joint_positions(), q)  # at rest
    assert np.max(np.abs(q - traj.positions[-1])) > 0.05


def test_connect_to_nothing_names_the_address() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(MotorosError, match=f"127.0.0.1 \\(ports {port}"):
        MotorosArm("127.0.0.1", port, port, connect_timeout_s=0.2).connect()


# -- the motion layer on the MotoROS arm ------------------------------------------------------
class _FeedbackSurface:
    """Tactile stand-in: "touch" once the pad, at the arm's fed-back joints, is below z."""

    def __init__(self, arm: MotorosArm, surface_z: float) -> None:
        self.arm, self.surface_z = arm, surface_z

    def latest(self):
        from robot.interfaces import TactileFrame

        depth = max(0.0, self.surface_z - ARM.fk(self.arm.joint_positions(), "pad")[2, 3])
        m = np.full((6, 2), depth)
        return TactileFrame(time.monotonic(), m, m)


def test_motion_controller_guarded_move_runs_on_the_motoros_arm() -> None:
    from robot.clock import WallClock
    from robot.motion import MotionController
    from robot.safety import SafetyEnvelope

    with MotorosEmulator(q_start=NOMINAL_Q_HOME, servo_on_delay_s=0.1) as emu, _arm(emu) as arm:
        z0 = ARM.fk(NOMINAL_Q_HOME, "pad")[2, 3]
        tactile = _FeedbackSurface(arm, z0 - 0.004)
        mc = MotionController(arm, ARM, SafetyEnvelope(ARM), WallClock(), tactile)
        h = mc.guarded_move([0, 0, -1], 0.02, 0.015, lambda f: f.deformation_m.max() > 0)
        end = time.monotonic() + 8.0
        while not h.done() and time.monotonic() < end:
            time.sleep(0.005)
        r = h.result()
        assert r.status == MotionStatus.TRIGGERED, r.reason
        assert Command.STOP_MOTION in emu.commands_received(connection=1)[1:]
        # stopped by STOP_MOTION soon after the fed-back pad crossed 4 mm, well before the
        # 15 mm; the 40 Hz feedback and its lag add ~1-2 mm of travel (loaded CI: room left)
        assert 0.004 <= r.extra["trigger_travel_m"] < 0.007
        assert r.extra["trigger_travel_m"] <= r.extra["travel_m"] < 0.009


def test_a_retract_right_after_a_cancel_waits_for_the_controller_to_settle() -> None:
    from robot.clock import WallClock
    from robot.motion import MotionController
    from robot.safety import SafetyEnvelope

    with MotorosEmulator(q_start=NOMINAL_Q_HOME, servo_on_delay_s=0.1) as emu, _arm(emu) as arm:
        mc = MotionController(arm, ARM, SafetyEnvelope(ARM), WallClock())
        first = mc.move_joints(NOMINAL_Q_HOME + np.array([0.3, 0.0, 0.0, 0.1, 0.0, 0.1, 0.3]))
        time.sleep(0.3)
        first.cancel()
        back = mc.move_joints(NOMINAL_Q_HOME)  # no "trajectory still running" error
        _wait_for(back.done, timeout_s=6.0)
        assert first.result().status == MotionStatus.CANCELLED
        assert back.result().status == MotionStatus.SUCCEEDED, back.result().reason
        np.testing.assert_allclose(arm.joint_positions(), NOMINAL_Q_HOME, atol=1e-5)
