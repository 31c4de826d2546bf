"""Pixel listings of bool images, and lengths of 2-D vectors, fast.

``np.nonzero`` on a 2-D array walks a multi-index and costs ~15 times more here
than ``np.flatnonzero`` on the same pixels; :func:`nonzero_rc` gives the very
same (rows, cols), in the same row-major order, from the flat indices.
``np.linalg.norm(x, axis=-1)`` of (..., 2) vectors reduces over a length-2 axis,
~6 times slower on a long chain than :func:`row_norms`, which gives the same floats.
"""

from __future__ import annotations

import cv2
import numpy as np


def nonzero_rc(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the non-zero pixels of a 2-D array, row-major: ``np.nonzero``'s
    result, computed from the flat indices."""
    a = np.asarray(image)
    if a.ndim != 2:
        raise ValueError(f"nonzero_rc: image must be 2-D, got shape {a.shape}")
    flat = np.flatnonzero(a)
    rows = flat // a.shape[1]
    return rows, flat - rows * a.shape[1]


def bounding_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """(row0, col0, row1, col1) inclusive of a bool mask's pixels, None when empty
    (OpenCV's bounding rectangle of a contiguous bool mask's bytes, else row and column
    reductions: cheaper than listing the pixels)."""
    if mask.dtype == bool and mask.ndim == 2 and mask.flags.c_contiguous and mask.size:
        x, y, w, h = cv2.boundingRect(mask.view(np.uint8))
        return None if w == 0 else (y, x, y + h - 1, x + w - 1)
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask[rows[0] : rows[-1] + 1].any(axis=0))
    return int(rows[0]), int(cols[0]), int(rows[-1]), int(cols[-1])


def row_norms(x: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(x, axis=-1)`` of float 2-D vectors (..., 2), the very same
    floats (both squares rounded, their sum rounded, then the root), computed
    elementwise instead of by a reduction over the length-2 axis."""
    a = np.asarray(x)
    if a.shape[-1] != 2 or a.dtype.kind != "f":
        return np.linalg.norm(a, axis=-1)
    s = a * a
    return np.sqrt(s[..., 0] + s[..., 1])


def as_uint8(mask: np.ndarray) -> np.ndarray:
    """A mask as a contiguous uint8 image for OpenCV (to read, not to draw on): a
    contiguous bool mask's own bytes (0/1, no copy), any other mask converted."""
    if mask.dtype == bool:
        return np.ascontiguousarray(mask).view(np.uint8)
    return np.ascontiguousarray(mask, dtype=np.uint8)
