"""Eye-in-hand calibration from views of a ChArUco board: flange -> camera.

Pure computation (OpenCV, numpy, scipy), no robot imports:

* :func:`detect_board` finds the board's inner corners in an image
  (``cv2.aruco.CharucoDetector``) and :func:`board_pose` fits
  ``camera_T_board`` to them (``cv2.solvePnP``, iterative, refined by
  Levenberg-Marquardt), with the RMS reprojection error in pixels.
* :func:`solve_hand_eye` runs ``cv2.calibrateHandEye`` (TSAI, PARK,
  DANIILIDIS) on pairs ``(base_T_flange, camera_T_board)``, scores each
  closed-form answer by how well it makes the board stand still in the base
  frame (:func:`hand_eye_residuals`), keeps the best, and refines it by
  least squares on the corners' reprojection error over all views, jointly
  with ``base_T_board`` (the closed forms only see the PnP poses, whose depth
  and tilt are the least certain parts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

HAND_EYE_METHODS = {
    "TSAI": cv2.CALIB_HAND_EYE_TSAI,
    "PARK": cv2.CALIB_HAND_EYE_PARK,
    "DANIILIDIS": cv2.CALIB_HAND_EYE_DANIILIDIS,
}


class HandEyeError(ValueError):
    """The views do not determine the hand-eye transform (too few, degenerate, bad input)."""


@dataclass(frozen=True)
class CharucoTarget:
    """A ChArUco board: squares, their side and the markers' side (m), the aruco dictionary."""

    squares_x: int
    squares_y: int
    square_m: float
    marker_m: float
    dictionary: str = "DICT_5X5_100"

    def board(self) -> cv2.aruco.CharucoBoard:
        """The OpenCV board; :class:`HandEyeError` naming what is wrong with the description."""
        if not (3 <= self.squares_x <= 30 and 3 <= self.squares_y <= 30):
            raise HandEyeError(
                f"a board has 3 to 30 squares a side, got {self.squares_x} x {self.squares_y}"
            )
        if not (math.isfinite(self.square_m) and 0.002 <= self.square_m <= 0.5):
            raise HandEyeError(f"square_m must be within [0.002, 0.5] m, got {self.square_m}")
        if not hasattr(cv2.aruco, self.dictionary) or not self.dictionary.startswith("DICT_"):
            raise HandEyeError(f"unknown aruco dictionary {self.dictionary!r}")
        if not 0 < self.marker_m < self.square_m:
            raise HandEyeError(
                f"marker_m ({self.marker_m}) must lie in (0, square_m {self.square_m})"
            )
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(
            (self.squares_x, self.squares_y), self.square_m, self.marker_m, d
        )

    @property
    def n_corners(self) -> int:
        return (self.squares_x - 1) * (self.squares_y - 1)


@dataclass(frozen=True)
class BoardView:
    """The board's inner corners seen in one image, and the board's pose fitted to them."""

    corner_ids: np.ndarray  # (M,) int
    corners_px: np.ndarray  # (M, 2) float
    object_points: np.ndarray  # (M, 3) board frame, metres
    camera_T_board: np.ndarray  # (4, 4)
    reprojection_px: float  # RMS


@dataclass(frozen=True)
class HandEyeResult:
    """The calibrated flange -> camera and how well it explains the views."""

    flange_T_camera: np.ndarray
    base_T_board: np.ndarray
    method: str
    residuals: dict[str, dict[str, float]] = field(default_factory=dict)  # per method + refined
    reprojection_px: float = float("nan")  # RMS over all corners of all views, refined


def _check_image(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise HandEyeError(f"image must be uint8 (H, W) or (H, W, 3), got {img.dtype} {img.shape}")
    return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img


def _check_K(K: np.ndarray) -> np.ndarray:
    K = np.asarray(K, dtype=float)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise HandEyeError(f"K must be a finite 3 x 3 intrinsic matrix, got {K.tolist()}")
    return K


def _check_transform(T: np.ndarray, name: str) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise HandEyeError(f"{name} must be a finite 4 x 4 transform")
    R = T[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise HandEyeError(f"{name} has no rotation matrix in its top-left 3 x 3")
    return T


def _to_T(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3))[0]
    T[:3, 3] = np.asarray(tvec, dtype=float).reshape(3)
    return T


def detect_board(
    image: np.ndarray, target: CharucoTarget, K: np.ndarray, min_corners: int = 6
) -> BoardView | None:
    """The board in ``image`` (RGB or grey uint8) and its pose; None when too little is seen."""
    grey = _check_image(image)
    K = _check_K(K)
    board = target.board()
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(grey)
    if ids is None or len(ids) < max(min_corners, 4):
        return None
    index: np.ndarray[tuple[int], np.dtype[np.intp]] = np.asarray(ids, dtype=np.intp).reshape(-1)
    px = np.asarray(corners, dtype=float).reshape(-1, 2)
    obj = np.asarray(board.getChessboardCorners(), dtype=float)[index]
    return board_pose(index, px, obj, K)


def board_pose(
    ids: np.ndarray, corners_px: np.ndarray, object_points: np.ndarray, K: np.ndarray
) -> BoardView | None:
    """``camera_T_board`` fitted to corners (no lens distortion: images are rectified)."""
    ok, rvec, tvec = cv2.solvePnP(object_points, corners_px, K, None, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(object_points, corners_px, K, None, rvec, tvec)
    proj, _ = cv2.projectPoints(object_points, rvec, tvec, K, None)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - corners_px) ** 2, axis=1))))
    T = _to_T(rvec, tvec)
    if T[2, 3] <= 0:
        return None
    return BoardView(ids, corners_px, object_points, T, rms)


