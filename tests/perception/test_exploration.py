"""Algorithm 2's geometry: orientation, exploration point, rotations, stop test, prediction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perception.exploration import (
    RotationSchedule,
    exploration_point,
    orientation_along,
    orientation_from,
    predict_direction,
    project_on_plane,
    rotate_about_normal,
    squared_distances_in_plane,
    tactile_point_to_world,
    within,
)

Z = np.array([0.0, 0.0, 1.0])


def _tilted_normal() -> np.ndarray:
    n = np.array([0.1, -0.2, 1.0])
    return n / np.linalg.norm(n)


def test_orientation_is_a_rotation_with_y_along_cable_and_z_along_normal():
    z = _tilted_normal()
    R = orientation_from(z, [0.40, 0.00, 0.10], [0.42, 0.01, 0.103])
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert math.isclose(np.linalg.det(R), 1.0, abs_tol=1e-12)
    assert np.allclose(R[:, 2], z)
    d = np.array([0.02, 0.01, 0.003])
    d_plane = d - (d @ z) * z
    assert np.allclose(R[:, 1], d_plane / np.linalg.norm(d_plane))
    assert np.allclose(R[:, 0], np.cross(R[:, 1], R[:, 2]))


def test_orientation_rejects_degenerate_input():
    with pytest.raises(ValueError, match="coincide"):
        orientation_from(Z, [0.4, 0, 0.1], [0.4, 0, 0.2])  # only along the normal
    with pytest.raises(ValueError, match="z_hat"):
        orientation_from([0, 0, 0], [0, 0, 0], [1, 0, 0])
    with pytest.raises(ValueError, match="point must be a 3-vector"):
        orientation_from(Z, [0, 0], [1, 0, 0])


def test_exploration_point_is_delta_y_ahead_along_the_cable():
    R = orientation_from(Z, [0.40, 0.0, 0.1], [0.41, 0.0, 0.1])
    p = exploration_point([0.41, 0.0, 0.1], R, 0.010)
    assert np.allclose(p, [0.42, 0.0, 0.1], atol=1e-12)
    with pytest.raises(ValueError, match="delta_y"):
        exploration_point([0, 0, 0], R, 0.0)


def test_rotation_about_normal_keeps_z_and_turns_y_by_theta():
    z = _tilted_normal()
    R = orientation_along(z, [1.0, 0.0, 0.0])
    Rr = rotate_about_normal(R, math.radians(15))
    assert np.allclose(Rr[:, 2], z)
    turned = math.degrees(math.acos(np.clip(Rr[:, 1] @ R[:, 1], -1, 1)))
    assert math.isclose(turned, 15.0, abs_tol=1e-9)
    # positive θ turns y toward -x of the pad, i.e. counter-clockwise about z
    assert np.cross(R[:, 1], Rr[:, 1]) @ z > 0


def _angles_deg(schedule: RotationSchedule) -> list[float]:
    R0 = orientation_along(Z, [1.0, 0.0, 0.0])
    schedule.reset(R0)
    out = []
    while (R := schedule.next()) is not None:
        out.append(round(math.degrees(math.atan2(R[1, 1], R[0, 1])), 6))
    return out


def test_default_schedule_alternates_and_stays_inside_the_cone():
    s = RotationSchedule(math.radians(15), math.radians(60), "default")
    assert _angles_deg(s) == [15, -15, 30, -30, 45, -45, 60, -60]
    assert s.exhausted and s.tries == 8


def test_paper_schedule_rotates_one_way_and_never_points_back():
    s = RotationSchedule(math.radians(15), math.radians(60), "paper")
    angles = _angles_deg(s)
    assert angles == [15, 30, 45, 60, -60, -45, -30, -15]
    assert all(abs(a) <= 60 for a in angles)


def test_schedule_reset_starts_over_and_bad_arguments_fail():
    s = RotationSchedule(math.radians(20), math.radians(45), "default")
    assert len(_angles_deg(s)) == 4
    assert len(_angles_deg(s)) == 4
    with pytest.raises(ValueError, match="mode"):
        RotationSchedule(0.1, 1.0, "fast")
    with pytest.raises(ValueError, match="theta"):
        RotationSchedule(0.0, 1.0)
    with pytest.raises(RuntimeError, match="reset"):
        RotationSchedule(0.1, 1.0).next()


def test_stop_test_finds_the_nearest_endpoint_and_honours_exclusions():
    E = [[0.0, 0.0, 0.0], [0.10, 0.0, 0.0], [0.105, 0.01, 0.0]]
    assert within([0.099, 0.0, 0.0], E, 0.015) == 1
    assert within([0.104, 0.008, 0.0], E, 0.015) == 2
    assert within([0.099, 0.0, 0.0], E, 0.015, exclude=[1, 2]) is None
    assert within([0.05, 0.0, 0.0], E, 0.015) is None
    assert within([0.0, 0.0, 0.0], [], 0.015) is None
    # strictly below d_min, as in the seed
    assert within([0.015, 0.0, 0.0], E, 0.015) is None


def test_tactile_centroid_maps_to_the_world_and_lands_on_the_plane():
    z = _tilted_normal()
    plane_point = np.array([0.42, 0.0, 0.10])
    R = orientation_along(z, [0.0, 1.0, 0.0])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = plane_point + 0.0008 * z  # pad face 0.8 mm above the plane (pressed on a cable)
    p = tactile_point_to_world(T, [0.004, -0.002], plane_point, z)
    assert math.isclose(float((p - plane_point) @ z), 0.0, abs_tol=1e-12)
    expected = plane_point + 0.004 * R[:, 0] - 0.002 * R[:, 1]
    assert np.linalg.norm(p - expected) < 1e-9
    with pytest.raises(ValueError, match="world_T_pad"):
        tactile_point_to_world(np.eye(3), [0, 0], plane_point, z)


def test_project_on_plane():
    p = project_on_plane([1.0, 2.0, 3.0], [0, 0, 0.5], [0, 0, 2.0])
    assert np.allclose(p, [1.0, 2.0, 0.5])


def _arc(radius: float, angles: np.ndarray) -> np.ndarray:
    return np.column_stack([radius * np.sin(angles), radius - radius * np.cos(angles), 0 * angles])


def test_prediction_follows_a_constant_curvature_arc_better_than_the_last_chord():
    r, step = 0.05, 0.01
    dphi = step / r
    hist = _arc(r, np.arange(5) * dphi)
    true_next = _arc(r, np.array([5 * dphi]))[0]
    d_pred = predict_direction(hist, Z, step=step)
    d_chord = (hist[-1] - hist[-2]) / np.linalg.norm(hist[-1] - hist[-2])
    err_pred = np.linalg.norm(hist[-1] + step * d_pred - true_next)
    err_chord = np.linalg.norm(hist[-1] + step * d_chord - true_next)
    assert err_pred < 0.2e-3  # under 0.2 mm off the arc after one 10 mm step
    assert err_chord > 1.5e-3
    assert math.isclose(float(np.linalg.norm(d_pred)), 1.0) and abs(d_pred @ Z) < 1e-12


def test_prediction_on_a_straight_line_is_the_line():
    hist = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0]])
    assert np.allclose(predict_direction(hist, Z), [1, 0, 0])


def test_prediction_bends_toward_the_matching_endpoint_across_a_gap():
    hist = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0]])
    target = np.array([0.06, 0.02, 0.0])
    d = predict_direction(hist, Z, target=target, step=0.01)
    assert d[1] > 0.05  # turns toward the target
    chord = (target - hist[-1]) / np.linalg.norm(target - hist[-1])
    assert d @ chord < 1.0 - 1e-6  # smooth: not a straight jump onto the chord
    # when the target is closer than one step, head straight for it
    d_close = predict_direction(hist, Z, target=[0.025, 0.001, 0], step=0.01)
    assert np.allclose(d_close, np.array([0.005, 0.001, 0]) / np.hypot(0.005, 0.001))


def test_prediction_rejects_short_history():
    with pytest.raises(ValueError, match="history"):
        predict_direction(np.zeros((1, 3)), Z)
    with pytest.raises(ValueError, match="distinct"):
        predict_direction(np.zeros((3, 3)), Z)


def test_squared_distances_in_plane_ignore_the_height_above_a_tilted_plane():
    n = _tilted_normal()
    u = np.cross(n, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    point = np.array([0.4, -0.1, 0.1])
    # 3 mm along the plane and 20 mm / -5 mm / 0 mm off it
    pts = point + 0.003 * u + np.outer([0.02, -0.005, 0.0], n)
    d2 = squared_distances_in_plane(pts, point, n)
    assert d2.shape == (3,)
    assert np.allclose(np.sqrt(d2), 0.003, atol=1e-12)
    assert squared_distances_in_plane(np.zeros((0, 3)), point, n).shape == (0,)
