"""Simulated SIA5F: executes joint trajectories on the virtual clock.

Also the nominal tool mount of the simulated cell (``NOMINAL_FLANGE_T_CAMERA``,
``NOMINAL_FLANGE_T_PAD``) and its home posture ``NOMINAL_Q_HOME``; the cell
configuration's default calibration carries the same numbers.
"""

from __future__ import annotations

import numpy as np


def _pose(columns: tuple[list[float], list[float], list[float]], p: list[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.column_stack(columns)
    T[:3, 3] = p
    return T


# Flange axes: x = approach direction (tool0 z), y, z = x × y.
# Camera (OpenCV optical): z along the approach, x = flange y, y = flange z;
# 3 cm behind the flange, 5 cm to the side (flange +z).
NOMINAL_FLANGE_T_CAMERA = _pose(([0, 1, 0], [0, 0, 1], [1, 0, 0]), [-0.03, 0.0, 0.05])
# Pad: face centre 8.5 cm out along the approach; z back toward the flange,
# x (6-taxel side) = flange y, y = flange -z.
NOMINAL_FLANGE_T_PAD = _pose(([0, 1, 0], [0, 0, -1], [-1, 0, 0]), [0.085, 0.0, 0.0])
NOMINAL_TOOL_FRAMES = {"camera": NOMINAL_FLANGE_T_CAMERA, "pad": NOMINAL_FLANGE_T_PAD}
# Camera looking straight down from (0.42, 0, 0.52), image x = world +y, image y = world +x.
NOMINAL_Q_HOME = np.array([0.0, 0.05624, 0.0, 0.05698, 0.0, -1.57154, 0.0])
