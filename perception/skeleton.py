"""Skeletonization of a cable mask (scikit-image) and the cable width it implies."""

from __future__ import annotations

import cv2
import numpy as np
from skimage.morphology import skeletonize as _sk_skeletonize


def skeletonize(mask: np.ndarray) -> np.ndarray:
    """One-pixel-wide, 8-connected skeleton (bool, same shape) of a bool mask."""
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 2:
        raise ValueError(f"skeletonize: mask must be 2-D, got shape {m.shape}")
    if not m.any():
        return np.zeros_like(m)
    return _sk_skeletonize(m)


def skeleton_pixels(skel: np.ndarray) -> np.ndarray:
    """The skeleton's pixels as (N, 2) ``(u, v)`` = (column, row), row-major order."""
    v, u = np.nonzero(skel)
    return np.column_stack([u, v])


def radius_px(mask: np.ndarray, skel: np.ndarray) -> float:
    """Median half-width (px) of the mask along its skeleton (distance transform)."""
    if not skel.any():
        return 0.0
    dist = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 5)
    return float(np.median(dist[skel]))
