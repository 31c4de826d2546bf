"""Clusters of cable pixels by colour (HDBSCAN), one per cable colour.

The mask's contour (a band of ``contour_px`` pixels, where colours blend with
the background) is removed before clustering, as in the seed; HDBSCAN runs
on a deterministic subsample (at most ``max_samples`` pixels) in
CIE Lab, with the lightness down-weighted so the shading across a round
cable does not split it; every cable pixel is then assigned to the nearest
cluster centre, contour pixels take the cluster of the nearest interior pixel,
clusters whose centres are closer than ``merge_delta_e`` are
merged, and clusters smaller than ``min_cluster_px`` are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import hdbscan
import numpy as np

from perception.pixels import (
    as_uint8,
    bounding_box,
    bounding_rect,
    components_with_stats,
    dilate_mask,
    union_of,
)


@dataclass(frozen=True)
class Clusters:
    """Per-cluster bool masks and their Lab colour centres."""

    masks: list[np.ndarray]  # each (H, W) bool
    centres_lab: np.ndarray  # (C, 3) in OpenCV's 8-bit Lab scale

    def __len__(self) -> int:
        return len(self.masks)


def cluster_cables(
    rgb: np.ndarray,
    cable_mask: np.ndarray,
    max_samples: int = 1000,
    min_cluster_size: int | None = None,
    lightness_weight: float = 0.35,
    merge_delta_e: float = 18.0,
    min_cluster_px: int = 150,
    blur_px: int = 5,
    contour_px: int = 2,
    fragment_extent_px: float | None = 100.0,
    seed: int = 0,
    half_width_px: float | None = None,
) -> Clusters:
    """HDBSCAN clustering of the cable pixels of ``rgb`` by colour.

    Clusters embedded in another (highlights, shaded sides: :func:`merge_embedded`)
    are merged into it; with ``fragment_extent_px``, clusters made only of pieces
    smaller than that (connectors) are given to the cluster they touch
    (:func:`absorb_fragments`). Every cable pixel ends in a cluster: the clusters'
    union is the cable mask, and ``half_width_px`` its :func:`cable_half_width_px`
    when the caller has it.
    """
    mask = np.asarray(cable_mask, dtype=bool)
    if rgb.shape[:2] != mask.shape:
        raise ValueError(
            f"shape mismatch: rgb has shape {rgb.shape} but cable_mask has shape {mask.shape}"
        )
    bx, by, bw, bh = bounding_rect(mask)
    if bw == 0 or bh == 0:
        return Clusters([], np.zeros((0, 3)))
    pad = blur_px + contour_px + 2
    r0, c0 = max(0, by - pad), max(0, bx - pad)
    r1, c1 = by + bh + pad, bx + bw + pad
    full_shape = mask.shape
    mask = mask[r0:r1, c0:c1]  # work on the bounding box of the cable pixels
    rgb = rgb[r0:r1, c0:c1]
    n = int(np.count_nonzero(mask))
    interior = mask
    if contour_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * contour_px + 1,) * 2)
        interior = cv2.erode(mask.astype(np.uint8), k) > 0
        if np.count_nonzero(interior) < 0.2 * n:
            interior = mask
    n = int(np.count_nonzero(interior))
    img = cv2.GaussianBlur(rgb, (blur_px | 1,) * 2, 0) if blur_px > 1 else rgb
    # Lab of the interior pixels only (a per-pixel conversion: the same values as
    # converting the whole box, for a fraction of its pixels)
    px = np.ascontiguousarray(np.asarray(img, dtype=np.uint8)[interior]).reshape(-1, 1, 3)
    feats = cv2.cvtColor(px, cv2.COLOR_RGB2LAB).reshape(-1, 3).astype(np.float32)
    w = np.array([lightness_weight, 1.0, 1.0], dtype=np.float32)
    rng = np.random.default_rng(seed)
    sample = rng.choice(n, size=min(n, max_samples), replace=False)
    x = feats[sample] * w
    mcs = min_cluster_size or max(15, len(sample) // 20)
    labels = np.full(len(sample), -1)
    if len(sample) > mcs:
        labels = hdbscan.HDBSCAN(
            min_cluster_size=mcs, min_samples=5, core_dist_n_jobs=1
        ).fit_predict(x.astype(np.float64))
    ids = [k for k in np.unique(labels) if k >= 0]
    if not ids:
        centres = [x.mean(axis=0)]
    else:
        centres = [x[labels == k].mean(axis=0) for k in ids]
    # merge centres of one colour split by shading (greedy, see same_colour)
    merged: list[np.ndarray] = []
    for c in centres:
        for i, m in enumerate(merged):
            if np.linalg.norm(c - m) < merge_delta_e or same_colour(c / w, m / w):
                merged[i] = 0.5 * (m + c)
                break
        else:
            merged.append(c)
    cent = np.asarray(merged)
    d = _distances(feats * w, cent)
    sizes = np.bincount(np.argmin(d, axis=1), minlength=cent.shape[0])
    keep = sizes >= min_cluster_px
    if not keep.any():
        keep[np.argmax(sizes)] = True
    cent = cent[keep]
    assign = np.argmin(d[:, keep], axis=1)  # small clusters' pixels go to the nearest kept one
    label = np.zeros(mask.shape, np.int32)
    label[interior] = assign + 1
    if interior is not mask:
        label = _spread_labels(label, mask)
    masks = []
    for i in range(cent.shape[0]):
        m = np.zeros(full_shape, dtype=bool)
        m[r0:r1, c0:c1] = label == i + 1
        masks.append(m)
    clusters = merge_embedded(Clusters(masks, cent / w), half_width_px=half_width_px)
    if fragment_extent_px:
        clusters = absorb_fragments(clusters, fragment_extent_px)
    return clusters


def _distances(x: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(x[:, None, :] - centres[None, :, :], axis=2)`` of (N, 3) points
    and (C, 3) centres, the very same numbers (the squares summed in the same order),
    one centre at a time: no (N, C, 3) temporaries."""
    out = np.empty((x.shape[0], centres.shape[0]), np.result_type(x, centres))
    for j, c in enumerate(centres):
        diff = x - c
        diff *= diff
        out[:, j] = diff[:, 0] + diff[:, 1] + diff[:, 2]
    return np.sqrt(out, out=out)


