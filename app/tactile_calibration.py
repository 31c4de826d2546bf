"""The tactile calibration procedure: presses on the flat support at known depths.

1. The camera sees the support; a RANSAC plane fit (:func:`perception.plane.fit_plane`)
   of its depth, through the told camera pose, gives the plane and where to press
   (where the optical axis meets it); the motion layer's depth limit is set to it.
2. The pad goes face-down (its z along the plane normal) 15 mm above that point;
   the bias is taken there, out of contact.
3. A guarded descent (the motion layer's primitive, checked every control cycle)
   stops at first touch (any taxel above 0.15 mm through the told calibration).
4. The pad backs off 1 mm, then steps down along the normal to known depths
   (linear moves: -0.6 .. 2.0 mm past the touch), and at each averages
   ``frames_per_depth`` frames of bias-free volts per taxel.
5. The contact depth of the pad is the hinge of the mean signal (deformation zero
   before it, linear after; a bounded 1-D least squares); each taxel's
   ``deformation = gain * (bias - volts) + offset`` is then the least squares
   line through its pressed samples against the known deformations
   (:func:`fit_taxel_calibration`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np
from scipy.optimize import minimize_scalar

from app.cell import Cell
from app.hand_eye_calibration import CalibrationFailed, wait_for
from perception.deprojection import depth_to_camera_points, to_world
from perception.plane import fit_plane
from robot.interfaces import MotionHandle, MotionStatus, TactileFrame
from robot.safety import SafetyError

log = logging.getLogger(__name__)

HOVER_M = 0.015
TOUCH_THRESHOLD_M = 0.00015
DEPTHS_M = tuple(np.round(np.arange(-0.6, 2.01, 0.2) * 1e-3, 6))  # past the first touch


@dataclass
class TactileCalibrationResult:
    """Per-taxel ``gain_m_per_V`` and ``offset_m`` (rows, cols) and the data they fit."""

    gain_m_per_V: np.ndarray
    offset_m: np.ndarray
    depths_m: np.ndarray  # (K,) commanded depth past the first touch
    signal_v: np.ndarray  # (K, rows, cols) mean bias-free volts drop (bias - volts)
    contact_depth_m: float  # the hinge: where the pad meets the support, on the depth axis
    rms_residual_m: float  # of the per-taxel lines, over the pressed samples


def fit_contact_depth(depths_m: np.ndarray, signal_v: np.ndarray) -> float:
    """The hinge ``c`` of ``signal = a * max(0, depth - c)`` fitted to the mean over taxels."""
    d = np.asarray(depths_m, dtype=float)
    s = np.asarray(signal_v, dtype=float).reshape(len(d), -1).mean(axis=1)

    def cost(c: float) -> float:
        h = np.maximum(d - c, 0.0)
        a = float(h @ s / max(h @ h, 1e-18))
        return float(np.sum((s - a * h) ** 2))

    res = minimize_scalar(
        cost,
        bounds=(float(d.min()), float(d.max()) - 0.4e-3),
        method="bounded",
        options={"xatol": 1e-7},
    )
    return float(res.x)


def fit_taxel_calibration(
    depths_m: np.ndarray,
    signal_v: np.ndarray,
    contact_depth_m: float,
    min_deformation_m: float = 0.2e-3,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Per taxel, least squares ``deformation = gain * signal + offset`` on the pressed samples.

    ``deformation = depth - contact_depth``; samples pressed less than
    ``min_deformation_m`` (where the elastomer's first contact is not yet uniform)
    are left out. Returns (gain, offset) shaped like one map, and the RMS residual (m).
    """
    d = np.asarray(depths_m, dtype=float) - contact_depth_m
    S = np.asarray(signal_v, dtype=float)
    shape = S.shape[1:]
    S = S.reshape(len(d), -1)
    use = d >= min_deformation_m
    if use.sum() < 3:
        raise CalibrationFailed(
            f"only {int(use.sum())} presses deeper than "
            f"{min_deformation_m * 1e3:.1f} mm past the contact: need 3"
        )
    gain = np.empty(S.shape[1])
    offset = np.empty(S.shape[1])
    res = []
    for i in range(S.shape[1]):
        A = np.column_stack([S[use, i], np.ones(int(use.sum()))])
        (g, o), *_ = np.linalg.lstsq(A, d[use], rcond=None)
        gain[i], offset[i] = g, o
        res.append(A @ [g, o] - d[use])
    if not np.all(np.isfinite(gain)) or np.any(gain <= 0):
        raise CalibrationFailed(
            "a taxel's signal does not grow with the press depth "
            f"(gains {np.round(gain, 6).tolist()} m/V)"
        )
    return gain.reshape(shape), offset.reshape(shape), float(np.sqrt(np.mean(np.square(res))))


def face_down(normal: np.ndarray, point: np.ndarray) -> np.ndarray:
    z = normal / np.linalg.norm(normal)
    x = np.cross([0.0, 1.0, 0.0], z)
    if np.linalg.norm(x) < 1e-6:
        x = np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = point
    return T


