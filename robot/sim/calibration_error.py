"""Calibration error: the transforms the simulator tells the application versus the true ones.

The simulated cell keeps the *true* flange -> camera and flange -> pad
transforms; the application is told versions perturbed by a fixed translation
(default 1 mm) and rotation (default 0.3 deg) in seeded random directions, so
perception and touch disagree by a realistic amount. Zero error is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def perturb_transform(
    T: np.ndarray,
    translation_m: float,
    rotation_rad: float,
    seed: int | np.random.Generator,
) -> np.ndarray:
    """``T`` composed with an error of exactly ``translation_m`` and ``rotation_rad``.

    The error ``E`` (rotation about a random axis, translation along a random
    direction, both drawn from ``seed``, an int or a Generator) acts in the
    child frame: ``T @ E``.
    """
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"transform must be 4 x 4, got shape {T.shape}")
    if translation_m < 0 or rotation_rad < 0:
        raise ValueError(
            f"calibration error must be >= 0, got {translation_m} m and {rotation_rad} rad"
        )
    if isinstance(seed, np.random.Generator):
        rng = seed
    else:
        rng = np.random.default_rng([int(seed), 31])
    E = np.eye(4)
    E[:3, :3] = Rotation.from_rotvec(rotation_rad * _unit(rng)).as_matrix()
    E[:3, 3] = translation_m * _unit(rng)
    return T @ E


@dataclass(frozen=True)
class CalibrationError:
    """How far the told calibration is from the truth."""

    translation_m: float = 0.001
    rotation_rad: float = float(np.radians(0.3))

    def told(self, true_T: np.ndarray, seed: int | np.random.Generator) -> np.ndarray:
        """The transform the application is told for a true one."""
        return perturb_transform(true_T, self.translation_m, self.rotation_rad, seed)


def transform_error(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(translation m, rotation rad) of ``inv(a) @ b``."""
    E = np.linalg.inv(a) @ b
    angle = float(np.linalg.norm(Rotation.from_matrix(E[:3, :3]).as_rotvec()))
    return float(np.linalg.norm(E[:3, 3])), angle
