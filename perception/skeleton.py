"""Skeletonization of a cable mask (scikit-image) and the cable width it implies."""

from __future__ import annotations

import numpy as np
from skimage.morphology import skeletonize as _sk_skeletonize

from perception.mask_distance import MaskDistance
from perception.pixels import bounding_box, nonzero_rc

__all__ = ["bounding_box", "radius_px", "skeleton_pixels", "skeletonize"]


def skeletonize(mask: np.ndarray) -> np.ndarray:
    """One-pixel-wide, 8-connected skeleton (bool, same shape) of a bool mask."""
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 2:
        raise ValueError(f"skeletonize: mask must be 2-D, got shape {m.shape}")
    box = bounding_box(m)
    if box is None:
        return np.zeros_like(m)
    r0, c0 = max(0, box[0] - 2), max(0, box[1] - 2)
    r1, c1 = box[2] + 3, box[3] + 3
    out = np.zeros_like(m)
    out[r0:r1, c0:c1] = _sk_skeletonize(m[r0:r1, c0:c1])  # on the bounding box: faster
    return out


def skeleton_pixels(skel: np.ndarray) -> np.ndarray:
    """The skeleton's pixels as (N, 2) ``(u, v)`` = (column, row), row-major order."""
    v, u = nonzero_rc(skel)
    return np.column_stack([u, v])


def radius_px(mask: np.ndarray, skel: np.ndarray, distance: MaskDistance | None = None) -> float:
    """Median half-width (px) of the mask along its skeleton (distance transform, as
    on the skeleton's bounding box plus a margin of 66 px of the mask around it);
    ``distance``: the mask's :class:`MaskDistance`, when the caller has one."""
    rows, cols = nonzero_rc(np.asarray(skel, dtype=bool))
    if rows.size == 0:
        return 0.0
    if distance is None:
        distance = MaskDistance(np.asarray(mask, dtype=bool))
    return float(np.median(distance.windowed(rows, cols, 66)))