def cable_half_width_px(mask: np.ndarray) -> float:
    """The cables' half-width (px) in a bool mask: the 90th percentile over its pixels
    of their distance to its edge (``cv2.DIST_L2``, 5 x 5 mask). The distances are
    those of the whole image on the mask's bounding box grown by one pixel (a pixel's
    nearest unset pixel is never farther out; the image's border counts as far), so
    any crop of the image holding that box gives the same number."""
    box = bounding_box(mask)
    if box is None:
        raise ValueError("cable_half_width_px: the mask has no pixel")
    r0, c0 = max(0, box[0] - 1), max(0, box[1] - 1)
    dt = cv2.distanceTransform(as_uint8(mask[r0 : box[2] + 2, c0 : box[3] + 2]), cv2.DIST_L2, 5)
    return float(np.percentile(dt[dt > 0], 90))


def same_colour(
    lab_a: np.ndarray,
    lab_b: np.ndarray,
    max_chroma_delta: float = 15.0,
    max_lightness_delta: float = 60.0,
    achromatic_chroma: float = 10.0,
    achromatic_lightness_delta: float = 25.0,
) -> bool:
    """Whether two Lab colours (OpenCV 8-bit scale) are one cable colour under
    different shading: close in chroma (a, b) whatever the lightness up to
    ``max_lightness_delta``; two achromatic colours (black, grey, white) must
    also be close in lightness, so a black cable and a grey one stay apart."""
    ab_a, ab_b = lab_a[1:] - 128.0, lab_b[1:] - 128.0
    dl = abs(float(lab_a[0] - lab_b[0]))
    if float(np.linalg.norm(ab_a - ab_b)) >= max_chroma_delta or dl >= max_lightness_delta:
        return False
    if np.linalg.norm(ab_a) < achromatic_chroma and np.linalg.norm(ab_b) < achromatic_chroma:
        return dl < achromatic_lightness_delta
    return True