def support_plane(cell: Cell) -> tuple[np.ndarray, np.ndarray]:
    """(point where the optical axis meets the support, its normal toward the camera)."""
    frame = cell.camera.capture()
    pts_cam, _ = depth_to_camera_points(frame.depth_m, frame.K, step=4)
    if len(pts_cam) < 100:
        raise CalibrationFailed(f"the camera sees too little depth ({len(pts_cam)} points)")
    pose = np.asarray(frame.camera_pose, dtype=float)
    plane = fit_plane(to_world(pts_cam, pose), viewpoint=pose[:3, 3])
    axis = pose[:3, 2]
    denom = float(plane.normal @ axis)
    if abs(denom) < 0.2:
        raise CalibrationFailed("the camera looks at the support too obliquely to press on it")
    s = float(plane.normal @ (plane.point - pose[:3, 3])) / denom
    return pose[:3, 3] + s * axis, plane.normal


def mean_signal(cell: Cell, n: int) -> np.ndarray:
    """Mean ``bias - volts`` over ``n`` fresh frames."""
    period = 1.0 / 1000.0
    acc = []
    last = -np.inf
    for _ in range(20 * n):
        f = cell.tactile.latest()
        if isinstance(f, TactileFrame) and f.timestamp > last:
            acc.append(-np.asarray(f.volts, dtype=float))
            last = f.timestamp
            if len(acc) >= n:
                break
        cell.clock.sleep(period)
    if len(acc) < n:
        raise CalibrationFailed(f"the pad gave {len(acc)} of {n} frames")
    return np.mean(acc, axis=0)


def guarded_touch(
    cell: Cell, normal: np.ndarray, speed_m_s: float, max_m: float, what: str
) -> np.ndarray:
    """Descend along -normal at ``speed_m_s`` for at most ``max_m`` until a taxel passes the
    touch threshold; the told pad pose there. ``what`` names the descent in the errors."""
    try:
        r = wait_for(
            cell,
            cell.motion.guarded_move(
                -normal,
                speed_m_s,
                max_m,
                lambda f: float(np.max(f.deformation_m)) > TOUCH_THRESHOLD_M,
                "pad",
            ),
        )
    except SafetyError as err:
        raise CalibrationFailed(f"{what}: refused by the safety envelope: {err}") from None
    if r.status != MotionStatus.TRIGGERED:
        raise CalibrationFailed(f"{what}: nothing felt: {r.status}: {r.reason}")
    return np.asarray(r.extra["trigger_pose"], dtype=float)


def move_and_wait(cell: Cell, start: Callable[[], MotionHandle], what: str) -> None:
    """Start a motion (``start()`` returns its handle) and wait for it to succeed."""
    try:
        r = wait_for(cell, start())
    except SafetyError as err:
        raise CalibrationFailed(f"{what}: refused by the safety envelope: {err}") from None
    if r.status != MotionStatus.SUCCEEDED:
        raise CalibrationFailed(f"{what}: {r.status}: {r.reason}")


def calibrate_tactile(
    cell: Cell, frames_per_depth: int = 50, depths_m: tuple[float, ...] = DEPTHS_M
) -> TactileCalibrationResult:
    """Run the procedure on a connected cell (see the module doc)."""
    point, normal = support_plane(cell)
    cell.motion.set_plane(point, normal)
    hover = face_down(normal, point + HOVER_M * normal)
    move_and_wait(
        cell, lambda: cell.motion.move_to(hover, "pad"), "to the hover pose above the support"
    )
    cell.tactile.compute_bias()
    touch = guarded_touch(cell, normal, 0.002, HOVER_M + 0.003, "the descent onto the support")
    h_touch = float(normal @ (touch[:3, 3] - point))
    signals = []
    for depth in depths_m:
        T = hover.copy()
        T[:3, 3] = point + (h_touch - depth) * normal
        move_and_wait(
            cell,
            partial(cell.motion.move_linear, T, "pad", max_speed_m_s=0.005),
            f"press to {depth * 1e3:.2f} mm",
        )
        signals.append(mean_signal(cell, frames_per_depth))
    move_and_wait(
        cell, lambda: cell.motion.move_linear(hover, "pad", max_speed_m_s=0.01), "retract"
    )
    S = np.array(signals)
    d = np.asarray(depths_m, dtype=float)
    c = fit_contact_depth(d, S)
    gain, offset, rms = fit_taxel_calibration(d, S, c)
    log.info("contact %.3f mm past the touch; gains %s m/V", c * 1e3, np.round(gain, 6))
    return TactileCalibrationResult(gain, offset, d, S, c, rms)


def bench_row(seed: int) -> dict:
    """One seed of the simulated cell: gains against the contact model's truth (bench)."""
    from app.cell import build_sim_cell
    from app.config import load_config

    cfg = load_config()
    cell = build_sim_cell(cfg, "calibration_board", seed)
    cell.connect()
    try:
        res = calibrate_tactile(cell)
    finally:
        cell.close()
    truth = cell.tactile.contact_model.voltage.true.scale_m_per_v  # type: ignore[attr-defined]
    err = np.abs(res.gain_m_per_V / truth - 1.0) * 100
    told = np.asarray(cfg.calibration.tactile.gain_m_per_V).reshape(truth.shape)
    return {
        "seed": seed,
        "max_gain_error_pct": round(float(err.max()), 3),
        "median_gain_error_pct": round(float(np.median(err)), 3),
        "told_max_gain_error_pct": round(float(np.abs(told / truth - 1).max() * 100), 3),
        "max_abs_offset_mm": round(float(np.abs(res.offset_m).max() * 1e3), 4),
        "rms_residual_mm": round(res.rms_residual_m * 1e3, 4),
    }
