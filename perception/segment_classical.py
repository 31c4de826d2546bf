"""Classical segmentation (no weights): the support plane by RANSAC on the depth
cloud, cables as what stands above it by more than the noise and/or contrasts
in colour with it, refined and cleaned.

* **Height cue** — signed height of every valid depth pixel above the RANSAC
  plane (open3d), after a 5 × 5 median filter of the depth; a pixel is a cable
  candidate between ``max(min_height_m, 3 σ)`` and ``max_height_m``.
* **Colour cue** — CIE Lab distance to the plane's median colour beyond
  ``max(min_delta_e, median + 5 MAD)`` of the support's own spread. Finds
  black cables whose depth drops out.
* **Refinement** — hysteresis: pixels where both cues agree seed, connected
  pixels where either cue holds grow them (``refine="grabcut"`` runs OpenCV
  GrabCut from those seeds instead, slower). Regions wider than any cable
  (occluding boxes, sheets) are removed by a morphological opening, small
  holes are filled and small components removed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from perception.deprojection import (
    InvalidDepthError,
    check_intrinsics,
    depth_to_camera_points,
    valid_depth,
)
from perception.masks import remove_small_components, remove_small_contours
from perception.plane import Plane, fit_plane
from perception.segmentation import DEFAULT_PROMPT, SegmentationResult, check_rgbd


@dataclass
class ClassicalSegmenter:
    """Plane + height + colour segmentation. Lengths in metres, areas in pixels."""

    ransac_threshold_m: float = 0.003
    ransac_iterations: int = 200
    cloud_step_px: int = 8
    min_height_m: float = 0.0015
    max_height_m: float = 0.025
    min_delta_e: float = 14.0
    max_cable_radius_m: float = 0.008
    min_area_px: int = 200
    refine: str = "hysteresis"  # or "grabcut"
    seed: int = 0

    def segment(self, rgb: np.ndarray, depth_m: np.ndarray | None, K: np.ndarray,
                prompt: str = DEFAULT_PROMPT) -> SegmentationResult:
        """Support and cable masks of one RGB-D image (the prompt is not used)."""
        if depth_m is None:
            raise InvalidDepthError("classical segmentation needs a depth image (got none)")
        rgb = np.asarray(rgb)
        depth = np.asarray(depth_m, dtype=np.float32)
        check_rgbd(rgb, depth)
        K = check_intrinsics(K)
        valid = valid_depth(depth)
        if not valid.any():
            raise InvalidDepthError("depth image is entirely invalid (no finite value > 0)")
        depth_f = cv2.medianBlur(np.where(valid, depth, 0).astype(np.float32), 5)
        valid_f = valid & (depth_f > 0)

        pts, _ = depth_to_camera_points(depth_f, K, valid_f, self.cloud_step_px)
        plane = fit_plane(pts, self.ransac_threshold_m, num_iterations=self.ransac_iterations,
                          seed=self.seed)
        height = self._height_map(depth_f, valid_f, K, plane)
        inl = np.abs(height) < self.ransac_threshold_m
        sub = np.zeros_like(valid_f)
        sub[::4, ::4] = True  # statistics on a 1/16 subsample
        h_in = height[inl & valid_f & sub]
        sigma = 1.4826 * float(np.median(np.abs(h_in))) if h_in.size else 0.0
        h_thr = max(self.min_height_m, 3.0 * sigma)

        lab = cv2.cvtColor(rgb.astype(np.uint8), cv2.COLOR_RGB2LAB).astype(np.float32)
        plane_px = inl & valid_f & (np.abs(height) < h_thr)
        stat_px = plane_px & sub if (plane_px & sub).any() else sub
        ref = np.median(lab[stat_px], axis=0)
        delta_e = np.sqrt(np.sum((lab - ref) ** 2, axis=2))
        de_plane = delta_e[stat_px]
        med = float(np.median(de_plane))
        mad = 1.4826 * float(np.median(np.abs(de_plane - med)))
        c_thr = max(self.min_delta_e, med + 5.0 * mad)

        height_cue = valid_f & (height > h_thr) & (height < self.max_height_m)
        silhouette = self._silhouette(plane_px)
        on_plane = (~valid_f & silhouette) | ((height > -h_thr) & (height < self.max_height_m))
        colour_cue = (delta_e > c_thr) & on_plane
        strong = height_cue & colour_cue
        weak = height_cue | colour_cue
        if self.refine == "grabcut":
            cable = self._grabcut(rgb, strong, weak)
        elif self.refine == "hysteresis":
            cable = self._hysteresis(strong, weak)
        else:
            raise ValueError(f"refine must be 'hysteresis' or 'grabcut', got {self.refine!r}")

        z_med = float(np.median(depth_f[valid_f & sub]))
        width_px = 2.0 * self.max_cable_radius_m * K[0, 0] / z_med
        tall = valid_f & (height >= self.max_height_m)
        cable = self._remove_obstacles(cable, width_px, lab, tall, ~valid_f, self.min_area_px)
        cable = remove_small_contours(cable, self.min_area_px)
        cable = remove_small_components(cable, self.min_area_px)

        support = (valid_f & (np.abs(height) < max(h_thr, self.ransac_threshold_m))) | (
            ~valid_f & silhouette & (delta_e <= c_thr))
        support &= ~cable
        support = cv2.morphologyEx(support.astype(np.uint8), cv2.MORPH_CLOSE,
                                   np.ones((5, 5), np.uint8)) > 0
        support &= ~cable
        support = remove_small_components(support, 50 * self.min_area_px)
        return SegmentationResult(
            support_mask=support, cable_mask=cable, instance_masks=[], labels=[],
            extra={"plane_camera": plane, "height_m": height, "height_threshold_m": h_thr,
                   "delta_e_threshold": c_thr, "depth_sigma_m": sigma})

    @staticmethod
    def _height_map(depth: np.ndarray, valid: np.ndarray, K: np.ndarray,
                    plane: Plane) -> np.ndarray:
        h, w = depth.shape
        u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        x = (u - K[0, 2]) / K[0, 0]
        y = (v - K[1, 2]) / K[1, 1]
        n = plane.normal.astype(np.float32)
        d0 = float(plane.point @ plane.normal)
        height = depth * (x * n[0] + y * n[1] + n[2]) - d0
        return np.where(valid, height, np.nan).astype(np.float32)

    @staticmethod
    def _silhouette(plane_px: np.ndarray) -> np.ndarray:
        """Filled convex hull of the largest component of plane pixels (the support's
        extent, with whatever lies on it)."""
        m = plane_px.astype(np.uint8)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
        out = np.zeros(m.shape, np.uint8)
        if n <= 1:
            return out.astype(bool)
        big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        contours, _ = cv2.findContours((labels == big).astype(np.uint8), cv2.RETR_EXTERNAL,
                                       cv2.CHAIN_APPROX_SIMPLE)
        cv2.fillConvexPoly(out, cv2.convexHull(np.vstack(contours)), 1)
        return out.astype(bool)

    @staticmethod
    def _hysteresis(strong: np.ndarray, weak: np.ndarray) -> np.ndarray:
        n, labels = cv2.connectedComponents(weak.astype(np.uint8), connectivity=8)
        seeded = np.zeros(n, dtype=bool)
        seeded[np.unique(labels[strong])] = True
        seeded[0] = False
        return seeded[labels]

    def _grabcut(self, rgb: np.ndarray, strong: np.ndarray, weak: np.ndarray) -> np.ndarray:
        if not strong.any():
            return np.zeros_like(strong)
        gc = np.full(strong.shape, cv2.GC_BGD, np.uint8)
        grown = cv2.dilate(weak.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
        gc[grown] = cv2.GC_PR_BGD
        gc[weak] = cv2.GC_PR_FGD
        gc[strong] = cv2.GC_FGD
        bgd, fgd = np.zeros((1, 65)), np.zeros((1, 65))
        bgr = cv2.cvtColor(rgb.astype(np.uint8), cv2.COLOR_RGB2BGR)
        cv2.setRNGSeed(self.seed)
        cv2.grabCut(bgr, gc, None, bgd, fgd, 3, cv2.GC_INIT_WITH_MASK)
        return (gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)

    @staticmethod
    def _remove_obstacles(mask: np.ndarray, cable_width_px: float, lab: np.ndarray,
                          tall: np.ndarray, no_depth: np.ndarray, min_area_px: int,
                          sliver_delta_e: float = 25.0) -> np.ndarray:
        """Remove what is not a cable: regions holding a disc wider than 2.2 cable
        widths (sheets, box tops), and the slivers (side faces, depth-dropout
        edges) within one cable width of such a region or of a tall object that
        have no depth or a colour close to that obstacle's own (lightness
        weighted 0.35)."""
        d = int(np.ceil(2.2 * cable_width_px)) | 1
        if d < 3 or not mask.any():
            return mask
        m = mask.astype(np.uint8)
        small = cv2.resize(m, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_NEAREST)
        ds = max(3, (d // 4) | 1)
        disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (ds, ds))
        wide = cv2.morphologyEx(small, cv2.MORPH_OPEN, disk)
        wide_full = cv2.resize(wide.astype(np.float32), (mask.shape[1], mask.shape[0]),
                               interpolation=cv2.INTER_LINEAR) > 0.25
        core = (wide_full & mask) | remove_small_components(tall, min_area_px)
        if not core.any():
            return mask
        grown5 = cv2.dilate(wide_full.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        out = mask & ~grown5
        w = int(np.ceil(cable_width_px)) | 1
        n, labels = cv2.connectedComponents(core.astype(np.uint8), connectivity=8)
        grown = cv2.dilate(labels.astype(np.float32), np.ones((w + 6, w + 6), np.uint8))
        band = out & (grown > 0)
        if not band.any():
            return out
        wl = np.array([0.35, 1.0, 1.0], dtype=np.float32)
        for k in range(1, n):
            near = band & (grown == k)
            if not near.any():
                continue
            colour = lab[labels == k].mean(axis=0)
            de = np.sqrt(np.sum(((lab[near] - colour) * wl) ** 2, axis=1))
            rr, cc = np.nonzero(near)
            sel = (de < sliver_delta_e) | no_depth[rr, cc]
            out[rr[sel], cc[sel]] = False
        return remove_small_components(out, min_area_px)
