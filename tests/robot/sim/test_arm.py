"""SimArm: follows trajectories on the virtual clock, preempts, brakes, serves poses."""

from __future__ import annotations

import time

import numpy as np
import pytest

from robot.clock import VirtualClock
from robot.interfaces import Arm, MotionHandle, MotionStatus
from robot.kinematics import SIA5F
from robot.sim.arm import NOMINAL_FLANGE_T_PAD, NOMINAL_Q_HOME, NOMINAL_TOOL_FRAMES, SimArm
from robot.trajectory import MotionLimits, TrajectoryPlanner

ARM = SIA5F(tool_frames=NOMINAL_TOOL_FRAMES)
PLANNER = TrajectoryPlanner(ARM, MotionLimits(velocity_scaling=0.1))


@pytest.fixture()
def sim():
    clock = VirtualClock()
    arm = SimArm(ARM, clock, NOMINAL_Q_HOME, NOMINAL_TOOL_FRAMES)
    arm.connect()
    return clock, arm


def test_implements_the_arm_protocol(sim) -> None:
    _, arm = sim
    assert isinstance(arm, Arm)
    traj = PLANNER.point_to_point(NOMINAL_Q_HOME, NOMINAL_Q_HOME)
    assert isinstance(arm.execute(traj), MotionHandle)


def test_follows_a_trajectory_in_robot_time_not_wall_time(sim) -> None:
    clock, arm = sim
    q1 = NOMINAL_Q_HOME + np.array([0.8, 0.1, -0.2, 0.1, 0.3, 0.1, -0.5])
    traj = PLANNER.point_to_point(NOMINAL_Q_HOME, q1)
    assert traj.duration > 2.0
    h = arm.execute(traj)
    wall = time.perf_counter()
    clock.advance(traj.duration / 2)
    assert not h.done()
    elapsed = clock.now() - h.t_start
    expected_q = [np.interp(elapsed, traj.times, traj.positions[:, j]) for j in range(7)]
    expected_v = [np.interp(elapsed, traj.times, traj.velocities[:, j]) for j in range(7)]
    np.testing.assert_allclose(arm.joint_positions(), expected_q, atol=1e-9)
    np.testing.assert_allclose(arm.joint_velocities(), expected_v, atol=1e-9)
    assert np.max(np.abs(arm.joint_velocities())) > 0.1
    clock.advance(traj.duration / 2 + 0.01)
    assert time.perf_counter() - wall < traj.duration / 4
    r = h.result()
    assert r.status == MotionStatus.SUCCEEDED
    assert r.duration_s == pytest.approx(traj.duration, abs=1.5e-3)
    np.testing.assert_allclose(arm.joint_positions(), q1, atol=1e-9)


def test_a_new_trajectory_replaces_the_running_one(sim) -> None:
    clock, arm = sim
    first = arm.execute(PLANNER.point_to_point(NOMINAL_Q_HOME, NOMINAL_Q_HOME + 0.3))
    clock.advance(0.5)
    q, v = arm.joint_positions(), arm.joint_velocities()
    second = arm.execute(PLANNER.point_to_point(q, NOMINAL_Q_HOME, v_start=v))
    assert first.done() and first.result().status == MotionStatus.CANCELLED
    clock.advance(10.0)
    assert second.result().status == MotionStatus.SUCCEEDED
    np.testing.assert_allclose(arm.joint_positions(), NOMINAL_Q_HOME, atol=1e-9)


def test_stop_brakes_jerk_limited_and_reports_cancelled(sim) -> None:
    clock, arm = sim
    h = arm.execute(PLANNER.point_to_point(NOMINAL_Q_HOME, NOMINAL_Q_HOME + 0.5))
    clock.advance(1.0)
    v_before = arm.joint_velocities()
    assert np.max(np.abs(v_before)) > 0.1
    q_at_stop = arm.joint_positions()
    arm.stop()
    clock.advance(0.001)
    assert not h.done()  # braking, not a jump to zero
    assert np.max(np.abs(arm.joint_velocities())) > 0.0
    clock.advance(2.0)
    assert h.result().status == MotionStatus.CANCELLED
    np.testing.assert_allclose(arm.joint_velocities(), 0.0)
    braking = np.abs(arm.joint_positions() - q_at_stop)
    assert np.all(braking < 0.1)  # stopped well before the goal, 0.5 rad away


def test_trajectory_must_start_at_the_current_joints(sim) -> None:
    _, arm = sim
    traj = PLANNER.point_to_point(NOMINAL_Q_HOME + 0.1, NOMINAL_Q_HOME + 0.2)
    with pytest.raises(ValueError, match="starts 0.1000 rad away"):
        arm.execute(traj)


def test_execute_needs_connect() -> None:
    arm = SimArm(ARM, VirtualClock(), NOMINAL_Q_HOME)
    with pytest.raises(RuntimeError, match="not connected"):
        arm.execute(PLANNER.point_to_point(NOMINAL_Q_HOME, NOMINAL_Q_HOME))


def test_true_pose_uses_the_true_calibration() -> None:
    true_pad = NOMINAL_FLANGE_T_PAD.copy()
    true_pad[:3, 3] += [0.002, -0.001, 0.0]  # 2 mm / 1 mm calibration error
    arm = SimArm(ARM, VirtualClock(), NOMINAL_Q_HOME, {"pad": true_pad})
    told, true = arm.frame_pose("pad"), arm.true_frame_pose("pad")
    assert np.linalg.norm(told[:3, 3] - true[:3, 3]) == pytest.approx(np.sqrt(5) * 1e-3)
    np.testing.assert_allclose(arm.true_frame_pose("camera"), arm.frame_pose("camera"))
