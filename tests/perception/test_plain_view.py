"""A gap between two cable ends in plain view of the bare support is no hidden cable."""

from __future__ import annotations

import numpy as np
from synth_scenes import camera_pose_looking_down, make_scene

from perception.pipeline import VisualParams, run_visual_pipeline
from perception.plain_view import gap_in_plain_view
from perception.plane import Plane

H, W, F, Z = 240, 320, 600.0, 0.5  # image, focal length (px), camera height (m)
K = np.array([[F, 0.0, W / 2], [0.0, F, H / 2], [0.0, 0.0, 1.0]])
POSE = camera_pose_looking_down(Z)  # straight down at the plane z = 0
PLANE = Plane(np.zeros(3), np.array([0.0, 0.0, 1.0]))
R_M = 0.003  # cable radius
R_PX = R_M * F / Z
ENDS = np.array([[130.0, 120.0], [170.0, 120.0]])  # two ends 40 px (3.3 cm) apart


def _scene() -> tuple[np.ndarray, np.ndarray]:
    """Two cables on the plane ending at ``ENDS``, the table bare between them."""
    mask = np.zeros((H, W), bool)
    mask[116:125, 60:131] = True
    mask[116:125, 170:260] = True
    depth = np.full((H, W), Z, np.float32)
    depth[mask] = Z - 2 * R_M  # the cables' tops
    return mask, depth


def _plain(mask: np.ndarray, depth: np.ndarray) -> bool:
    return gap_in_plain_view(ENDS, mask, depth, K, POSE, PLANE, R_M, R_PX)


def test_bare_support_between_the_ends_is_plain_view():
    assert _plain(*_scene())


def test_a_block_over_the_gap_may_hide_the_cable():
    mask, depth = _scene()
    depth[100:140, 135:165] = Z - 0.02  # a 2 cm block between the ends
    assert not _plain(mask, depth)


def test_a_sheet_resting_on_the_cable_may_hide_it():
    mask, depth = _scene()
    depth[100:140, 128:172] = Z - 2 * R_M - 0.001  # a 1 mm sheet on the cable's top
    assert not _plain(mask, depth)


def test_another_cable_across_the_gap_may_hide_it():
    mask, depth = _scene()
    mask[60:180, 140:160] = True  # a cable passing over the gap
    depth[60:180, 140:160] = Z - 0.006
    assert not _plain(mask, depth)


def test_a_gap_without_depth_or_too_short_is_not_plain_view():
    mask, depth = _scene()
    depth[:, 131:170] = np.nan
    assert not _plain(mask, depth)
    short = np.array([[130.0, 120.0], [131.0, 120.0]])
    assert not gap_in_plain_view(short, *_scene(), K, POSE, PLANE, R_M, R_PX)


def test_two_identical_cables_ending_in_a_v_stay_two_cables():
    """Two black cables whose ends meet in a V, 30 px (1.5 cm) apart over the bare
    table: one colour cluster, whose ordering links the ends, comes out of the pipeline
    as two cables, each with its own true ends."""
    t = np.linspace(0.0, 1.0, 300)[:, None]
    a = np.array([300.0, 260.0]) + t * np.array([330.0, 150.0])  # ends at (630, 410)
    b = np.array([660.0, 412.0]) + t * np.array([300.0, -170.0])  # starts 30 px right of it
    s = make_scene([a, b], [(22, 22, 24)] * 2)
    res = run_visual_pipeline(s.rgb, s.depth_m, s.K, s.camera_pose, VisualParams())
    assert len(res.cables) == 2
    for cable in res.cables:
        # each found end within 12 px (6 mm) of a true end of one and the same cable
        d = [np.linalg.norm(cable.endpoints_px[:, None] - c[[0, -1]][None], axis=2) for c in (a, b)]
        assert min(max(x.min(axis=1)) for x in d) <= 12.0
