"""A thin piece of the cable mask far above the support (a block's edge) is no cable."""

from __future__ import annotations

import numpy as np

from perception.off_support import drop_off_support
from perception.plane import Plane

H, W, F, Z = 240, 320, 600.0, 0.5  # image, focal length (px), camera height (m)
K = np.array([[F, 0.0, W / 2], [0.0, F, H / 2], [0.0, 0.0, 1.0]])
POSE = np.eye(4)
POSE[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down at the plane z = 0
POSE[2, 3] = Z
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
