"""Classical segmentation (no weights): the support plane by RANSAC on the depth
cloud, cables as what stands above it by more than the noise and/or contrasts
in colour with it, refined and cleaned.

* **Height cue** — signed height of every valid depth pixel above the RANSAC
  plane (open3d), after a 5 × 5 median filter of the depth; a pixel is a cable
  candidate between ``max(min_height_m, 3 σ)`` and ``max_height_m``. When many
  cables cover the view, the plane is moved to the layer under them
  (``ClassicalSegmenter._support_plane``).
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
from perception.masks import remove_small_contours
from perception.pixels import as_uint8, components_with_stats, nonzero_rc
from perception.plane import Plane, fit_plane
from perception.segmentation import DEFAULT_PROMPT, SegmentationResult, check_rgbd


def _masked_median_u8(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``np.median(image[mask], axis=0)`` of an (H, W, C) uint8 image's pixels under a
    bool mask with a pixel set (float64, the mean of the two middle values for an even
    count), from each channel's masked 256-bin histogram (``cv2.calcHist``: no listing
    of the pixels, no sort)."""
    img = np.ascontiguousarray(image, dtype=np.uint8)
    m = as_uint8(mask)
    n = cv2.countNonZero(m)
    out = np.empty(img.shape[2])
    for c in range(img.shape[2]):
        cum = np.cumsum(cv2.calcHist([img], [c], m, [256], [0, 256]).ravel().astype(np.int64))
        lo = int(np.searchsorted(cum, (n - 1) // 2, side="right"))
        hi = int(np.searchsorted(cum, n // 2, side="right"))
        out[c] = (lo + hi) / 2
    return out


def _median_and_mad_of_roots(squares: np.ndarray) -> tuple[float, float]:
    """``m = float(np.median(np.sqrt(squares)))`` and
    ``float(np.median(np.abs(np.sqrt(squares) - m)))`` of float32 whole numbers (squared
    8-bit Lab distances), the same numbers from the count of each distinct value: the
    middle one or two of the few distinct roots and deviations, in float32 as numpy's
    median takes them, not two partitions of every value."""
    if squares.size == 0:
        return float("nan"), float("nan")
    counts = np.bincount(squares.astype(np.int64))
    values = np.flatnonzero(counts)
    counts = counts[values]
    roots = np.sqrt(values.astype(np.float32))  # ascending, as the values
    med = _middle(roots, counts)
    dev = np.abs(roots - med)
    order = np.argsort(dev, kind="stable")
    return float(med), float(_middle(dev[order], counts[order]))


def _middle(ascending: np.ndarray, counts: np.ndarray) -> np.floating:
    """The median of sorted values each repeated ``counts`` times: the mean of the middle
    one or two, in the values' dtype (``np.median``'s)."""
    n = int(counts.sum())
    cum = np.cumsum(counts)
    lo = ascending[np.searchsorted(cum, (n - 1) // 2, side="right")]
    hi = ascending[np.searchsorted(cum, n // 2, side="right")]
    return (lo + hi) / 2


def _filled(values: np.ndarray, valid: np.ndarray, fill: float) -> np.ndarray:
    """``np.where(valid, values, fill)`` of a float32 image (float32, contiguous): a copy
    with ``fill`` written where not valid, the same values for half the time."""
    out = np.array(values, dtype=np.float32)
    out[~valid] = fill
    return out


def _robust_sigma(heights: np.ndarray) -> float:
    """1.4826 x the median absolute height: the spread of a plane's inliers about it."""
    return 1.4826 * float(np.median(np.abs(heights))) if len(heights) else 0.0


@dataclass
class ClassicalSegmenter:
    """Plane + height + colour segmentation. Lengths in metres, areas in pixels."""

    ransac_threshold_m: float = 0.003
    ransac_iterations: int = 150
    # RANSAC stops once it is this sure that one of its samples was all inliers (open3d's
    # default). 0.9999 takes ~40 samples instead of ~85 with the support at ~60 % of the
    # cloud (support plane 9.5 -> 7.0 ms) but moves cs2_occluded's masks in a full run
    ransac_probability: float = 0.99999999
    cloud_step_px: int = 12
    min_height_m: float = 0.0015
    max_height_m: float = 0.025
    min_delta_e: float = 14.0
    max_cable_radius_m: float = 0.008
    min_area_px: int = 200
    min_support_fraction: float = 0.1  # of the depth points, for a support beneath the cables
    max_layer_tilt_deg: float = 5.0
    refine: str = "hysteresis"  # or "grabcut"
    seed: int = 0

    def segment(
        self,
        rgb: np.ndarray,
        depth_m: np.ndarray | None,
        K: np.ndarray,
        prompt: str = DEFAULT_PROMPT,
    ) -> SegmentationResult:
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
        depth_f = cv2.medianBlur(_filled(depth, valid, 0.0), 5)
        valid_f = valid & (depth_f > 0)

        pts, _ = depth_to_camera_points(depth_f, K, valid_f, self.cloud_step_px)
        plane = self._support_plane(pts)
        height = self._height_map(depth_f, K, plane)
        # statistics on a 1/16 subsample
        h_sub, v_sub = height[::4, ::4], valid_f[::4, ::4]
        inl_sub = v_sub & (np.abs(h_sub) < self.ransac_threshold_m)
        sigma = 1.4826 * float(np.median(np.abs(h_sub[inl_sub]))) if inl_sub.any() else 0.0
        h_thr = max(self.min_height_m, 3.0 * sigma)

        lab = cv2.cvtColor(np.asarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2LAB)
        abs_h = np.abs(height)  # the heights are finite (invalid depth reads 0)
        plane_px = valid_f & (abs_h < min(h_thr, self.ransac_threshold_m))
        stat_sub = plane_px[::4, ::4]
        lab_sub = lab[::4, ::4]
        ref = _masked_median_u8(lab_sub, stat_sub if stat_sub.any() else np.ones_like(stat_sub))
        de2 = self._delta_e_squared(lab, ref)
        med, mad = _median_and_mad_of_roots(
            de2[::4, ::4][stat_sub] if stat_sub.any() else de2[::4, ::4].ravel()
        )
        mad *= 1.4826
        c_thr = max(self.min_delta_e, med + 5.0 * mad)

        low = (height < self.max_height_m) & valid_f
        height_cue = low & (height > h_thr)
        silhouette = self._silhouette(plane_px)
        no_depth = ~valid_f
        unseen = no_depth & silhouette  # no depth, within the support's extent
        on_plane = unseen | (low & (height > -h_thr))
        colour_far = de2 > c_thr**2
        colour_cue = colour_far & on_plane
        strong = height_cue & colour_cue
        weak = height_cue | colour_cue
        if self.refine == "grabcut":
            cable = self._grabcut(rgb, strong, weak)
        elif self.refine == "hysteresis":
            cable = self._hysteresis(strong, weak)
        else:
            raise ValueError(f"refine must be 'hysteresis' or 'grabcut', got {self.refine!r}")

        z_med = float(np.median(depth_f[::4, ::4][v_sub]))
        width_px = 2.0 * self.max_cable_radius_m * K[0, 0] / z_med
        tall = valid_f ^ low  # valid, and not below max_height_m
        raised = cable
        cable = self._remove_obstacles(cable, width_px, lab, tall, no_depth, self.min_area_px)
        cable = remove_small_contours(cable, self.min_area_px)
        obstacle_px = int(np.count_nonzero(raised & ~cable))

        support = (valid_f & (abs_h < max(h_thr, self.ransac_threshold_m))) | (unseen & ~colour_far)
        not_cable = ~cable
        support &= not_cable
        support = (
            cv2.morphologyEx(support.view(np.uint8), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8)) > 0
        )
        support &= not_cable & silhouette
        # the heights are read no more: NaN where there is no depth, in place (no copy)
        np.copyto(height, np.float32(np.nan), where=no_depth)
        return SegmentationResult(
            support_mask=support,
            cable_mask=cable,
            instance_masks=[],
            labels=[],
            extra={
                "plane_camera": plane,
                "height_m": height,
                "height_threshold_m": h_thr,
                "delta_e_threshold": c_thr,
                "depth_sigma_m": sigma,
                "obstacle_px": obstacle_px,  # raised or coloured pixels taken for obstacles
                "obstacle_width_px": 2.2 * width_px,
            },
        )

    def _support_plane(self, pts: np.ndarray) -> Plane:
        """The support: RANSAC's dominant plane, moved to the layer under the cables.

        Cables lie on the support, and when they cover much of the view (many
        cables side by side) the dominant plane is not the support:

        * a plane straddling the support and the cable tops (cables thinner than
          twice ``ransac_threshold_m``) is found by a second RANSAC with a third
          of the threshold on its inliers: when the coarse inliers' heights spread
          more than twice as far (1.4826 MAD) as the tight ones', the coarse plane
          held two layers and the tight one is kept;
        * a plane on the cable tops (cables covering more than the support) has a
          tenth of the points (``min_support_fraction``) or more between
          ``ransac_threshold_m`` and ``max_height_m`` beneath it, holding a plane
          parallel to it (within ``max_layer_tilt_deg``): that one is the support.
        """
        thr = self.ransac_threshold_m
        min_points = max(3, int(self.min_support_fraction * len(pts)))

        def fit(sel: np.ndarray, threshold: float) -> Plane:
            p = fit_plane(
                pts[sel],
                threshold,
                num_iterations=self.ransac_iterations,
                seed=self.seed,
                probability=self.ransac_probability,
            )
            return Plane(p.point, p.normal, sel[p.inliers])

        plane = fit(np.arange(len(pts)), thr)
        for _ in range(3):  # a layer of cables on a layer of cables: at most this deep
            h = plane.signed_distance(pts)
            near = np.flatnonzero(np.abs(h) < thr)
            if len(near) >= min_points:
                tight = fit(near, thr / 3)
                spread = _robust_sigma(h[plane.inliers])
                if spread > 2.0 * _robust_sigma(tight.signed_distance(pts[tight.inliers])):
                    plane = tight  # the coarse inliers held two layers
                    h = plane.signed_distance(pts)
            below = np.flatnonzero((h < -thr) & (h > -self.max_height_m))
            if len(below) < min_points:
                break
            lower = fit(below, thr)
            tilt = np.degrees(np.arccos(min(1.0, abs(float(lower.normal @ plane.normal)))))
            if len(lower.inliers) < min_points or tilt > self.max_layer_tilt_deg:
                break
            plane = lower
        return plane

    @staticmethod
    def _delta_e_squared(lab: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Squared Lab distance (8-bit Lab units) of every pixel to ``ref``."""
        r = np.round(np.asarray(ref, dtype=np.float64))
        # |v - r| per channel (8-bit, exact), its square added into a float32 image one
        # channel at a time (integers below 2**24: exact in any order), no 3-channel
        # float image of the squares
        diff = cv2.absdiff(np.asarray(lab, dtype=np.uint8), np.append(r[:3], 0.0))  # a Scalar
        out = np.zeros(diff.shape[:2], np.float32)
        for channel in cv2.split(diff):  # the squares added one channel at a time
            cv2.accumulateSquare(channel, out)
        return out

    @staticmethod
    def _height_map(depth: np.ndarray, K: np.ndarray, plane: Plane) -> np.ndarray:
        """Signed height (m) above the plane of every pixel's depth point (0-depth
        pixels get minus the plane's distance: mask them with the valid mask)."""
        h, w = depth.shape
        n = plane.normal
        fu = ((np.arange(w, dtype=np.float32) - K[0, 2]) * (n[0] / K[0, 0])).astype(np.float32)
        fv = ((np.arange(h, dtype=np.float32) - K[1, 2]) * (n[1] / K[1, 1]) + n[2]).astype(
            np.float32
        )
        height = fv[:, None] + fu[None, :]  # the factor, then in place: no more images
        height *= depth
        height -= np.float32(plane.point @ n)
        return height

    @staticmethod
    def _silhouette(plane_px: np.ndarray) -> np.ndarray:
        """Filled convex hull of the largest component of plane pixels (the support's
        extent, with whatever lies on it)."""
        m = np.ascontiguousarray(plane_px[::4, ::4]).astype(np.uint8)
        n, labels, stats = components_with_stats(m)
        out = np.zeros(plane_px.shape, np.uint8)
        if n <= 1:
            return out.astype(bool)
        big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        contours, _ = cv2.findContours(
            (labels == big).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
        )
        hull = cv2.convexHull(np.vstack(contours) * 4 + 2)
        cv2.fillConvexPoly(out, hull, 1)
        return cv2.dilate(out, np.ones((5, 5), np.uint8)).astype(bool)

    @staticmethod
    def _hysteresis(strong: np.ndarray, weak: np.ndarray) -> np.ndarray:
        """The 8-connected pieces of ``weak`` that hold a ``strong`` pixel. Each is
        flood-filled from one of its strong pixels (``cv2.floodFill``: the cost of the
        piece, not of labelling the whole image; the weak mask holds hundreds of
        unseeded specks and one or two seeded pieces)."""
        img = np.ascontiguousarray(weak, dtype=np.uint8)
        h, w = img.shape
        fill = np.zeros((h + 2, w + 2), np.uint8)
        inside = fill[1:-1, 1:-1]
        rows, cols = nonzero_rc(np.logical_and(strong, weak))
        flags = 8 | cv2.FLOODFILL_MASK_ONLY | cv2.FLOODFILL_FIXED_RANGE | (1 << 8)
        left = np.arange(rows.size)
        while left.size:
            k = left[0]
            cv2.floodFill(img, fill, (int(cols[k]), int(rows[k])), 1, 0, 0, flags)
            left = left[inside[rows[left], cols[left]] == 0]
        return inside.astype(bool)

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
        # cv2 stub: rect may be None with GC_INIT_WITH_MASK, the stub wants Sequence[int]
        cv2.grabCut(bgr, gc, None, bgd, fgd, 3, cv2.GC_INIT_WITH_MASK)  # type: ignore[call-overload]
        return (gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)

    @staticmethod
    def _remove_obstacles(
        mask: np.ndarray,
        cable_width_px: float,
        lab: np.ndarray,
        tall: np.ndarray,
        no_depth: np.ndarray,
        min_area_px: int,
        sliver_delta_e: float = 25.0,
    ) -> np.ndarray:
        """Remove what is not a cable: regions holding a disc wider than 2.2 cable
        widths (sheets, box tops), and the slivers (side faces, depth-dropout
        edges) within one cable width of such a region or of a tall object that
        have no depth or a colour close to that obstacle's own (lightness
        weighted 0.35). Obstacles are found at quarter resolution, slivers are
        removed at full resolution in a window around each obstacle."""
        d = int(np.ceil(2.2 * cable_width_px)) | 1
        if d < 3 or not mask.any():
            return mask
        H, W = mask.shape
        size_small = (max(1, W // 4), max(1, H // 4))
        small = cv2.resize(as_uint8(mask), size_small, interpolation=cv2.INTER_NEAREST)
        ds = max(3, (d // 4) | 1)
        disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (ds, ds))
        wide = cv2.morphologyEx(small, cv2.MORPH_OPEN, disk)
        tall_small = cv2.resize(as_uint8(tall), size_small, interpolation=cv2.INTER_NEAREST)
        n, labels, stats = components_with_stats(np.bitwise_or(wide, tall_small))
        if n <= 1:
            return mask
        out = mask.copy()
        w = int(np.ceil(cable_width_px)) | 1
        margin = w + 12
        wl = np.array([0.35, 1.0, 1.0], dtype=np.float32)
        for k in range(1, n):
            x, y, bw, bh, area = stats[k]
            if area * 16 < min_area_px:
                continue
            x0, y0 = max(0, 4 * x - margin), max(0, 4 * y - margin)
            x1, y1 = min(W, 4 * (x + bw) + margin), min(H, 4 * (y + bh) + margin)
            comp = _upsampled_window(labels, k, (W, H), (x0, y0, x1, y1)) > 0.25
            box = np.s_[y : y + bh, x : x + bw]
            is_wide = bool(wide[box][labels[box] == k].any())
            roi = out[y0:y1, x0:x1]
            comp &= roi | tall[y0:y1, x0:x1]
            if not comp.any():
                continue
            grown5 = cv2.dilate(comp.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
            if is_wide:
                roi &= ~grown5
            band = (cv2.dilate(comp.astype(np.uint8), np.ones((w + 6, w + 6), np.uint8)) > 0) & roi
            if not band.any():
                continue
            lab_roi = lab[y0:y1, x0:x1].astype(np.float32)
            colour = lab_roi[comp].mean(axis=0)
            de = np.sqrt(np.sum(((lab_roi[band] - colour) * wl) ** 2, axis=1))
            rr, cc = nonzero_rc(band)
            sel = (de < sliver_delta_e) | no_depth[y0:y1, x0:x1][rr, cc]
            roi[rr[sel], cc[sel]] = False
        return out


def _upsampled_window(
    labels: np.ndarray, k: int, size: tuple[int, int], window: tuple[int, int, int, int]
) -> np.ndarray:
    """``cv2.resize((labels == k) as float32, size, INTER_LINEAR)[y0:y1, x0:x1]`` for the
    window (x0, y0, x1, y1). When ``size`` is exactly 4 times the labels' size only the
    labels around the window are resized: each output pixel reads the same two source
    pixels with the same weights (a margin of one source pixel keeps the border
    clamping out of the window), so the values are the same."""
    (W, H), (x0, y0, x1, y1) = size, window
    h4, w4 = labels.shape
    if (W, H) != (4 * w4, 4 * h4):
        sub = (labels == k).astype(np.float32)
        return cv2.resize(sub, (W, H), interpolation=cv2.INTER_LINEAR)[y0:y1, x0:x1]
    sx0, sy0 = max(0, x0 // 4 - 1), max(0, y0 // 4 - 1)
    sx1, sy1 = min(w4, x1 // 4 + 2), min(h4, y1 // 4 + 2)
    sub = (labels[sy0:sy1, sx0:sx1] == k).astype(np.float32)
    up = cv2.resize(sub, (4 * (sx1 - sx0), 4 * (sy1 - sy0)), interpolation=cv2.INTER_LINEAR)
    return up[y0 - 4 * sy0 : y1 - 4 * sy0, x0 - 4 * sx0 : x1 - 4 * sx0]
