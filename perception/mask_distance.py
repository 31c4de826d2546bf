"""A cable mask's distance to the background, computed once, read at any pixels.

The 2-D path asks for the cable's half-width at many pixel sets (the skeleton for
the radius, each chain's tips, the pixels behind each free end, whole chains); each
used to run OpenCV's distance transform on its own window (the pixels' bounding box
plus a margin, background around it). :class:`MaskDistance` runs it once, on the
mask's bounding box plus one pixel (background beyond: the same values as on the
whole image), and gives what each window would have given.

Why the values are the same: OpenCV's ``DIST_L2`` with the 5 x 5 mask is a chamfer
distance (integer weights 1, 1.4, 2.1969 in fixed point, every step at least 1 per
pixel advanced along rows or columns). A window with background around it sees the
true background inside it plus its own edge, and that edge is more than ``pad``
pixels from every pixel asked about. Where the true distance is at most ``pad``, the
window's value is the true one; elsewhere (a blob wider than the margin) the window
is computed as before, so the result is the window's in every case.
"""

from __future__ import annotations

import cv2
import numpy as np

from perception.pixels import bounding_box


def window_distance(mask: np.ndarray, v: np.ndarray, u: np.ndarray, pad: int) -> np.ndarray:
    """Distance to the background (px) at pixels (v, u) of a bool mask, computed on
    their bounding box plus ``pad`` (background around it)."""
    if v.size == 0:
        return np.zeros(0)
    h, w = mask.shape
    r0, c0 = max(0, int(v.min()) - pad), max(0, int(u.min()) - pad)
    r1, c1 = min(h, int(v.max()) + pad + 1), min(w, int(u.max()) + pad + 1)
    win = np.pad(mask[r0:r1, c0:c1], 1).astype(np.uint8)
    dist = cv2.distanceTransform(win, cv2.DIST_L2, 5)[1:-1, 1:-1]
    return dist[v - r0, u - c0]


class MaskDistance:
    """Distance (px, float32) from each pixel of a bool mask (H, W) to the nearest
    background pixel, outside the image counting as background; computed on first
    use. The mask must not change afterwards."""

    def __init__(self, mask: np.ndarray) -> None:
        m = np.asarray(mask)
        if m.ndim != 2 or m.dtype != bool:
            raise ValueError(f"MaskDistance: mask must be 2-D bool, got {m.dtype}{m.shape}")
        self.mask = m
        self._dist: np.ndarray | None = None
        self._origin = (0, 0)

    def _computed(self) -> np.ndarray:
        if self._dist is None:
            box = bounding_box(self.mask)
            if box is None:
                self._dist = np.zeros((0, 0), np.float32)
            else:
                h, w = self.mask.shape
                r0, c0 = max(0, box[0] - 1), max(0, box[1] - 1)
                r1, c1 = min(h, box[2] + 2), min(w, box[3] + 2)
                win = cv2.copyMakeBorder(
                    self.mask[r0:r1, c0:c1].astype(np.uint8),
                    1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0,
                )  # fmt: skip
                self._dist = cv2.distanceTransform(win, cv2.DIST_L2, 5)[1:-1, 1:-1]
                self._origin = (r0, c0)
        return self._dist

    def at(self, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The distance at pixels (v, u) (int arrays inside the image)."""
        dist = self._computed()
        r, c = np.asarray(v) - self._origin[0], np.asarray(u) - self._origin[1]
        if r.size == 0 or (
            r.min() >= 0 and c.min() >= 0 and r.max() < dist.shape[0] and c.max() < dist.shape[1]
        ):  # all inside the box (four reductions: cheaper than the mask below)
            return dist[r, c]
        inside = (r >= 0) & (c >= 0) & (r < dist.shape[0]) & (c < dist.shape[1])
        out = np.zeros(r.shape, np.float32)  # outside the mask's box: background
        out[inside] = dist[r[inside], c[inside]]
        return out

    def along(self, px: np.ndarray) -> np.ndarray:
        """The distance at the pixels nearest the points ``px`` ((N, 2) float ``(u, v)``,
        a chain's), rounded and clipped into the image."""
        h, w = self.mask.shape
        q = np.rint(np.asarray(px, dtype=np.float64).reshape(-1, 2)).astype(np.intp)
        return self.at(np.clip(q[:, 1], 0, h - 1), np.clip(q[:, 0], 0, w - 1))

    def windowed(self, v: np.ndarray, u: np.ndarray, pad: int) -> np.ndarray:
        """What :func:`window_distance` gives at pixels (v, u) with margin ``pad``:
        the distance itself where it is at most ``pad``, the window's own transform
        where any is not."""
        if v.size == 0:
            return np.zeros(0)
        d = self.at(v, u)
        if d.size and float(d.max()) > pad:
            return window_distance(self.mask, v, u, pad)
        return d
