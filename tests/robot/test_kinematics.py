"""SIA5F model: FK check values, Jacobians, limits, tool frames, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from robot.kinematics import SIA5F, default_urdf_path
from robot.sim.arm import NOMINAL_FLANGE_T_PAD, NOMINAL_Q_HOME, NOMINAL_TOOL_FRAMES


@pytest.fixture(scope="module")
def arm() -> SIA5F:
    return SIA5F(tool_frames=NOMINAL_TOOL_FRAMES)


def test_urdf_is_packaged() -> None:
    assert default_urdf_path().is_file()


def test_fk_at_zero_matches_reference(arm: SIA5F) -> None:
    T = arm.fk(np.zeros(7), "tool0")
    np.testing.assert_allclose(T[:3, 3], [0.500, 0.0, 0.640], atol=1e-4)
    np.testing.assert_allclose(T[:3, 2], [1.0, 0.0, 0.0], atol=1e-9)  # tool0 z along base +x


def test_limits_and_velocities_from_reference(arm: SIA5F) -> None:
    deg = np.degrees
    np.testing.assert_allclose(deg(arm.lower), [-180, -110, -170, -90, -180, -110, -180])
    np.testing.assert_allclose(deg(arm.upper), [180, 110, 170, 115, 180, 110, 180])
    np.testing.assert_allclose(deg(arm.velocity_limits), [200, 200, 200, 200, 200, 230, 350])
    assert arm.joint_names == tuple(f"joint_{i}" for i in range(1, 8))


def test_elbow_moves_tool_as_reference_geometry(arm: SIA5F) -> None:
    # Joint S (z axis) at 90°: tool0 swings to (0, 0.5, 0.64).
    q = np.zeros(7)
    q[0] = np.pi / 2
    np.testing.assert_allclose(arm.fk(q)[:3, 3], [0.0, 0.5, 0.64], atol=1e-9)
    # Joint L (y axis) at 90°: the arm folds forward, the shoulder at z = 0.31.
    q = np.zeros(7)
    q[1] = np.pi / 2
    np.testing.assert_allclose(arm.fk(q)[:3, 3], [0.33, 0.0, 0.31 - 0.5], atol=1e-9)


def test_tool_frames_are_flange_times_calibration(arm: SIA5F) -> None:
    q = np.array([0.3, -0.4, 0.5, 0.6, -0.7, 0.8, -0.9])
    np.testing.assert_allclose(
        arm.fk(q, "pad"), arm.fk(q, "flange") @ NOMINAL_FLANGE_T_PAD, atol=1e-12
    )


def test_home_camera_looks_down_from_042_above_plane_centre(arm: SIA5F) -> None:
    T = arm.fk(NOMINAL_Q_HOME, "camera")
    np.testing.assert_allclose(T[:3, 3], [0.42, 0.0, 0.52], atol=2e-4)
    np.testing.assert_allclose(T[:3, 2], [0.0, 0.0, -1.0], atol=1e-3)
    # image "up" (-y) toward +x, as the built-in scenes' camera (up_hint +x)
    np.testing.assert_allclose(T[:3, 1], [-1.0, 0.0, 0.0], atol=1e-3)
    assert arm.within_limits(NOMINAL_Q_HOME, margin_rad=np.radians(5))


def test_jacobian_matches_finite_differences(arm: SIA5F) -> None:
    q = np.array([0.1, 0.2, -0.3, 0.4, 0.5, -0.6, 0.7])
    J = arm.jacobian(q, "pad")
    eps = 1e-7
    T0 = arm.fk(q, "pad")
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = eps
        T1 = arm.fk(q + dq, "pad")
        v = (T1[:3, 3] - T0[:3, 3]) / eps
        dR = (T1[:3, :3] @ T0[:3, :3].T - np.eye(3)) / eps
        w = np.array([dR[2, 1], dR[0, 2], dR[1, 0]])
        np.testing.assert_allclose(J[:3, j], v, atol=1e-5)
        np.testing.assert_allclose(J[3:, j], w, atol=1e-5)


def test_bad_inputs_name_the_problem(arm: SIA5F) -> None:
    with pytest.raises(ValueError, match="unknown frame 'gripper'"):
        arm.fk(np.zeros(7), "gripper")
    with pytest.raises(ValueError, match=r"q must have shape \(7,\)"):
        arm.fk(np.zeros(6))
    with pytest.raises(ValueError, match="non-finite"):
        arm.fk(np.full(7, np.nan))
    with pytest.raises(ValueError, match="4x4"):
        arm.ik(np.eye(3), "tool0")
    with pytest.raises(ValueError, match=r"tool_frames\['pad'\]"):
        SIA5F(tool_frames={"pad": np.diag([1.0, 1.0, -1.0, 1.0])})
    with pytest.raises(FileNotFoundError, match="nothere.urdf"):
        SIA5F(urdf_path="/nothere.urdf")


def test_track_follows_dense_poses_and_reports_where_it_fails(arm: SIA5F) -> None:
    start = arm.fk(NOMINAL_Q_HOME, "pad")
    poses = np.tile(start, (400, 1, 1))
    poses[:, 0, 3] += np.linspace(0.0, 0.4, 400)  # x from 0.37 m out to 0.77 m: beyond reach
    Q, failed = arm.track(poses, "pad", NOMINAL_Q_HOME)
    assert failed is not None and 10 < failed < 400
    # it follows the line until the wrist centre is at the arm's full stretch (0.5596 m)
    stretch = arm.wrist_distance(poses[failed - 1], "pad")
    assert arm.reach_annulus[1] - 0.005 < stretch <= arm.reach_annulus[1]
    for i in range(0, failed, 37):
        np.testing.assert_allclose(arm.fk(Q[i], "pad"), poses[i], atol=1e-8)
    with pytest.raises(ValueError, match=r"\(N, 4, 4\)"):
        arm.track(start, "pad", NOMINAL_Q_HOME)
