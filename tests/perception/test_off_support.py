"""A thin piece of the cable mask far above the support (a block's edge) is no cable."""

from __future__ import annotations

import numpy as np
from synth_scenes import camera_pose_looking_down

from perception.off_support import drop_off_support
from perception.plane import Plane

H, W, F, Z = 240, 320, 600.0, 0.5  # image, focal length (px), camera height (m)
K = np.array([[F, 0.0, W / 2], [0.0, F, H / 2], [0.0, 0.0, 1.0]])
POSE = camera_pose_looking_down(Z)  # straight down at the plane z = 0
PLANE = Plane(np.zeros(3), np.array([0.0, 0.0, 1.0]))


def _scene(edge_height_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 6 mm cable lying on the plane and, apart, a 7-px (6 mm) strip at
    ``edge_height_m`` (a block's edge), in one mask."""
    depth = np.full((H, W), Z, np.float32)
    cable = np.zeros((H, W), bool)
    cable[60:68, 40:280] = True
    depth[cable] = Z - 0.006  # the cable's top, one diameter up
    edge = np.zeros((H, W), bool)
    edge[150:157, 40:280] = True
    depth[edge] = Z - edge_height_m
    return cable, edge, depth


def test_a_strip_high_above_the_plane_is_dropped_and_the_cable_kept():
    cable, edge, depth = _scene(0.025)
    (out,) = drop_off_support([cable | edge], depth, K, POSE, PLANE)
    assert np.array_equal(out, cable)


def test_a_cable_over_another_is_kept():
    """Two diameters up (a pass over another cable) is still a cable on the support."""
    cable, edge, depth = _scene(0.012)
    (out,) = drop_off_support([cable | edge], depth, K, POSE, PLANE)
    assert np.array_equal(out, cable | edge)


def test_a_piece_without_depth_is_kept():
    cable, edge, depth = _scene(0.025)
    depth[edge] = np.nan
    masks = drop_off_support([cable, edge], depth, K, POSE, PLANE)
    assert np.array_equal(masks[0], cable) and np.array_equal(masks[1], edge)


def test_a_block_top_wider_than_any_cable_is_dropped():
    """A block's top face 2 cm up, as wide as 6 cables: its own width would allow
    that height; the cables' typical width does not."""
    cable, _, depth = _scene(0.025)
    top = np.zeros_like(cable)
    top[120:200, 100:160] = True  # 60 x 80 px, about 5 x 6.6 cm
    depth[top] = Z - 0.02
    (out,) = drop_off_support([cable | top], depth, K, POSE, PLANE)
    assert np.array_equal(out, cable)


def test_a_sheet_face_on_the_cables_is_dropped_but_two_cables_side_by_side_kept():
    """A sheet resting on the cables, 8 mm up and 80 px wide, is no cable; two cables
    touching side by side (twice a cable's width) are."""
    cable, _, depth = _scene(0.025)
    sheet = np.zeros_like(cable)
    sheet[120:200, 100:180] = True
    depth[sheet] = Z - 0.008
    pair = np.zeros_like(cable)
    pair[210:226, 40:280] = True  # two 8-px cables side by side
    depth[pair] = Z - 0.006
    (out,) = drop_off_support([cable | sheet | pair], depth, K, POSE, PLANE)
    assert np.array_equal(out, cable | pair)


def test_a_cable_leaving_a_sheet_face_of_its_colour_stays():
    cable, _, depth = _scene(0.025)
    sheet = np.zeros_like(cable)
    sheet[120:200, 100:180] = True
    depth[sheet] = Z - 0.008
    tail = np.zeros_like(cable)
    tail[156:164, 180:300] = True  # a cable coming out from under the sheet
    depth[tail] = Z - 0.006
    (out,) = drop_off_support([cable | sheet | tail], depth, K, POSE, PLANE)
    assert not (out & sheet).any()
    assert out[tail].mean() >= 0.9 and np.array_equal(out & cable, cable)
