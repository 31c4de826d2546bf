"""Ruckig trajectories: every limit at every sample, lines stay on the line, stops."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from robot.kinematics import SIA5F
from robot.sim.arm import NOMINAL_Q_HOME, NOMINAL_TOOL_FRAMES
from robot.trajectory import (
    CartesianLine,
    MotionLimits,
    TrajectoryError,
    TrajectoryPlanner,
    sample_states,
)

ARM = SIA5F(tool_frames=NOMINAL_TOOL_FRAMES)
LIMITS = MotionLimits(velocity_scaling=0.5)
PLANNER = TrajectoryPlanner(ARM, LIMITS)


def _assert_within_limits(traj, planner: TrajectoryPlanner, jerk: bool = True) -> None:
    P, V, A, t = traj.positions, traj.velocities, traj.accelerations, traj.times
    assert np.all(np.diff(t) > 0) and t[0] == 0.0
    assert np.all(P >= ARM.lower - 1e-9) and np.all(P <= ARM.upper + 1e-9)
    assert np.all(np.abs(V) <= planner.max_velocity * (1 + 1e-6) + 1e-9)
    assert np.all(np.abs(A) <= planner.max_acceleration * (1 + 1e-6) + 1e-9)
    if jerk:
        J = np.diff(A, axis=0) / np.diff(t)[:, None]
        assert np.all(np.abs(J) <= planner.max_jerk * (1 + 1e-3) + 1e-6)


joint_vectors = st.lists(
    st.floats(min_value=0.0, max_value=1.0, allow_nan=False), min_size=7, max_size=7
).map(lambda u: ARM.lower + np.asarray(u) * (ARM.upper - ARM.lower))


@settings(max_examples=40, deadline=None, derandomize=True)
@given(q0=joint_vectors, q1=joint_vectors)
def test_point_to_point_respects_every_limit_at_every_sample(q0, q1) -> None:
    traj = PLANNER.point_to_point(q0, q1)
    _assert_within_limits(traj, PLANNER)
    np.testing.assert_allclose(traj.positions[0], q0, atol=1e-12)
    np.testing.assert_allclose(traj.positions[-1], q1, atol=1e-9)
    np.testing.assert_allclose(traj.velocities[-1], 0.0, atol=1e-9)
    # time-optimal: some joint uses a limit (velocity, acceleration or jerk)
    if np.max(np.abs(q1 - q0)) > 1e-3:
        v_used = np.max(np.abs(traj.velocities) / PLANNER.max_velocity)
        a_used = np.max(np.abs(traj.accelerations) / PLANNER.max_acceleration)
        assert max(v_used, a_used) > 0.95


def test_velocity_scaling_slows_long_motions() -> None:
    q0, q1 = NOMINAL_Q_HOME, NOMINAL_Q_HOME + np.array([1.5, 0.3, 0, 0.3, 0, 0.2, 1.0])
    fast = TrajectoryPlanner(ARM, MotionLimits(velocity_scaling=1.0)).point_to_point(q0, q1)
    slow_planner = TrajectoryPlanner(ARM, MotionLimits(velocity_scaling=0.1))
    slow = slow_planner.point_to_point(q0, q1)
    np.testing.assert_allclose(slow_planner.max_velocity, 0.1 * ARM.velocity_limits)
    assert slow.duration >= 1.5 / slow_planner.max_velocity[0] > 2.5 * fast.duration
    assert np.max(np.abs(slow.velocities[:, 0])) == pytest.approx(0.1 * ARM.velocity_limits[0])


def test_goal_outside_joint_limits_is_an_error_naming_the_joint() -> None:
    q1 = NOMINAL_Q_HOME.copy()
    q1[3] = np.radians(120)  # U goes to +115°
    with pytest.raises(TrajectoryError, match="joint_4"):
        PLANNER.point_to_point(NOMINAL_Q_HOME, q1)


def _line_goal(dp, rot_deg=0.0) -> np.ndarray:
    T = ARM.fk(NOMINAL_Q_HOME, "pad")
    T[:3, 3] += dp
    T[:3, :3] = Rotation.from_euler("z", rot_deg, degrees=True).as_matrix() @ T[:3, :3]
    return T


@pytest.mark.parametrize(
    "dp, rot_deg",
    [((0.01, 0.0, 0.0), 0.0), ((0.0, 0.0, -0.05), 0.0), ((0.05, -0.08, 0.02), 30.0)],
)
def test_line_stays_on_the_line_within_limits(dp, rot_deg) -> None:
    goal = _line_goal(np.asarray(dp), rot_deg)
    plan = PLANNER.line(NOMINAL_Q_HOME, goal, "pad")
    traj = plan.trajectory
    _assert_within_limits(traj, PLANNER, jerk=False)
    start = ARM.fk(NOMINAL_Q_HOME, "pad")
    a, b = start[:3, 3], goal[:3, 3]
    u = (b - a) / np.linalg.norm(b - a)
    for i in range(0, len(traj.times), 7):
        T = ARM.fk(traj.positions[i], "pad")
        off = (T[:3, 3] - a) - u * (u @ (T[:3, 3] - a))
        assert np.linalg.norm(off) < 1e-5  # metres off the line
        expected = plan.line.pose(plan.sigma[i])
        angle = Rotation.from_matrix(T[:3, :3].T @ expected[:3, :3]).magnitude()
        assert angle < 1e-4
    end = ARM.fk(traj.positions[-1], "pad")
    np.testing.assert_allclose(end[:3, 3], b, atol=1e-5)
    assert Rotation.from_matrix(end[:3, :3].T @ goal[:3, :3]).magnitude() < 1e-4
    speed = np.linalg.norm(np.diff(plan.line.pose(plan.sigma)[:, :3, 3], axis=0), axis=1)
    assert np.max(speed / np.diff(traj.times)) <= LIMITS.max_linear_speed_m_s * 1.01


def test_line_speed_cap_gives_constant_speed_cruise() -> None:
    plan = PLANNER.line(NOMINAL_Q_HOME, _line_goal(np.array([0, 0, -0.03])), "pad", 0.02)
    speed = plan.sigma_dot * plan.line.length_m
    assert np.max(speed) == pytest.approx(0.02, rel=1e-6)
    assert np.mean(np.isclose(speed, 0.02, rtol=1e-6)) > 0.7


def test_stop_along_a_line_is_short_and_ends_at_rest() -> None:
    plan = PLANNER.line(NOMINAL_Q_HOME, _line_goal(np.array([0, 0, -0.05])), "pad", 0.02)
    stop = PLANNER.stop_along(plan, 1.0)
    s0 = plan.state_at(1.0)[0]
    distance = (stop.sigma[-1] - s0) * plan.line.length_m
    assert 0.0 < distance < 0.8e-3
    assert stop.sigma_dot[-1] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(stop.trajectory.positions[0], plan.state_at(1.0)[3], atol=1e-9)
    assert np.all(np.abs(stop.trajectory.velocities) <= PLANNER.max_velocity)


def test_line_out_of_reach_is_an_error() -> None:
    with pytest.raises(TrajectoryError, match="unreachable|reachable"):
        PLANNER.line(NOMINAL_Q_HOME, _line_goal(np.array([0.4, 0.0, 0.0])), "pad")


def test_cartesian_line_interpolates_position_and_orientation() -> None:
    a, b = np.eye(4), np.eye(4)
    b[:3, 3] = [0.1, 0.0, 0.0]
    b[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    mid = CartesianLine(a, b, "pad").pose(0.5)
    np.testing.assert_allclose(mid[:3, 3], [0.05, 0, 0])
    assert Rotation.from_matrix(mid[:3, :3]).as_euler("zyx", degrees=True)[0] == pytest.approx(45)


def test_check_names_the_joint_and_limit() -> None:
    traj = PLANNER.point_to_point(NOMINAL_Q_HOME, NOMINAL_Q_HOME + 0.1)
    traj.velocities[10, 2] = 10.0
    with pytest.raises(TrajectoryError, match="velocity limit of joint_3 at sample 10"):
        PLANNER.check(traj)


def test_bad_limits_are_rejected_with_the_name() -> None:
    with pytest.raises(ValueError, match="velocity_scaling"):
        MotionLimits(velocity_scaling=0.0)
    with pytest.raises(ValueError, match="MotionLimits.jerk"):
        MotionLimits(jerk=(30.0,) * 6)


def test_stop_near_the_end_never_goes_past_the_plan() -> None:
    plan = PLANNER.line(NOMINAL_Q_HOME, _line_goal(np.array([0, 0, -0.01])), "pad", 0.02)
    for t in np.arange(plan.trajectory.duration - 0.1, plan.trajectory.duration, 0.005):
        stop = PLANNER.stop_along(plan, t)
        assert stop.sigma[-1] <= plan.sigma[-1] + 1e-12
        assert stop.sigma[0] == pytest.approx(plan.state_at(t)[0])
        assert stop.sigma_dot[-1] == pytest.approx(0.0, abs=1e-9)


def test_a_softer_stop_than_the_plan_falls_back_to_the_plans_own_braking() -> None:
    soft = TrajectoryPlanner(ARM, MotionLimits(velocity_scaling=0.5, stop_jerk_factor=0.25))
    plan = soft.line(NOMINAL_Q_HOME, _line_goal(np.array([0, 0, -0.01])), "pad", 0.02)
    t = plan.trajectory.duration - 0.05
    stop = soft.stop_along(plan, t)
    assert stop.sigma[-1] == pytest.approx(plan.sigma[-1], abs=1e-12)
    np.testing.assert_allclose(stop.trajectory.positions[-1], plan.trajectory.positions[-1])
    assert stop.trajectory.duration == pytest.approx(0.05, abs=1.5e-3)


@settings(max_examples=8, deadline=None, derandomize=True)
@given(
    dp=st.lists(st.floats(-0.04, 0.04, allow_nan=False), min_size=3, max_size=3),
    yaw_deg=st.floats(-40.0, 40.0, allow_nan=False),
)
def test_lines_respect_every_limit_at_every_sample(dp, yaw_deg) -> None:
    goal = _line_goal(np.asarray(dp), yaw_deg)
    plan = PLANNER.line(NOMINAL_Q_HOME, goal, "pad")
    _assert_within_limits(plan.trajectory, PLANNER, jerk=False)
    end = ARM.fk(plan.trajectory.positions[-1], "pad")
    np.testing.assert_allclose(end[:3, 3], goal[:3, 3], atol=1e-5)


@pytest.mark.parametrize("dofs", [1, 7])
def test_sampling_all_times_at_once_is_bit_identical_to_ruckigs_at_time(dofs) -> None:
    """Position and velocity interfaces, from rest and from moving states (brake phases too),
    at every control period, at the duration and past it."""
    from ruckig import ControlInterface, InputParameter, Ruckig, Trajectory

    rng = np.random.default_rng(3)
    brakes = 0
    for k in range(30 if dofs == 1 else 8):
        inp = InputParameter(dofs)
        if k % 2:
            inp.control_interface = ControlInterface.Velocity
            inp.current_position = rng.uniform(0, 1, dofs).tolist()
            inp.current_velocity = rng.uniform(-3, 3, dofs).tolist()
            inp.current_acceleration = rng.uniform(-5, 5, dofs).tolist()
            inp.target_velocity = [0.0] * dofs
            inp.target_acceleration = [0.0] * dofs
        else:
            inp.current_position = rng.uniform(-1, 1, dofs).tolist()
            inp.target_position = rng.uniform(-1, 1, dofs).tolist()
        inp.max_velocity = rng.uniform(0.05, 3, dofs).tolist()
        inp.max_acceleration = rng.uniform(0.5, 10, dofs).tolist()
        inp.max_jerk = rng.uniform(1, 200, dofs).tolist()
        traj = Trajectory(dofs)
        Ruckig(dofs).calculate(inp, traj)
        brakes += any(p.brake.duration > 0 for p in traj.profiles[0])
        times = np.append(
            np.arange(0.0, traj.duration, 1e-3), [traj.duration, traj.duration + 0.01]
        )
        want = np.array([traj.at_time(float(t)) for t in times])
        assert sample_states(traj, times).tobytes() == want.tobytes()
    assert brakes > 0


def test_a_line_that_deviates_more_than_allowed_is_refused_naming_where() -> None:
    """The executed frame is checked against the line (tracking converges to 1e-9 m; a
    limit below that must be reported, with the deviation and the path parameter)."""
    k = SIA5F(tool_frames=NOMINAL_TOOL_FRAMES)
    planner = TrajectoryPlanner(k, MotionLimits(max_line_deviation_m=1e-15))
    goal = k.fk(NOMINAL_Q_HOME, "pad")
    goal[:3, 3] += [0.0, 0.0, -0.02]
    with pytest.raises(TrajectoryError, match=r"deviates .* mm / .*° at σ = "):
        planner.line(NOMINAL_Q_HOME, goal, "pad")
