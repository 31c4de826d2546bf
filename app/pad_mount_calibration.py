"""The pad-mount calibration procedure: flange -> pad from presses on the support and a peg.

Run it after ``calibrate hand-eye`` and ``calibrate tactile`` (it relies on the
camera's plane and the pad's deformation map through the told calibration).

1. **Height (pad z).** The camera fits the support plane
   (:func:`app.tactile_calibration.support_plane`); the pad goes face-down over
   it, takes its bias in the air, descends guarded to first touch and steps
   through known depths; the hinge of the mean signal
   (:func:`app.tactile_calibration.fit_contact_depth`) is where the face meets
   the support. The told pad's height over the plane there is the mount's error
   along the pad z (with the sign that moves the told face onto the support).
2. **Where the peg is.** In the camera's cloud the one blob standing the peg's
   height over the plane with the peg's top size
   (:func:`perception.pad_mount.locate_peg`): the aim for the presses.
3. **Presses on the peg (pad x, y).** Face-down, yawed about the plane normal
   through the aim (``YAWS_DEG``), the pad descends guarded onto the pin's tip,
   presses ``PRESS_M`` further and averages the deformation map; the map read in the
   air is taken away (the taxels' offsets: the tactile calibration puts the pad's
   tilt there, a ramp along the rows that would pull the centroid). The contact
   centroid (:func:`perception.tactile.contact_centroid`, weighted, on the pad's
   taxel geometry) of each press goes to :func:`perception.pad_mount.solve_pad_offset`,
   which gives the offset and the felt point together. Each further round
   (``ROUNDS`` in all) aims the corrected pad centre at that point
   (:func:`next_offset`), so the last centroids are read near the pad's centre,
   where they are unbiased.
4. The overlay written holds ``calibration.flange_T_pad``: the told mount with its
   translation moved by the offset (its rotation as told).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from functools import partial

import numpy as np
from scipy.spatial.transform import Rotation

from app.cell import Cell
from app.hand_eye_calibration import CalibrationFailed
from app.tactile_calibration import (
    face_down,
    fit_contact_depth,
    guarded_touch,
    mean_signal,
    move_and_wait,
    support_plane,
)
from perception.deprojection import depth_to_camera_points, to_world
from perception.pad_mount import PadMountError, PadOffset, locate_peg, solve_pad_offset
from perception.tactile import contact_centroid
from robot.interfaces import TactileFrame

log = logging.getLogger(__name__)

HOVER_M = 0.005  # over the plane or the peg's tip, before a descent
DESCENT_M_S = 0.004
PRESS_M = 0.0015  # pressed past the first touch on the peg
PLANE_DEPTHS_M = tuple(np.round(np.arange(-0.4, 1.01, 0.2) * 1e-3, 6))  # past the first touch
YAWS_DEG = (0.0, 90.0, 180.0, 270.0)
ROUNDS = 3
FRAMES = 30


@dataclass(frozen=True)
class PegSize:
    """The peg's top as the camera sees it (x, y extent, metres) and its tip's height over
    the support (metres)."""

    size_m: tuple[float, float]
    height_m: float


@dataclass
class Press:
    """One press on the peg: the told pad pose at it and the contact centroid (pad frame)."""

    yaw_deg: float
    pad_pose_told: np.ndarray
    centroid_pad: np.ndarray
    max_deformation_m: float


@dataclass
class PadMountRun:
    """What the procedure measured, and the calibrated mount."""

    flange_T_pad: np.ndarray  # the calibrated mount
    offset_pad: np.ndarray  # (3,) moved from the told mount, in the told pad frame
    fit: PadOffset  # the last round's solve
    plane_contact_height_m: float  # told pad height over the plane where the face met it
    peg_seen_world: np.ndarray  # (3,) the camera's peg top
    presses: list[Press] = field(default_factory=list)  # the last round's


def _with_yaw(normal: np.ndarray, point: np.ndarray, yaw_deg: float) -> np.ndarray:
    T = face_down(normal, point)
    T[:3, :3] = T[:3, :3] @ Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    return T


def _mean_map(cell: Cell, n: int) -> np.ndarray:
    """Mean deformation map (metres) over ``n`` fresh frames."""
    acc: list[np.ndarray] = []
    last = -np.inf
    for _ in range(20 * n):
        f = cell.tactile.latest()
        if isinstance(f, TactileFrame) and f.timestamp > last:
            acc.append(np.asarray(f.deformation_m, dtype=float))
            last = f.timestamp
            if len(acc) >= n:
                break
        cell.clock.sleep(1e-3)
    if len(acc) < n:
        raise CalibrationFailed(f"the pad gave {len(acc)} of {n} frames")
    return np.mean(acc, axis=0)


def plane_contact_height(cell: Cell, point: np.ndarray, normal: np.ndarray) -> float:
    """Told pad height over the plane at which the face meets it (step 1)."""
    hover = face_down(normal, point + HOVER_M * normal)
    move_and_wait(cell, lambda: cell.motion.move_to(hover, "pad"), "to the hover over the support")
    cell.tactile.compute_bias()
    touch = guarded_touch(
        cell, normal, DESCENT_M_S, HOVER_M + 0.003, "the descent onto the support"
    )
    h_touch = float(normal @ (touch[:3, 3] - point))
    back = hover.copy()
    signals = []
    for depth in PLANE_DEPTHS_M:
        back[:3, 3] = point + (h_touch - depth) * normal
        move_and_wait(
            cell,
            partial(cell.motion.move_linear, back.copy(), "pad", max_speed_m_s=0.005),
            f"press to {depth * 1e3:.2f} mm",
        )
        signals.append(mean_signal(cell, FRAMES))
    move_and_wait(cell, lambda: cell.motion.move_linear(hover, "pad", 0.01), "retract")
    c = fit_contact_depth(np.asarray(PLANE_DEPTHS_M), np.array(signals))
    return h_touch - c


def _see_peg(cell: Cell, peg: PegSize, point: np.ndarray, normal: np.ndarray) -> np.ndarray:
    frame = cell.camera.capture()
    pts_cam, _ = depth_to_camera_points(frame.depth_m, frame.K, step=1)
    pts = to_world(pts_cam, np.asarray(frame.camera_pose, dtype=float))
    try:
        seen = locate_peg(pts, point, normal, peg.height_m, peg.size_m)
    except PadMountError as err:
        raise CalibrationFailed(str(err)) from None
    log.info("peg seen at %s (%d points)", np.round(seen.top_center, 5), seen.points)
    return seen.top_center


def press_peg(
    cell: Cell,
    aim: np.ndarray,
    normal: np.ndarray,
    yaw_deg: float,
    offset: np.ndarray,
    pitch_m: float,
) -> Press:
    """One press: the corrected pad centre (told pose moved by ``offset``) over ``aim``."""
    T = _with_yaw(normal, aim + HOVER_M * normal, yaw_deg)
    T[:3, 3] -= T[:3, :3] @ np.array([offset[0], offset[1], 0.0])
    where = f"peg press at yaw {yaw_deg:.0f} deg"
    move_and_wait(cell, lambda: cell.motion.move_to(T, "pad"), f"{where}: to the hover")
    cell.tactile.compute_bias()
    air = _mean_map(cell, FRAMES)  # the per-taxel offsets (and any tilt they absorbed)
    touch = guarded_touch(cell, normal, DESCENT_M_S, HOVER_M + 0.004, where)
    pressed = touch.copy()
    pressed[:3, 3] -= PRESS_M * normal
    move_and_wait(
        cell, partial(cell.motion.move_linear, pressed, "pad", max_speed_m_s=0.002), where
    )
    q = np.asarray(cell.arm.joint_positions(), dtype=float)
    pose = cell.kinematics.fk(q, "pad")
    tactile_map = _mean_map(cell, FRAMES) - air
    move_and_wait(cell, lambda: cell.motion.move_linear(T, "pad", 0.01), f"{where}: retract")
    pitch = pitch_m
    rows, cols = tactile_map.shape
    try:
        # the plain weighted centroid: exact at the pad's centre, near unit slope around it
        c = contact_centroid(tactile_map, pitch, "weighted")
    except ValueError as err:
        raise CalibrationFailed(f"{where}: {err}") from None
    # the weighted centroid cannot read past the outer taxels' centres: near them, the tip
    # is at (or past) the pad's edge and the reading means little
    edge = 0.9 * (np.array([rows, cols]) / 2 - 0.5) * pitch
    if abs(c[0]) > edge[0] or abs(c[1]) > edge[1]:
        raise CalibrationFailed(
            f"{where}: the peg was felt at the pad's edge ({c[0] * 1e3:.1f}, {c[1] * 1e3:.1f}) "
            "mm: the camera's aim is too far off"
        )
    return Press(yaw_deg, pose, c, float(tactile_map.max()))


def next_offset(aims: list[np.ndarray], reads: list[np.ndarray]) -> np.ndarray:
    """The in-plane offset to aim the next round with (pad x, y; metres).

    A round aimed with offset ``a`` reads ``d = m (e - a)`` (the solve's correction:
    the centroids' slope ``m`` is about 1 but not exactly, and no longer linear far from
    the centre). Per axis, the secant through the last two rounds gives ``m`` and the
    zero of ``d``; with one round, or rounds aimed too alike, or a slope outside
    0.3 .. 3, the correction is taken at face value (``m = 1``).
    """
    a, d = aims[-1], reads[-1]
    out = a + d
    if len(aims) >= 2:
        da = a - aims[-2]
        for k in range(2):
            if abs(da[k]) < 2e-5:
                continue
            m = (reads[-2][k] - d[k]) / da[k]
            if 0.3 <= m <= 3.0:
                out[k] = a[k] + d[k] / m
    return out


def calibrate_pad_mount(
    cell: Cell,
    peg: PegSize,
    pitch_m: float,
    yaws_deg: tuple[float, ...] = YAWS_DEG,
    rounds: int = ROUNDS,
) -> PadMountRun:
    """Run the procedure on a connected cell (see the module doc)."""
    point, normal = support_plane(cell)
    cell.motion.set_plane(point, normal)
    peg_seen = _see_peg(cell, peg, point, normal)
    h_contact = plane_contact_height(cell, point, normal)
    e_z = -h_contact  # the true face is where the told one would be moved by e_z along z
    aim = peg_seen.copy()
    offset = np.array([0.0, 0.0, e_z])
    presses: list[Press] = []
    fit: PadOffset | None = None
    aims: list[np.ndarray] = []  # the offsets each round aimed with
    reads: list[np.ndarray] = []  # and what the round's solve moved them by
    for r in range(rounds):
        presses = [press_peg(cell, aim, normal, yaw, offset, pitch_m) for yaw in yaws_deg]
        try:
            fit = solve_pad_offset(
                [p.pad_pose_told for p in presses], [p.centroid_pad for p in presses], e_z
            )
        except PadMountError as err:
            raise CalibrationFailed(str(err)) from None
        aims.append(offset[:2].copy())
        reads.append(fit.offset_pad[:2] - offset[:2])
        offset = np.array([*next_offset(aims, reads), e_z])
        aim = fit.point_world
        log.info(
            "round %d: offset %s mm, felt point %s, residual %.3f mm RMS",
            r + 1,
            np.round(offset * 1e3, 3),
            np.round(aim, 5),
            fit.rms_m * 1e3,
        )
    assert fit is not None
    told = cell.kinematics.tool_frames["pad"]
    X = np.array(told, dtype=float)
    X[:3, 3] = told[:3, 3] + told[:3, :3] @ offset
    return PadMountRun(X, offset, fit, h_contact, peg_seen, presses)
