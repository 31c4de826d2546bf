"""Mask processing: binarisation, blurring and contour removal (OpenCV).

The seed paper blurs the cable mask and removes small contours before
clustering; these are the two operations, plus the checks every stage needs
on a mask handed in by a user.
"""

from __future__ import annotations

import functools
import warnings

import cv2
import numpy as np

from perception.pixels import as_uint8, bounding_rect


class NonBinaryMaskWarning(UserWarning):
    """A mask with more than two values was thresholded."""


def check_same_shape(name_a: str, a: np.ndarray, name_b: str, b: np.ndarray) -> None:
    """Raise ``ValueError`` naming both shapes when two images differ in size."""
    if a.shape[:2] != b.shape[:2]:
        raise ValueError(
            f"shape mismatch: {name_a} has shape {tuple(a.shape)} but {name_b} has "
            f"shape {tuple(b.shape)}"
        )


def binarize(mask: np.ndarray, name: str = "mask") -> np.ndarray:
    """Return ``mask`` as a bool (H, W) array.

    Bool masks pass through. Masks with values other than {0, max} are
    thresholded at half their range with a :class:`NonBinaryMaskWarning`.
    Colour masks (H, W, C) are reduced to their first channel.
    """
    m = np.asarray(mask)
    if m.ndim == 3:
        m = m[..., 0]
    if m.ndim != 2:
        raise ValueError(f"{name} must be a 2-D image, got shape {tuple(np.shape(mask))}")
    if m.dtype == bool:
        return m
    values = np.unique(m)
    hi = float(values.max()) if values.size else 0.0
    if values.size > 2 or (values.size == 2 and float(values.min()) != 0.0):
        warnings.warn(
            f"{name} is not binary ({values.size} distinct values); thresholded at {hi / 2:g}",
            NonBinaryMaskWarning,
            stacklevel=2,
        )
        return m > hi / 2
    return m > 0


def remove_small_components(mask: np.ndarray, min_area_px: int) -> np.ndarray:
    """Drop 8-connected components smaller than ``min_area_px`` pixels."""
    m = as_uint8(mask)  # (read only)
    # the labels alone and a bincount: OpenCV's WithStats costs ~8 times more
    n, labels = cv2.connectedComponents(m, connectivity=8)
    on = mask if mask.dtype == bool else m > 0
    keep = np.bincount(labels[on], minlength=n) >= min_area_px  # the pixels of components
    keep[0] = False
    if keep[1:].all():
        return m > 0
    return np.take(keep, np.asarray(labels, dtype=np.int32))


def blur_mask(mask: np.ndarray, kernel_px: int = 5) -> np.ndarray:
    """Gaussian-blur a bool mask and threshold it at one half (smooths ragged edges)."""
    if kernel_px <= 1:
        return mask.astype(bool)
    k = kernel_px | 1
    taps = _integer_taps(k)
    if taps is not None:  # the same sums, in integers: no float image
        weights, total = taps
        m = np.ascontiguousarray(mask, dtype=np.uint8)
        return cv2.sepFilter2D(m, cv2.CV_16S, weights, weights) > total // 2
    blurred = cv2.GaussianBlur(mask.astype(np.float32), (k, k), 0)
    return blurred > 0.5


@functools.cache
def _integer_taps(k: int) -> tuple[np.ndarray, int] | None:
    """OpenCV's Gaussian taps of size ``k`` (sigma from the size) as integers over a
    power of two, with their 2-D total, when they are such fractions (sizes 3, 5, 7: a
    0/1 image's blur is then exact in float32 and in int16), else None."""
    taps = cv2.getGaussianKernel(k, 0).ravel()
    for bits in range(1, 8):
        scaled = taps * (1 << bits)
        if np.array_equal(scaled, np.round(scaled)):
            return scaled.astype(np.float32), (1 << bits) ** 2
    return None


def remove_small_contours(mask: np.ndarray, min_area_px: float) -> np.ndarray:
    """Remove outer contours enclosing less than ``min_area_px`` and fill small holes.

    Holes (inner contours) smaller than ``min_area_px`` are filled, so a cable
    mask with a few missing pixels stays one piece.
    """
    m = as_uint8(mask)  # (findContours leaves its input as it is)
    contours, hierarchy = cv2.findContours(m, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    out = (m > 0).view(np.uint8)  # 0/1, a new image to draw on
    if len(contours) == 0:  # (then OpenCV gives no hierarchy: None)
        return out.view(bool)
    for c, h in zip(contours, hierarchy[0], strict=True):
        area = cv2.contourArea(c)
        is_hole = h[3] >= 0
        if area < min_area_px:
            cv2.drawContours(out, [c], -1, 1 if is_hole else 0, thickness=cv2.FILLED)
    return out.view(bool)  # (only 0 and 1 drawn)


def process_cable_mask(
    mask: np.ndarray, blur_kernel_px: int = 5, min_area_px: int = 150
) -> np.ndarray:
    """The paper's MaskProcessing for the cable mask: blur, then contour removal
    (computed on the mask's bounding box)."""
    m = binarize(mask, "cable mask")
    x, y, w, h = bounding_rect(m)
    out = np.zeros_like(m)
    if w == 0 or h == 0:
        return out
    pad = blur_kernel_px + 2
    y0, x0 = max(0, y - pad), max(0, x - pad)
    y1, x1 = min(m.shape[0], y + h + pad), min(m.shape[1], x + w + pad)
    sub = blur_mask(m[y0:y1, x0:x1], blur_kernel_px)
    sub = remove_small_contours(sub, min_area_px)
    out[y0:y1, x0:x1] = remove_small_components(sub, min_area_px)
    return out
