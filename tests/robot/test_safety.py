"""Safety envelope: every limit refuses before anything moves, naming the limit."""

from __future__ import annotations

import numpy as np
import pytest

from robot.clock import VirtualClock
from robot.interfaces import MotionStatus
from robot.kinematics import SIA5F
from robot.motion import MotionController
from robot.safety import SafetyEnvelope, SafetyError
from robot.sim.arm import NOMINAL_Q_HOME, NOMINAL_TOOL_FRAMES, SimArm
from robot.trajectory import MotionLimits

ARM = SIA5F(tool_frames=NOMINAL_TOOL_FRAMES)


def _cell(limits: MotionLimits | None = None, **envelope):
    clock = VirtualClock()
    arm = SimArm(ARM, clock, NOMINAL_Q_HOME, NOMINAL_TOOL_FRAMES)
    arm.connect()
    safety = SafetyEnvelope(ARM, **envelope)
    return clock, arm, MotionController(arm, ARM, safety, clock, None, limits)


def _pad_at(xyz) -> np.ndarray:
    T = ARM.fk(NOMINAL_Q_HOME, "pad")
    T[:3, 3] = xyz
    return T


def _assert_nothing_moved(clock: VirtualClock, arm: SimArm) -> None:
    assert arm.executed == []
    clock.advance(0.5)
    np.testing.assert_array_equal(arm.joint_positions(), NOMINAL_Q_HOME)


def test_workspace_box_refuses_pad_below_the_box_floor() -> None:
    clock, arm, mc = _cell(workspace_min=(0.05, -0.45, 0.08))
    with pytest.raises(SafetyError, match=r"workspace_box: pad z = 0\.0[0-9]+ m") as e:
        mc.move_linear(_pad_at([0.42, 0.0, 0.05]))
    assert e.value.limit == "workspace_box"
    _assert_nothing_moved(clock, arm)


def test_workspace_box_checks_the_flange_too() -> None:
    clock, arm, mc = _cell(workspace_max=(0.75, 0.45, 0.45))
    # pad at 0.30 m: the flange is 8.5 cm above it, over the 0.45 m ceiling
    with pytest.raises(SafetyError, match="workspace_box: flange z"):
        mc.move_to(_pad_at([0.42, 0.0, 0.40]))
    _assert_nothing_moved(clock, arm)


def test_depth_below_plane_refuses_a_descent_into_the_support() -> None:
    clock, arm, mc = _cell(max_depth_below_plane=0.003)
    mc.set_plane([0.42, 0.0, 0.10], [0.0, 0.0, -1.0])  # normal is re-oriented up
    h = mc.move_to(_pad_at([0.42, 0.0, 0.13]))
    clock.advance(3.0)
    assert h.result().status == MotionStatus.SUCCEEDED
    q_before, n_before = arm.joint_positions(), len(arm.executed)
    # a guarded descent of 34 mm would end 4 mm below the plane
    with pytest.raises(
        SafetyError, match=r"max_depth_below_plane: pad would be \d\.\d\d mm below .*3.00 mm"
    ):
        mc.guarded_move([0, 0, -1], 0.02, 0.034, lambda f: False)
    assert len(arm.executed) == n_before
    clock.advance(0.5)
    np.testing.assert_array_equal(arm.joint_positions(), q_before)
    # 2 mm below is within the 3 mm allowance: accepted
    assert mc.guarded_move([0, 0, -1], 0.02, 0.032, lambda f: False) is not None


def test_joint_margin_refuses_goals_near_the_limits() -> None:
    clock, arm, mc = _cell(joint_margin=np.radians(5))
    q = NOMINAL_Q_HOME.copy()
    q[5] = np.radians(-107)  # B: limit -110°, margin 5°
    with pytest.raises(SafetyError, match="joint_limits: joint_6 = -107.00°"):
        mc.move_joints(q)
    _assert_nothing_moved(clock, arm)


def test_velocity_scaling_refuses_a_faster_plan() -> None:
    clock, arm, mc = _cell(MotionLimits(velocity_scaling=0.5), velocity_scaling=0.1)
    with pytest.raises(SafetyError, match="velocity_scaling: joint_1 would move at"):
        mc.move_joints(NOMINAL_Q_HOME + np.array([1.0, 0, 0, 0, 0, 0, 0]))
    _assert_nothing_moved(clock, arm)
    # the same motion planned at 0.1 is accepted and runs
    clock, arm, mc = _cell(MotionLimits(velocity_scaling=0.1), velocity_scaling=0.1)
    h = mc.move_joints(NOMINAL_Q_HOME + np.array([1.0, 0, 0, 0, 0, 0, 0]))
    clock.advance(5.0)
    assert h.done() and h.result().status == MotionStatus.SUCCEEDED


def test_envelope_parameters_are_validated() -> None:
    with pytest.raises(ValueError, match="workspace_min"):
        SafetyEnvelope(ARM, workspace_min=(1, 0, 0), workspace_max=(0, 1, 1))
    with pytest.raises(ValueError, match="velocity_scaling"):
        SafetyEnvelope(ARM, velocity_scaling=1.5)
    with pytest.raises(ValueError, match="'gripper'"):
        SafetyEnvelope(ARM, checked_frames=("gripper",))
    with pytest.raises(ValueError, match="set_plane"):
        SafetyEnvelope(ARM).set_plane([0, 0, 0], [0, 0, 0])


def test_envelope_built_without_a_model_is_bound_by_the_controller() -> None:
    # the app builds the envelope from the configuration alone
    safety = SafetyEnvelope(
        workspace_min=np.array([0.15, -0.35, 0.0]),
        workspace_max=np.array([0.75, 0.35, 0.80]),
        max_depth_below_plane=0.004,
        joint_lower=ARM.lower,
        joint_upper=ARM.upper,
        joint_margin=np.radians(2.0),
        velocity_scaling=0.1,
    )
    with pytest.raises(RuntimeError, match="bind"):
        safety.check_configuration(NOMINAL_Q_HOME)
    clock = VirtualClock()
    arm = SimArm(ARM, clock, NOMINAL_Q_HOME)
    arm.connect()
    mc = MotionController(
        arm,
        ARM,
        safety,
        clock,
        None,
        acceleration_limit=3.0,
        jerk_limit=30.0,
        control_period_s=0.001,
    )
    assert safety.kinematics is ARM
    np.testing.assert_allclose(mc.planner.max_velocity, 0.1 * ARM.velocity_limits)
    h = mc.move_joints(NOMINAL_Q_HOME + 0.05)
    clock.advance(3.0)
    assert h.result().status == MotionStatus.SUCCEEDED


def test_pad_overload_names_the_limit() -> None:
    safety = SafetyEnvelope(ARM, max_pad_deformation=0.0025)
    assert safety.pad_overload(np.full((6, 2), 0.001)) is None
    why = safety.pad_overload(np.full((6, 2), 0.003))
    assert why is not None and why.startswith("max_pad_deformation: pad compressed 3.00 mm")
