"""The ChArUco board of the simulated cell: drawn by OpenCV, mapped onto the support."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robot.sim.board import charuco_board, world_T_board
from robot.sim.renderer import CLASS_PLANE, Renderer
from robot.sim.scene import SceneError, load_scene, scene_from_dict
from robot.sim.world import World


@pytest.fixture(scope="module")
def board_render():
    scene = load_scene("calibration_board")
    world = World.from_scene(scene)
    frame = Renderer(world, width=1280, height=720, seed=3).render(scene.camera.world_T_camera)
    return scene, world, frame


def test_the_board_is_detected_where_the_scene_puts_it(board_render) -> None:
    scene, world, frame = board_render
    board = charuco_board(scene.board)
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(
        cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY)
    )
    n_inner = (scene.board.squares_x - 1) * (scene.board.squares_y - 1)
    assert ids is not None and len(ids) == n_inner  # every inner corner seen
    obj = board.getChessboardCorners()[ids.ravel()]
    ok, rvec, tvec = cv2.solvePnP(obj, corners, frame.K, None)
    assert ok
    truth = np.linalg.inv(frame.world_T_camera) @ world_T_board(world.world_T_plane, scene.board)
    R = cv2.Rodrigues(rvec)[0]
    assert np.linalg.norm(tvec.ravel() - truth[:3, 3]) < 0.5e-3
    angle = np.degrees(np.linalg.norm(cv2.Rodrigues(truth[:3, :3].T @ R)[0]))
    assert angle < 0.2


def test_board_pixels_stay_plane_in_the_ground_truth(board_render) -> None:
    scene, _, frame = board_render
    centre = frame.classes[300:420, 560:720]
    assert np.all(centre == CLASS_PLANE)
    grey = frame.rgb[300:420, 560:720].astype(float)
    # black squares and white paper: the board, not the beige support
    assert grey.min() < 40 and grey.max() > 150
    assert np.abs(grey[..., 0] - grey[..., 2]).mean() < 8


def test_a_board_larger_than_the_plane_is_refused() -> None:
    data = load_scene("calibration_board").model_dump(mode="json")
    data["board"]["squares_x"] = 20
    with pytest.raises(SceneError, match="board does not fit on the plane"):
        scene_from_dict(data, "big.yaml")
    data["board"]["squares_x"] = 8
    data["board"]["marker_m"] = 0.03
    with pytest.raises(SceneError, match="marker_m"):
        scene_from_dict(data, "marker.yaml")


def test_the_peg_is_seen_as_a_pin_and_felt_as_its_rounded_tip(board_render) -> None:
    from robot.sim.contact import ContactModel, PadGeometry
    from robot.sim.renderer import CLASS_OCCLUDER

    scene, world, frame = board_render
    peg = world.peg
    assert peg is not None
    n = world.plane_normal
    tip_height = (peg.tip - world.plane_point) @ n
    assert tip_height == pytest.approx(scene.peg.height)
    # the camera sees it: its pixels are an occluder standing 12 mm over the support
    cam = np.linalg.inv(frame.world_T_camera)
    p = frame.K @ (cam[:3, :3] @ peg.tip + cam[:3, 3])
    u, v = int(round(p[0] / p[2])), int(round(p[1] / p[2]))
    assert frame.classes[v, u] == CLASS_OCCLUDER
    # the pad feels the tip's sphere: pressed 1 mm face-down over it, the contact is under
    # the pad's centre and grows smoothly as the pad moves across (no plane felt)
    contact = ContactModel(world, PadGeometry())
    T = np.eye(4)
    T[:3, 2] = n
    T[:3, 0] = np.cross([0.0, 1.0, 0.0], n) / np.linalg.norm(np.cross([0.0, 1.0, 0.0], n))
    T[:3, 1] = np.cross(n, T[:3, 0])
    T[:3, 3] = peg.tip - 0.001 * n
    M = contact.deformation(T)
    assert 0.05e-3 < M.max() < 1e-3
    assert np.allclose(M, M[::-1, ::-1])  # centred: symmetric
    shifted = T.copy()
    shifted[:3, 3] += 0.0005 * T[:3, 0]
    M2 = contact.deformation(shifted)
    assert M2[:3].sum() > M[:3].sum()  # the tip moved toward the first rows (pad -x)


def test_a_peg_off_the_plane_or_too_short_for_its_tip_is_refused() -> None:
    data = load_scene("calibration_board").model_dump(mode="json")
    data["peg"]["center"] = [0.199, 0.0]
    with pytest.raises(SceneError, match="peg at"):
        scene_from_dict(data, "off.yaml")
    data["peg"]["center"] = [0.1, 0.1]
    data["peg"]["height"] = 0.004
    with pytest.raises(SceneError, match="tip's diameter"):
        scene_from_dict(data, "short.yaml")