def hand_eye_residuals(
    base_T_flange: list[np.ndarray], camera_T_board: list[np.ndarray], flange_T_camera: np.ndarray
) -> dict[str, float]:
    """How much the board seems to move in the base frame through ``flange_T_camera``.

    Each view gives ``base_T_board = base_T_flange @ flange_T_camera @
    camera_T_board``; a perfect calibration makes them all equal. Returns the
    RMS and maximum of their distances from their mean, in translation (m)
    and rotation (rad).
    """
    boards = [A @ flange_T_camera @ B for A, B in zip(base_T_flange, camera_T_board, strict=True)]
    rots = Rotation.from_matrix(np.array([T[:3, :3] for T in boards]))
    mean_rot = rots.mean()
    ang = (mean_rot.inv() * rots).magnitude()
    t = np.array([T[:3, 3] for T in boards])
    d = np.linalg.norm(t - t.mean(axis=0), axis=1)
    return {
        "translation_rms_m": float(np.sqrt(np.mean(d**2))),
        "translation_max_m": float(d.max()),
        "rotation_rms_rad": float(np.sqrt(np.mean(ang**2))),
        "rotation_max_rad": float(ang.max()),
    }


def _mean_board(
    base_T_flange: list[np.ndarray], camera_T_board: list[np.ndarray], X: np.ndarray
) -> np.ndarray:
    boards = [A @ X @ B for A, B in zip(base_T_flange, camera_T_board, strict=True)]
    T = np.eye(4)
    T[:3, :3] = Rotation.from_matrix(np.array([b[:3, :3] for b in boards])).mean().as_matrix()
    T[:3, 3] = np.mean([b[:3, 3] for b in boards], axis=0)
    return T


def _pack(T: np.ndarray) -> np.ndarray:
    return np.concatenate([Rotation.from_matrix(T[:3, :3]).as_rotvec(), T[:3, 3]])


def _unpack(x: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
    T[:3, 3] = x[3:6]
    return T


def _refine(
    base_T_flange: list[np.ndarray],
    views: list[BoardView],
    K: np.ndarray,
    X0: np.ndarray,
    board0: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Least squares on every corner's reprojection over ``(flange_T_camera, base_T_board)``."""
    flange_T_base = [np.linalg.inv(A) for A in base_T_flange]

    def residual(x: np.ndarray) -> np.ndarray:
        camera_T_flange = np.linalg.inv(_unpack(x[:6]))
        base_T_board = _unpack(x[6:])
        out = []
        for F, v in zip(flange_T_base, views, strict=True):
            T = camera_T_flange @ F @ base_T_board
            p = v.object_points @ T[:3, :3].T + T[:3, 3]
            uv = p @ K.T
            out.append((uv[:, :2] / uv[:, 2:3] - v.corners_px).ravel())
        return np.concatenate(out)

    sol = least_squares(
        residual, np.concatenate([_pack(X0), _pack(board0)]), method="lm", x_scale="jac"
    )
    rms = float(np.sqrt(np.mean(sol.fun**2) * 2))
    return _unpack(sol.x[:6]), _unpack(sol.x[6:]), rms


def solve_hand_eye(
    base_T_flange: list[np.ndarray],
    views: list[BoardView],
    K: np.ndarray,
    methods: tuple[str, ...] = ("TSAI", "PARK", "DANIILIDIS"),
    refine: bool = True,
) -> HandEyeResult:
    """flange -> camera from at least 3 views with distinct rotations (see the module doc)."""
    K = _check_K(K)
    if len(base_T_flange) != len(views):
        raise HandEyeError(f"{len(base_T_flange)} arm poses for {len(views)} board views")
    if len(views) < 3:
        raise HandEyeError(f"hand-eye calibration needs at least 3 views, got {len(views)}")
    unknown = [m for m in methods if m not in HAND_EYE_METHODS]
    if unknown or not methods:
        raise HandEyeError(
            f"unknown hand-eye method(s) {unknown}; choose from {', '.join(HAND_EYE_METHODS)}"
        )
    A = [_check_transform(T, f"base_T_flange[{i}]") for i, T in enumerate(base_T_flange)]
    B = [v.camera_T_board for v in views]
    rots = Rotation.from_matrix(np.array([T[:3, :3] for T in A]))
    spread = (rots[0].inv() * rots).magnitude().max()
    if spread < np.radians(2.0):
        raise HandEyeError(
            f"the arm poses differ by at most {np.degrees(spread):.2f} deg in "
            "rotation: hand-eye calibration needs views from varied directions"
        )
    residuals: dict[str, dict[str, float]] = {}
    candidates: dict[str, np.ndarray] = {}
    for name in methods:
        R, t = cv2.calibrateHandEye(
            [T[:3, :3] for T in A],
            [T[:3, 3] for T in A],
            [T[:3, :3] for T in B],
            [T[:3, 3] for T in B],
            method=HAND_EYE_METHODS[name],
        )
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = R, t.reshape(3)
        if not np.all(np.isfinite(X)):
            continue
        candidates[name] = X
        residuals[name] = hand_eye_residuals(A, B, X)
    if not candidates:
        raise HandEyeError("cv2.calibrateHandEye found no finite solution")
    best = min(
        candidates,
        key=lambda m: residuals[m]["translation_rms_m"] + 0.1 * residuals[m]["rotation_rms_rad"],
    )  # 1 mrad ~ 0.1 mm at the board
    X = candidates[best]
    board = _mean_board(A, B, X)
    rms = float("nan")
    method = best
    if refine:
        X, board, rms = _refine(A, views, K, X, board)
        method = f"{best}+reprojection"
        residuals["refined"] = hand_eye_residuals(A, B, X)
    return HandEyeResult(X, board, method, residuals, rms)
