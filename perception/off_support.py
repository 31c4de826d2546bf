"""Pieces of a cable mask that cannot be a cable lying on the support.

A cable lying on the support has its top one diameter above the plane, at most two
diameters where it passes over another cable, and cables side by side make a piece a
few cables wide, never a blob. A piece of the mask far higher than a cable's diameter
allows (a block's dark edge, segmented as a cable) or far wider than the cables (an
occluder's face taken for cable) is no cable, and tracing it gives a cable that is not
there.
"""

from __future__ import annotations

import cv2
import numpy as np

from perception.deprojection import deproject_pixels, valid_depth
from perception.pixels import bounding_box, components_with_stats, nonzero_rc
from perception.plane import Plane


def drop_off_support(
    masks: list[np.ndarray],
    depth_m: np.ndarray,
    K: np.ndarray,
    camera_pose: np.ndarray,
    plane: Plane,
    max_height_diameters: float = 2.5,
    max_width_ratio: float = 3.0,
    min_piece_px: int = 20,
) -> list[np.ndarray]:
    """Each mask without its connected pieces whose median height above ``plane``
    (from the depth, at the piece's valid pixels) exceeds ``max_height_diameters``
    times the cable diameter there: the smaller of the piece's own width (twice its
    largest inscribed radius) and the cables' typical width (the median of the
    pieces' widths weighted by their lengths, so a block's wide face does not set it),
    in metres at the piece's distance (the height from at most about 2000 of the
    piece's pixels); and, of the pieces more than
    ``max_width_ratio`` times as wide as the typical width, the part that wide (a cable
    leaving it stays). The height test needs ``min_piece_px`` valid
    depth pixels on the piece (else no evidence). Masks left empty are returned empty."""
    depth = np.asarray(depth_m)
    pose = np.asarray(camera_pose, dtype=np.float64)
    pieces = []  # (mask index, label image offset, piece, width px, height m, distance m)
    for i, m in enumerate(masks):
        m = np.asarray(m, dtype=bool)
        box = bounding_box(m)
        if box is None:
            continue
        r0, c0, r1, c1 = box  # the pieces of the mask's bounding box: those of the mask
        n, labels, stats = components_with_stats(m[r0 : r1 + 1, c0 : c1 + 1])
        for c in range(1, n):
            x, y, w, h, area = stats[c]
            piece = labels[y : y + h, x : x + w] == c
            y, x = y + r0, x + c0
            inside = cv2.distanceTransform(np.pad(piece, 1).astype(np.uint8), cv2.DIST_L2, 5)
            width_px = 2.0 * float(inside.max())
            vv, uu = nonzero_rc(piece)
            step = max(1, vv.size // 1000)  # the median of 1000 pixels is enough
            vv, uu = vv[::step] + y, uu[::step] + x
            ok = valid_depth(depth[vv, uu])
            height = dist = np.nan
            if ok.sum() >= min_piece_px:
                pix = np.column_stack([uu[ok], vv[ok]])
                pts = deproject_pixels(pix, depth, K, pose, plane).points
                height = float(np.median(plane.signed_distance(pts)))
                dist = float(np.median(np.linalg.norm(pts - pose[:3, 3], axis=1)))
            pieces.append((i, (y, x), piece, width_px, height, dist, area / max(width_px, 1.0)))
    if not pieces:
        return [np.asarray(m, dtype=bool) for m in masks]
    widths = np.array([p[3] for p in pieces])
    lengths = np.array([p[6] for p in pieces])
    order = np.argsort(widths)
    cum = np.cumsum(lengths[order])
    typical_px = float(widths[order][np.searchsorted(cum, 0.5 * cum[-1])])
    out = [np.asarray(m, dtype=bool).copy() for m in masks]
    for i, (y, x), piece, width_px, height, dist, _ in pieces:
        diameter_m = min(width_px, typical_px) * dist / K[0, 0] if np.isfinite(dist) else 0.0
        if np.isfinite(height) and height > max_height_diameters * diameter_m:
            out[i][y : y + piece.shape[0], x : x + piece.shape[1]] &= ~piece
        elif width_px > max_width_ratio * typical_px:
            out[i][y : y + piece.shape[0], x : x + piece.shape[1]] &= ~_blob(
                piece, max_width_ratio * typical_px, typical_px
            )
    return out


def _blob(piece: np.ndarray, blob_px: float, cable_px: float) -> np.ndarray:
    """The part of a piece wider than ``blob_px`` (what an opening by a disc that wide
    keeps), grown by a cable width: the cables that leave it stay with the mask."""
    d = max(3, int(round(blob_px)) | 1)
    body = cv2.morphologyEx(
        piece.astype(np.uint8), cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d, d))
    )
    g = max(3, int(round(cable_px)) | 1)
    grown = cv2.dilate(body, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (g, g)))
    return piece & (grown > 0)
