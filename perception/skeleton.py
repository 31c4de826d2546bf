"""Skeletonization of a cable mask (scikit-image) and the cable width it implies."""

from __future__ import annotations

import cv2
import numpy as np
from skimage.morphology import skeletonize as _sk_skeletonize

from perception.pixels import nonzero_rc


def bounding_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """(row0, col0, row1, col1) inclusive of a bool mask's pixels, None when empty
    (row and column reductions: cheaper than listing the pixels)."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask[rows[0] : rows[-1] + 1].any(axis=0))
    return int(rows[0]), int(cols[0]), int(rows[-1]), int(cols[-1])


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


def radius_px(mask: np.ndarray, skel: np.ndarray) -> float:
    """Median half-width (px) of the mask along its skeleton (distance transform)."""
    box = bounding_box(np.asarray(skel, dtype=bool))
    if box is None:
        return 0.0
    r0, c0 = max(0, box[0] - 2), max(0, box[1] - 2)
    r1, c1 = box[2] + 3, box[3] + 3
    # on the skeleton's bounding box (+ a margin of the mask around it)
    m = np.asarray(mask, dtype=bool)
    pad = 64
    R0, C0 = max(0, r0 - pad), max(0, c0 - pad)
    sub = cv2.copyMakeBorder(  # background around the window
        m[R0 : r1 + pad, C0 : c1 + pad].astype(np.uint8), 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0
    )
    dist = cv2.distanceTransform(sub, cv2.DIST_L2, 5)[1:-1, 1:-1]
    return float(np.median(dist[skel[R0 : r1 + pad, C0 : c1 + pad]]))
