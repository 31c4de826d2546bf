"""Calibration error: exact magnitudes, seeded directions, zero allowed."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robot.sim.calibration_error import CalibrationError, perturb_transform, transform_error


def _flange_T_camera() -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [0.1, -0.2, 1.4]).as_matrix()
    T[:3, 3] = [0.05, -0.02, 0.08]
    return T


def test_default_error_is_1mm_and_0_3_degrees():
    true = _flange_T_camera()
    told = CalibrationError().told(true, seed=4)
    dt, dr = transform_error(true, told)
    assert dt == pytest.approx(0.001, abs=1e-12)
    assert np.degrees(dr) == pytest.approx(0.3, abs=1e-9)
    assert np.allclose(told[:3, :3] @ told[:3, :3].T, np.eye(3))


def test_seeded_directions():
    true = _flange_T_camera()
    a = perturb_transform(true, 0.002, 0.01, seed=1)
    assert np.array_equal(a, perturb_transform(true, 0.002, 0.01, seed=1))
    assert not np.allclose(a, perturb_transform(true, 0.002, 0.01, seed=2))


def test_zero_error_is_the_truth_and_negative_is_refused():
    true = _flange_T_camera()
    assert np.allclose(CalibrationError(0.0, 0.0).told(true, seed=0), true)
    with pytest.raises(ValueError, match="must be >= 0"):
        perturb_transform(true, -0.001, 0.0, seed=0)
    with pytest.raises(ValueError, match="4 x 4"):
        perturb_transform(np.eye(3), 0.001, 0.0, seed=0)
