"""Whether a gap between two cable ends lies in plain view of the support.

A cable hides only under something: an occluder (a sheet or block above the plane)
or another cable. Where the camera sees the bare support all along the straight line
between two ends (no cable pixel, depth on the plane), nothing can hide a piece of
cable there, so the two ends are two cables' ends (identical cables meeting in a V),
not one cable across a gap.
"""

from __future__ import annotations

import numpy as np

from perception.deprojection import deproject_pixels, valid_depth
from perception.plane import Plane


def gap_in_plain_view(
    ends_px: np.ndarray,
    cable_mask: np.ndarray,
    depth_m: np.ndarray,
    K: np.ndarray,
    camera_pose: np.ndarray,
    plane: Plane,
    radius_m: float,
    radius_px: float,
    min_bare: float = 0.9,
) -> bool:
    """Whether the segment between two ends ``(u, v)`` (2, 2) shows the bare support.

    The segment is sampled every pixel, leaving out a cable radius at each end (the
    tips' own rounding); a sample is bare where it is not a cable pixel and its depth
    puts it less than ``radius_m`` above ``plane`` (a sheet resting on a cable lies a
    diameter up, a block higher). True when at least ``min_bare`` of the samples are
    bare; a gap too short to sample, or without valid depth on it, is not in plain view.
    """
    ends = np.asarray(ends_px, dtype=np.float64).reshape(2, 2)
    mask = np.asarray(cable_mask, dtype=bool)
    depth = np.asarray(depth_m)
    h, w = mask.shape
    length = float(np.linalg.norm(ends[1] - ends[0]))
    t = np.linspace(0.0, 1.0, max(2, int(np.ceil(length)) + 1))
    keep = (t * length > radius_px) & ((1.0 - t) * length > radius_px)
    if not keep.any():
        return False
    uv = ends[0] + t[keep, None] * (ends[1] - ends[0])
    u = np.clip(np.rint(uv[:, 0]).astype(int), 0, w - 1)
    v = np.clip(np.rint(uv[:, 1]).astype(int), 0, h - 1)
    seen = valid_depth(depth[v, u])
    if not seen.any():
        return False
    pts = deproject_pixels(np.column_stack([u, v])[seen], depth, K, camera_pose, plane).points
    bare = np.zeros(u.shape[0], dtype=bool)
    bare[seen] = plane.signed_distance(pts) < radius_m
    bare &= ~mask[v, u]
    return bool(bare.mean() >= min_bare)
