"""Pixel listings of bool images, and lengths of 2-D vectors, fast.

``np.nonzero`` on a 2-D array walks a multi-index and costs ~15 times more here
than ``np.flatnonzero`` on the same pixels; :func:`nonzero_rc` gives the very
same (rows, cols), in the same row-major order, from the flat indices.
``np.linalg.norm(x, axis=-1)`` of (..., 2) vectors reduces over a length-2 axis,
~6 times slower on a long chain than :func:`row_norms`, which gives the same floats.
"""

from __future__ import annotations

import functools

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
    (OpenCV's bounding rectangle of a small contiguous bool mask's bytes, else row and
    column reductions: cheaper than listing the pixels, and than OpenCV's scan on a
    whole frame)."""
    small = mask.size < _REDUCE_FROM_PX
    if small and mask.dtype == bool and mask.ndim == 2 and mask.flags.c_contiguous and mask.size:
        x, y, w, h = cv2.boundingRect(mask.view(np.uint8))
        return None if w == 0 else (y, x, y + h - 1, x + w - 1)
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask[rows[0] : rows[-1] + 1].any(axis=0))
    return int(rows[0]), int(cols[0]), int(rows[-1]), int(cols[-1])


# from about this many pixels the reductions beat OpenCV's scan (0.06 vs 0.1 ms on a
# 1280 x 720 frame; OpenCV's wins on crops)
_REDUCE_FROM_PX = 1 << 18


def bounding_rect(mask: np.ndarray) -> tuple[int, int, int, int]:
    """``cv2.boundingRect`` of a 2-D mask's set pixels, (x, y, width, height), (0, 0, 0, 0)
    when empty: from :func:`bounding_box`."""
    box = bounding_box(mask)
    if box is None:
        return 0, 0, 0, 0
    r0, c0, r1, c1 = box
    return c0, r0, c1 - c0 + 1, r1 - r0 + 1


def union_of(masks: list[np.ndarray]) -> np.ndarray:
    """``np.logical_or.reduce(masks)`` of one or more same-shape masks (a new bool image),
    the same pixels, or-ed into a copy of the first one by one instead of stacked into
    one (k, H, W) array first (a frame's copy per mask)."""
    out = np.array(masks[0], dtype=bool)
    for m in masks[1:]:
        np.logical_or(out, m, out=out)
    return out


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


def centred_rectangles(kernel: np.ndarray) -> list[tuple[int, int]] | None:
    """A structuring element as the union of centred rectangles (width, height), widest
    first, or None when it is not one: each row a run centred on the anchor column, the
    rows symmetric about the centre row and no wider away from it (an ellipse's or a
    disc's, ``cv2.getStructuringElement(cv2.MORPH_ELLIPSE, ...)``)."""
    k = np.asarray(kernel) != 0
    if k.ndim != 2 or k.shape[0] % 2 == 0 or k.shape[1] % 2 == 0:
        return None
    ry, rx = k.shape[0] // 2, k.shape[1] // 2
    count = k.sum(axis=1)
    half = np.where(count > 0, rx - np.argmax(k, axis=1), -1)  # each row's reach left
    right = np.where(count > 0, k.shape[1] - 1 - np.argmax(k[:, ::-1], axis=1), rx - 1)
    lower = half[ry:]
    if (
        np.any(count != np.where(count > 0, 2 * half + 1, 0))
        or np.any(right != rx + half)
        or not np.array_equal(half, half[::-1])
        or lower[0] < 0
        or np.any(np.diff(lower) > 0)
    ):
        return None
    return [
        (2 * int(h) + 1, 2 * int(np.flatnonzero(lower >= h)[-1]) + 1)
        for h in np.unique(lower[lower >= 0])[::-1]
    ]


def dilate_mask(mask: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """``cv2.dilate(mask, kernel)`` of a uint8 mask, the very same image: a kernel made of
    centred rectangles (:func:`centred_rectangles`: an ellipse's) dilates as the union of
    the dilations by each rectangle, nested (rows of increasing width, then columns of
    increasing height: ``V1(H1 | V2(H2 | ...))``, 1-D passes of the kernel's extent
    only, not of its every pixel: cheaper from about 15 px across); smaller or other
    kernels by ``cv2.dilate`` itself."""
    k8 = np.ascontiguousarray(kernel, dtype=np.uint8)
    rects = _rectangles_of(k8.shape, k8.tobytes()) if min(k8.shape) >= 15 else None
    if rects is None or len(rects) < 2:
        return cv2.dilate(mask, kernel)
    widths = [w for w, _ in rects]
    heights = [h for _, h in rects]
    rows = [cv2.dilate(mask, np.ones((1, widths[-1]), np.uint8))]  # the narrowest first
    for k in range(len(rects) - 2, -1, -1):
        step = widths[k] - widths[k + 1] + 1
        rows.append(cv2.dilate(rows[-1], np.ones((1, step), np.uint8)))
    rows.reverse()  # rows[k]: the rows dilated by widths[k]
    acc = rows[-1]
    for k in range(len(rects) - 2, -1, -1):
        acc = cv2.max(
            cv2.dilate(acc, np.ones((heights[k + 1] - heights[k] + 1, 1), np.uint8)), rows[k]
        )
    return cv2.dilate(acc, np.ones((heights[0], 1), np.uint8))


@functools.lru_cache(maxsize=64)
def _rectangles_of(shape: tuple[int, ...], kernel: bytes) -> list[tuple[int, int]] | None:
    """:func:`centred_rectangles` of a uint8 kernel given by its shape and bytes (the
    few kernels a run uses, worked out once)."""
    return centred_rectangles(np.frombuffer(kernel, np.uint8).reshape(shape))


def components_with_stats(mask: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """``cv2.connectedComponentsWithStats(mask, connectivity=8)[:3]`` (count, int32
    labels, stats), the very same. OpenCV's stats pass costs about 10 ns a pixel, ten
    times its labelling: OpenCV labels the pieces, then the stats of a few pieces (at
    most 8) come from each piece's own bounding rectangle and count, those of a sparse
    mask (at most 1/16 of its pixels set: a cluster's slivers) from the set pixels
    alone; any other mask gets OpenCV's own."""
    m = as_uint8(mask)
    set_px = cv2.countNonZero(m) if m.ndim == 2 and m.size else m.size
    if set_px == m.size:  # no background (or no image): OpenCV's own
        n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
        return n, labels, stats
    n, labels = cv2.connectedComponents(m, connectivity=8)
    stats = np.empty((n, 5), np.int32)
    stats[0, :4] = _background_box(m)
    stats[0, cv2.CC_STAT_AREA] = m.size - set_px
    if n <= 9:
        for c in range(1, n):
            piece = (labels == c).view(np.uint8)
            stats[c] = (*cv2.boundingRect(piece), cv2.countNonZero(piece))
        return n, labels, stats
    if 16 * set_px > m.size:
        n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
        return n, labels, stats
    fg = np.flatnonzero(m)
    lab = labels.ravel()[fg]
    order = np.argsort(lab, kind="stable")  # by label, each in raster order
    lab, fg = lab[order], fg[order]
    starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
    ends = np.r_[starts[1:], fg.size]
    rows, cols = np.divmod(fg, m.shape[1])
    left = np.minimum.reduceat(cols, starts)
    stats[1:, cv2.CC_STAT_LEFT] = left
    stats[1:, cv2.CC_STAT_TOP] = rows[starts]
    stats[1:, cv2.CC_STAT_WIDTH] = np.maximum.reduceat(cols, starts) - left + 1
    stats[1:, cv2.CC_STAT_HEIGHT] = rows[ends - 1] - rows[starts] + 1
    stats[1:, cv2.CC_STAT_AREA] = ends - starts
    return n, labels, stats


def _background_box(m: np.ndarray) -> tuple[int, int, int, int]:
    """(x, y, width, height) of a uint8 mask's unset pixels (at least one): the whole
    image when two opposite corners are unset, else OpenCV's rectangle of them."""
    if m[0, 0] == 0 and m[-1, -1] == 0:
        return 0, 0, m.shape[1], m.shape[0]
    x, y, w, h = cv2.boundingRect((m == 0).view(np.uint8))
    return x, y, w, h