def _spread_labels(label: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Give every mask pixel the label of the nearest labelled pixel."""
    zero = (label == 0).astype(np.uint8)
    _, idx = cv2.distanceTransformWithLabels(zero, cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL)
    src = np.flatnonzero(label.ravel() > 0)  # labelled pixels, in raster order = label ids
    lut = np.concatenate([[0], label.ravel()[src]])
    out = np.zeros(label.shape, lut.dtype)
    out[mask] = lut[np.clip(idx[mask], 0, src.size)]  # at the mask's pixels only
    return out


def absorb_fragments(clusters: Clusters, max_extent_px: float, touch_px: int = 3) -> Clusters:
    """Clusters made only of small pieces (every connected piece's extent below
    ``max_extent_px``: connectors, plugs) give each piece that touches another
    cluster to the cluster it touches most, so a cable keeps its connectors;
    clusters left empty disappear. Pieces of a cluster that also holds a long
    piece (a cable broken by another passing over it) stay where they are."""
    masks = [m.copy() for m in clusters.masks]
    if len(masks) < 2:
        return clusters
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * touch_px + 1,) * 2)
    for i in range(len(masks)):
        ox, oy, bw, bh = bounding_rect(masks[i])
        if bw == 0 or bh == 0:
            continue
        crop = masks[i][oy : oy + bh, ox : ox + bw].astype(np.uint8)
        n, labels, stats = components_with_stats(crop)
        if n > 1 and stats[1:, [cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT]].max() >= max_extent_px:
            continue
        full = np.zeros(masks[i].shape, np.int32)
        full[oy : oy + crop.shape[0], ox : ox + crop.shape[1]] = labels
        labels = full
        stats[:, cv2.CC_STAT_LEFT] += ox
        stats[:, cv2.CC_STAT_TOP] += oy
        for c in range(1, n):
            x, y, w, h, _ = stats[c]
            if max(w, h) >= max_extent_px:
                continue
            x0, y0 = max(0, x - touch_px), max(0, y - touch_px)
            x1, y1 = x + w + touch_px, y + h + touch_px
            piece = labels[y0:y1, x0:x1] == c
            grown = cv2.dilate(piece.astype(np.uint8), k) > 0
            contact = [
                int(np.count_nonzero(grown & masks[j][y0:y1, x0:x1])) if j != i else 0
                for j in range(len(masks))
            ]
            j = int(np.argmax(contact))
            if contact[j] > 0:
                masks[j][y0:y1, x0:x1] |= piece
                masks[i][y0:y1, x0:x1] &= ~piece
    keep = [i for i, m in enumerate(masks) if m.any()]
    return Clusters([masks[i] for i in keep], clusters.centres_lab[keep])


def _grown_box(m: np.ndarray, pad: int) -> tuple[slice, slice] | None:
    """The bounding box of a bool mask's pixels grown by ``pad`` pixels (within the
    image), as slices; None when the mask is empty."""
    box = bounding_box(m)
    if box is None:
        return None
    r0, c0, r1, c1 = box
    return np.s_[max(0, r0 - pad) : r1 + 1 + pad, max(0, c0 - pad) : c1 + 1 + pad]


def _dilated(m: np.ndarray, k: np.ndarray) -> np.ndarray:
    """``cv2.dilate(m, k) > 0`` of a bool mask, on its bounding box grown by the kernel's
    reach (outside it the dilation is empty): the same pixels, a smaller image."""
    out = np.zeros(m.shape, bool)
    box = _grown_box(m, k.shape[0] // 2)
    if box is not None:
        out[box] = dilate_mask(as_uint8(m[box]), k) > 0
    return out


def merge_embedded(
    clusters: Clusters,
    ring_px: int = 3,
    min_contact: float = 0.6,
    run_together: tuple[float, float] = (0.9, 0.6),
    half_width_px: float | None = None,
) -> Clusters:
    """Merge a cluster into another it is part of: when the ring of pixels around
    it lies mostly (``min_contact``) on the other (a specular highlight along a
    cable), or when the two run together along their length — at least
    ``run_together[0]`` of the smaller and ``run_together[1]`` of the larger lie
    within one cable width of each other (a lit and a shaded side of one cable,
    split by colour). Two cables that cross or touch share little of either.
    ``half_width_px``: the clusters' union's :func:`cable_half_width_px`, when the
    caller has it."""
    masks = list(clusters.masks)  # read only: the merged masks are new arrays
    cent = [c for c in clusters.centres_lab]
    if len(masks) < 2:
        return clusters
    union = union_of(masks)
    bx, by, bw, bh = bounding_rect(union)
    if bw == 0 or bh == 0:
        return clusters
    y0, x0 = max(0, by - 16), max(0, bx - 16)
    y1, x1 = by + bh + 16, bx + bw + 16
    sub = [m[y0:y1, x0:x1] for m in masks]
    if half_width_px is None:
        half_width_px = cable_half_width_px(union)
    width = int(max(3, round(2.0 * half_width_px)))
    k_ring = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * ring_px + 1,) * 2)
    k_width = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * width + 1,) * 2)

    near = [_dilated(m, k_width) for m in sub]
    changed = True
    while changed and len(sub) > 1:
        changed = False
        sizes = [int(np.count_nonzero(m)) for m in sub]
        for i in sorted(range(len(sub)), key=lambda q: sizes[q]):
            a, n_a = sub[i], sizes[i]
            if n_a == 0:
                continue
            ring = _dilated(a, k_ring) & ~a
            best = None
            for j in range(len(sub)):
                if j == i or sizes[j] < n_a:
                    continue
                b = sub[j]
                contact = np.count_nonzero(ring & b) / max(1, int(np.count_nonzero(ring)))
                a_in_b = np.count_nonzero(a & near[j]) / n_a
                b_in_a = np.count_nonzero(b & near[i]) / max(1, sizes[j])
                if contact >= min_contact or (
                    a_in_b >= run_together[0] and b_in_a >= run_together[1]
                ):
                    best = j
                    break
            if best is not None:
                sub[best] = sub[best] | a
                near[best] = near[best] | near[i]
                del sub[i], cent[i], near[i]
                changed = True
                break
    out = []
    for m in sub:
        full = np.zeros(union.shape, dtype=bool)
        full[y0:y1, x0:x1] = m
        out.append(full)
    return Clusters(out, np.asarray(cent).reshape(-1, 3))


@dataclass(frozen=True)
class _Seams:
    """What both seam repairs look at: the clusters cut to their union's bounding box (plus
    ``touch_px + 2``), the opening that keeps a cluster's body (a third of the cable width
    removes a sliver) and each cluster's reach of ``touch_px``."""

    union: np.ndarray
    box: tuple[int, int, int, int]  # y0, x0, y1, x1 in the image
    sub: list[np.ndarray]
    k_open: np.ndarray
    near: list[np.ndarray]

    @staticmethod
    def of(masks: list[np.ndarray], touch_px: int, half_width_px: float | None) -> _Seams:
        union = union_of(masks)
        bx, by, bw, bh = bounding_rect(union)
        pad = touch_px + 2
        y0, x0 = max(0, by - pad), max(0, bx - pad)
        y1, x1 = by + bh + pad, bx + bw + pad
        sub = [m[y0:y1, x0:x1] for m in masks]
        if half_width_px is None:
            half_width_px = cable_half_width_px(union)
        r_open = max(2, int(round(0.4 * half_width_px)))
        k_open = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r_open + 1,) * 2)
        k_touch = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * touch_px + 1,) * 2)
        near = [_dilated(m, k_touch) for m in sub]
        return _Seams(union, (y0, x0, y1, x1), sub, k_open, near)


