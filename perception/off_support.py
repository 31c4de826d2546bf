"""Pieces of a cable mask that stand too high above the support to be a cable on it.

A cable lying on the support has its top one diameter above the plane, at most two
diameters where it passes over another cable. A thin piece of the mask far higher
than its own width allows (a block's dark edge, segmented as a cable) is no cable on
the support, and tracing it gives a cable that is not there.
"""

from __future__ import annotations

import cv2
import numpy as np

from perception.deprojection import deproject_pixels, valid_depth
from perception.plane import Plane


def drop_off_support(
    masks: list[np.ndarray],
    depth_m: np.ndarray,
    K: np.ndarray,
    camera_pose: np.ndarray,
    plane: Plane,
    max_height_diameters: float = 2.5,
    min_piece_px: int = 20,
) -> list[np.ndarray]:
    """Each mask without its connected pieces whose median height above ``plane``
    (from the depth, at the piece's valid pixels) exceeds ``max_height_diameters``
    times the piece's own width (twice its largest inscribed radius, in metres at the
    plane's distance). Pieces with fewer than ``min_piece_px`` valid depth pixels are
    kept (no evidence). Masks left empty are returned empty."""
    depth = np.asarray(depth_m)
    pose = np.asarray(camera_pose, dtype=np.float64)
    out = []
    for m in masks:
        m = np.asarray(m, dtype=bool)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(m.astype(np.uint8), connectivity=8)
        keep = m.copy()
        for c in range(1, n):
            x, y, w, h, _ = stats[c]
            piece = labels[y : y + h, x : x + w] == c
            vv, uu = np.nonzero(piece)
            vv, uu = vv + y, uu + x
            ok = valid_depth(depth[vv, uu])
            if ok.sum() < min_piece_px:
                continue
            pts = deproject_pixels(np.column_stack([uu[ok], vv[ok]]), depth, K, pose, plane).points
            height = float(np.median(plane.signed_distance(pts)))
            inside = cv2.distanceTransform(np.pad(piece, 1).astype(np.uint8), cv2.DIST_L2, 5)
            z = float(np.median(np.linalg.norm(pts - pose[:3, 3], axis=1)))
            width_m = 2.0 * float(inside.max()) * z / K[0, 0]
            if height > max_height_diameters * width_m:
                keep[labels == c] = False
        out.append(keep)
    return out