def give_blended_seams(
    clusters: Clusters,
    rgb: np.ndarray,
    lightness_weight: float = 0.35,
    touch_px: int = 2,
    half_width_px: float | None = None,
) -> Clusters:
    """Give back the seams where two cables touch: pixels whose colour is a blend of
    the two (a red and a blue cable side by side blur to a purple) land in whatever
    cluster is nearest the blend, often a dark one, as thin slivers along the seam
    that are traced as a cable that is not there (``tangle``: 4 curves for 3 cables).

    A thin piece of a cluster (what an opening of a third of the cable width removes)
    that touches two other clusters and whose mean colour (Lab, lightness weighted
    ``lightness_weight``) lies nearer the segment between their centres than to its
    own centre is split between the two, each pixel to the nearer. With fewer than
    three clusters nothing changes. ``half_width_px``: the clusters' union's
    :func:`cable_half_width_px`, when the caller has it.
    """
    masks = [np.asarray(m, dtype=bool) for m in clusters.masks]  # read only
    if len(masks) < 3:
        return clusters
    seams = _Seams.of(masks, touch_px, half_width_px)
    union, sub, k_open, near = seams.union, seams.sub, seams.k_open, seams.near
    y0, x0, y1, x1 = seams.box
    w = np.array([lightness_weight, 1.0, 1.0])
    lab = cv2.cvtColor(np.ascontiguousarray(rgb[y0:y1, x0:x1], np.uint8), cv2.COLOR_RGB2LAB)
    cent = np.asarray(clusters.centres_lab, float) * w
    moves: list[tuple[int, tuple[slice, slice], np.ndarray, int, int]] = []
    for k, m in enumerate(sub):
        crop = _grown_box(m, k_open.shape[0] // 2 + 1)  # the opening's reach: its pieces
        if crop is None:
            continue
        oy, ox = crop[0].start, crop[1].start
        thin = m[crop] & ~(cv2.morphologyEx(as_uint8(m[crop]), cv2.MORPH_OPEN, k_open) > 0)
        n, labels, stats = components_with_stats(thin)
        for c in range(1, n):  # each piece within its bounding box
            bx, by, bw, bh = (int(v) for v in stats[c, :4])
            piece = labels[by : by + bh, bx : bx + bw] == c
            box = np.s_[oy + by : oy + by + bh, ox + bx : ox + bx + bw]  # in the sub
            others = [j for j in range(len(sub)) if j != k and (piece & near[j][box]).any()]
            if len(others) < 2:
                continue
            x = lab[box][piece].astype(float).mean(axis=0) * w
            best = min(
                ((_to_segment(x, cent[i], cent[j]), i, j) for i in others for j in others if i < j),
            )
            if best[0] < float(np.linalg.norm(x - cent[k])):
                moves.append((k, box, piece, best[1], best[2]))
    if not moves:
        return clusters
    dist = [cv2.distanceTransform((~m).astype(np.uint8), cv2.DIST_L2, 3) for m in sub]
    sub = [m.copy() for m in sub]  # the moves write into the crops, not the given masks
    for k, box, piece, i, j in moves:
        to_i = piece & (dist[i][box] <= dist[j][box])
        sub[k][box] &= ~piece
        sub[i][box] |= to_i
        sub[j][box] |= piece & ~to_i
    out = []
    for m in sub:
        full = np.zeros(union.shape, dtype=bool)
        full[y0:y1, x0:x1] = m
        out.append(full)
    return Clusters(out, clusters.centres_lab)


def _to_segment(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from point ``x`` to the segment ``a``–``b``."""
    ab = b - a
    t = float(np.clip(np.dot(x - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(x - (a + t * ab)))


def give_edge_slivers(
    clusters: Clusters,
    touch_px: int = 2,
    min_along: float = 0.6,
    max_own: float = 0.3,
    half_width_px: float | None = None,
) -> Clusters:
    """Give a sliver along another cable's edge to that cable (an orange cable's dark
    edge lands in the red cluster and is traced as a piece of red cable that is not
    there). A sliver: a thin piece of a cluster (what an opening of a third of the
    cable width removes) that is a part of the cluster on its own (its connected part
    of the cluster holds at most ``max_own`` times its size more: not a tapering tip of
    the cluster's own cable) and lies along exactly one other cluster (at least
    ``min_along`` of its pixels within ``touch_px`` of it). Works with two clusters or
    more; the blends between two touching cables are :func:`give_blended_seams`.
    Clusters left empty disappear. ``half_width_px``: the clusters' union's
    :func:`cable_half_width_px`, when the caller has it.
    """
    masks = [np.asarray(m, dtype=bool) for m in clusters.masks]  # read only
    if len(masks) < 2:
        return clusters
    seams = _Seams.of(masks, touch_px, half_width_px)
    union, sub, k_open, near = seams.union, seams.sub, seams.k_open, seams.near
    y0, x0, y1, x1 = seams.box
    moves: list[tuple[int, tuple[slice, slice], np.ndarray, int]] = []
    for k, m in enumerate(sub):
        # the cluster's box grown by the opening's reach: its opening and pieces there
        crop = _grown_box(m, k_open.shape[0] // 2 + 1)
        if crop is None:
            continue
        mc = as_uint8(m[crop])
        oy, ox = crop[0].start, crop[1].start
        body = cv2.morphologyEx(mc, cv2.MORPH_OPEN, k_open) > 0
        _, parts, part_stats = components_with_stats(mc)
        n, labels, stats = components_with_stats(m[crop] & ~body)
        for c in range(1, n):
            x, y, w, h, size = stats[c]
            local = (slice(y, y + h), slice(x, x + w))  # the piece's box in the crop
            win = (slice(oy + y, oy + y + h), slice(ox + x, ox + x + w))  # in the sub
            piece = labels[local] == c
            # the piece's connected part of the cluster
            whole = part_stats[parts[local][piece], cv2.CC_STAT_AREA].max()
            if whole - size > max_own * size:
                continue  # an appendage of the cluster's own body (a tapering tip)
            along = [
                np.count_nonzero(piece & near[j][win]) / size if j != k else 0.0
                for j in range(len(sub))
            ]
            j = int(np.argmax(along))
            if along[j] >= min_along and sum(a > 0 for a in along) == 1:
                moves.append((k, win, piece, j))
    if not moves:
        return clusters
    sub = [m.copy() for m in sub]  # the moves write into the crops, not the given masks
    for k, win, piece, j in moves:
        sub[k][win] &= ~piece
        sub[j][win] |= piece
    out = []
    for m in sub:
        full = np.zeros(union.shape, dtype=bool)
        full[y0:y1, x0:x1] = m
        out.append(full)
    keep = [i for i, m in enumerate(out) if m.any()]
    return Clusters([out[i] for i in keep], np.asarray(clusters.centres_lab)[keep])
