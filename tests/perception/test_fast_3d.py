"""The cheaper forms of the 3-D pipeline's operations give exactly what the operations
they replace give (the speed work of issue 11 keeps outputs bit-identical)."""

from __future__ import annotations

import time
import warnings

import cv2
import numpy as np
import pytest
from synth_scenes import curve_px, make_scene

from perception.clustering import (
    Clusters,
    _dilated,
    _distances,
    _to_segment,
    cable_half_width_px,
    give_blended_seams,
    give_edge_slivers,
)
from perception.deprojection import _row_nanmedian, has_valid_depth, valid_depth
from perception.pipeline import VisualParams, process_cluster, run_visual_pipeline
from perception.segment_classical import _filled, _masked_median_u8


@pytest.mark.parametrize("seed", range(6))
def test_row_nanmedian_is_numpys_nanmedian(seed):
    rng = np.random.default_rng(seed)
    h = rng.normal(0.003, 0.002, 300)
    if seed % 2:
        h = np.round(h, 4)  # ties
    h[rng.random(h.size) < 0.15 * seed] = np.nan  # up to 75 % NaN: all-NaN windows too
    rows = np.lib.stride_tricks.sliding_window_view(np.pad(h, 3, mode="edge"), 7)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        want = np.nanmedian(rows, axis=1)
    got = _row_nanmedian(rows)
    assert np.array_equal(got, want, equal_nan=True)
    assert seed < 4 or np.isnan(got).any()  # the heavily masked ones hold all-NaN rows


@pytest.mark.parametrize("n", [1, 2, 3, 4, 57, 1000])
def test_masked_median_u8_is_numpys_median(n):
    rng = np.random.default_rng(n)
    for top in (1, 2, 17, 256):  # few values (ties) to the full range
        img = rng.integers(0, top, (40, 30, 3)).astype(np.uint8)
        mask = np.zeros((40, 30), bool)
        mask.ravel()[rng.choice(mask.size, min(n, mask.size), replace=False)] = True
        strided = mask[::3, ::2].copy()  # a strided view of the image, as the segmenter's
        strided[0, 0] = True
        for im, m in ((img, mask), (img[::3, ::2], strided)):
            got, want = _masked_median_u8(im, m), np.median(im[m], axis=0)
            assert got.dtype == want.dtype and np.array_equal(got, want)


def test_pipeline_reuses_the_stages_split_by_cables_ran_and_times_them_once():
    """Default mode's ClusterCables runs each colour cluster's stages to see whether it
    holds several cables (free tips left uncut, so that a cut never moves the line
    between two cables); a cluster left whole keeps them, the pipeline cuts their free
    tips (with_free_tips_cut), and gives exactly what running them again
    (process_cluster) gives, with each stage timed once."""
    scene = make_scene(
        [curve_px("wave"), curve_px("wave_low")], [(25, 25, 28), (30, 70, 170)], seed=8
    )
    p = VisualParams()
    t0 = time.perf_counter()
    res = run_visual_pipeline(scene.rgb, scene.depth_m, scene.K, scene.camera_pose, p)
    whole_ms = 1e3 * (time.perf_counter() - t0)
    assert len(res.clusters.stages) == len(res.cluster_results) == 2
    assert not any(d.tips_cut for d in res.clusters.stages)
    assert all(c.tips_cut for c in res.cluster_results)
    cr = res.cluster_results[0]  # taken, not run again: what running them again gives
    again = process_cluster(
        res.clusters.masks[0], scene.depth_m, scene.K, scene.camera_pose, res.plane, p
    )
    assert again.radius_m == cr.radius_m
    assert np.array_equal(again.points_skeleton, cr.points_skeleton)
    assert np.array_equal(again.points_proj, cr.points_proj)
    assert np.array_equal(again.ordering.endpoints, cr.ordering.endpoints)
    t = res.timings_ms
    assert {"clustering", "skeleton", "trace_skeleton", "to_point_cloud", "endpoints"} <= set(t)
    assert all(v >= 0 for v in t.values())
    assert sum(t.values()) <= whole_ms  # stages nested in "clustering" are not counted twice


def test_filled_is_np_where():
    """Invalid pixels filled by a masked write are np.where's image, dtype included."""
    rng = np.random.default_rng(3)
    values = rng.normal(size=(31, 47)).astype(np.float32)
    values[rng.random(values.shape) < 0.1] = np.nan
    valid = np.isfinite(values) & (values > 0)
    for fill in (0.0, np.nan):
        want = np.where(valid, values, fill)
        got = _filled(values, valid, fill)
        assert got.dtype == want.dtype == np.float32
        assert np.array_equal(got, want, equal_nan=True)
        assert got is not values


def test_has_valid_depth_is_any_valid_pixel():
    """The sparse grid first, then the whole image: the same answer as every pixel's."""
    rng = np.random.default_rng(11)
    for fill in (np.nan, 0.0, -1.0, np.inf):
        depth = np.full((70, 90), fill, np.float32)
        assert has_valid_depth(depth) is False
        for r, c in ((0, 0), (5, 7), (69, 89), (16, 32)):  # off the grid and on it
            one = depth.copy()
            one[r, c] = 0.5
            assert has_valid_depth(one) is True
            assert bool(valid_depth(one).any())
    noisy = rng.normal(size=(70, 90)).astype(np.float32)
    assert has_valid_depth(noisy) == bool(valid_depth(noisy).any())


@pytest.mark.parametrize("seed", range(4))
def test_cable_half_width_is_that_of_any_crop_holding_the_mask(seed):
    """The half-width on the mask's box grown by one pixel is the one on the whole image
    and on the crops merge_embedded (16 px) and the seams (4 px) used, edges included."""
    rng = np.random.default_rng(seed)
    m = np.zeros((90, 140), np.uint8)
    for _ in range(6):
        p0, p1 = rng.integers(0, [140, 90], 2), rng.integers(0, [140, 90], 2)
        cv2.line(m, tuple(map(int, p0)), tuple(map(int, p1)), 1, int(rng.integers(3, 15)))
    m[: seed * 2, :] = 1  # on the image's edge for some seeds
    mask = m > 0

    def old(pad: int) -> float:
        x, y, w, h = cv2.boundingRect(m)
        box = np.s_[max(0, y - pad) : y + h + pad, max(0, x - pad) : x + w + pad]
        dt = cv2.distanceTransform(m[box], cv2.DIST_L2, 5)
        return float(np.percentile(dt[dt > 0], 90))

    got = cable_half_width_px(mask)
    assert got == old(16) == old(4) == old(200)
    with pytest.raises(ValueError, match="no pixel"):
        cable_half_width_px(np.zeros((5, 5), bool))


@pytest.mark.parametrize("n", [1, 2, 7, 9, 1000, 8193])
@pytest.mark.parametrize("c", [1, 2, 5])
def test_distances_are_numpys_norm(n, c):
    """The per-centre distances are np.linalg.norm's over the broadcast differences."""
    rng = np.random.default_rng(n * 10 + c)
    w = np.array([0.35, 1.0, 1.0], np.float32)
    x = rng.integers(0, 256, (n, 3)).astype(np.float32) * w
    for cent in ((rng.random((c, 3)) * 255).astype(np.float32), rng.random((c, 3)) * 255):
        want = np.linalg.norm(x[:, None, :] - cent[None, :, :], axis=2)
        got = _distances(x, cent)
        assert got.dtype == want.dtype and np.array_equal(got, want)


def _random_partition(rng: np.random.Generator, shape=(120, 190), k=3) -> list[np.ndarray]:
    """k disjoint cluster masks: thick random strokes, each cluster's edge grown a pixel
    or two into the others in places (the slivers the seam repairs look for)."""
    label = np.zeros(shape, np.uint8)
    for i in range(1, k + 1):
        for _ in range(2):
            p0, p1 = rng.integers(0, shape[::-1], 2), rng.integers(0, shape[::-1], 2)
            cv2.line(label, tuple(map(int, p0)), tuple(map(int, p1)), i, int(rng.integers(4, 16)))
    for i in range(1, k + 1):
        grown = cv2.dilate((label == i).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        label[grown & (label > 0) & (rng.random(shape) < 0.7)] = i
    label[rng.random(shape) < 0.01] = 0
    return [label == i for i in range(1, k + 1)]


def _on_union_box(masks, touch_px):
    """The union of the masks, its box grown by ``touch_px + 2`` (a slice pair) and
    each mask's copy cropped to it: the old seam repairs' working frame."""
    union = np.logical_or.reduce(masks)
    bx, by, bw, bh = cv2.boundingRect(union.astype(np.uint8))
    pad = touch_px + 2
    box = np.s_[max(0, by - pad) : by + bh + pad, max(0, bx - pad) : bx + bw + pad]
    return union, box, [m[box].copy() for m in masks]


def _pasted(crops, shape, box):
    """Each crop written back into an empty frame of ``shape`` at ``box``."""
    out = []
    for m in crops:
        full = np.zeros(shape, dtype=bool)
        full[box] = m
        out.append(full)
    return out


def _edge_slivers_whole_box(clusters, touch_px=2, min_along=0.6, max_own=0.3):
    """give_edge_slivers as it was: every cluster's opening and pieces on the union's box."""
    masks = [np.asarray(m, dtype=bool) for m in clusters.masks]
    if len(masks) < 2:
        return clusters
    union, box, sub = _on_union_box(masks, touch_px)
    hw = cable_half_width_px(union)
    r_open = max(2, int(round(0.4 * hw)))
    k_open = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r_open + 1,) * 2)
    k_touch = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * touch_px + 1,) * 2)
    near = [cv2.dilate(m.astype(np.uint8), k_touch) > 0 for m in sub]
    moves = []
    for k, m in enumerate(sub):
        body = cv2.morphologyEx(m.astype(np.uint8), cv2.MORPH_OPEN, k_open) > 0
        _, parts = cv2.connectedComponents(m.astype(np.uint8), connectivity=8)
        part_px = np.bincount(parts.ravel())
        n, labels, stats, _ = cv2.connectedComponentsWithStats(
            (m & ~body).astype(np.uint8), connectivity=8
        )
        for c in range(1, n):
            x, y, w, h, size = stats[c]
            win = (slice(y, y + h), slice(x, x + w))
            piece = labels[win] == c
            if part_px[parts[win][piece]].max() - size > max_own * size:
                continue
            along = [
                np.count_nonzero(piece & near[j][win]) / size if j != k else 0.0
                for j in range(len(sub))
            ]
            j = int(np.argmax(along))
            if along[j] >= min_along and sum(a > 0 for a in along) == 1:
                moves.append((k, win, piece, j))
    for k, win, piece, j in moves:
        sub[k][win] &= ~piece
        sub[j][win] |= piece
    out = _pasted(sub, union.shape, box)
    keep = [i for i, m in enumerate(out) if m.any()]
    return Clusters([out[i] for i in keep], np.asarray(clusters.centres_lab)[keep])


@pytest.mark.parametrize("seed", range(12))
def test_edge_slivers_on_each_clusters_box_are_those_on_the_unions_box(seed):
    """Each cluster opened and labelled on its own box (grown by the opening's reach)
    gives the moves the union's box gave: the same masks, in the same order."""
    rng = np.random.default_rng(seed)
    masks = _random_partition(rng, k=2 + seed % 3)
    if seed % 4 == 0:
        masks[0][:3, :] = True  # a cluster on the image's edge
        for m in masks[1:]:
            m[:3, :] = False
    clusters = Clusters(masks, np.zeros((len(masks), 3)))
    want = _edge_slivers_whole_box(clusters)
    got = give_edge_slivers(clusters)
    assert len(got.masks) == len(want.masks)
    assert all(np.array_equal(g, w) for g, w in zip(got.masks, want.masks, strict=True))
    assert np.array_equal(got.centres_lab, want.centres_lab)


@pytest.mark.parametrize("radius", [1, 2, 9])
def test_dilated_on_the_masks_box_is_cv2_dilate(radius):
    rng = np.random.default_rng(radius)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1,) * 2)
    for m in _random_partition(rng, k=3) + [np.zeros((20, 30), bool)]:
        sub = m[5:-7, 3:]  # a view, as the seams' crops are
        want = cv2.dilate(sub.astype(np.uint8), k) > 0
        assert np.array_equal(_dilated(sub, k), want)


def _blended_seams_whole_box(clusters, rgb, lightness_weight=0.35, touch_px=2):
    """give_blended_seams as it was: every cluster's opening and pieces on the union's box."""
    masks = [np.asarray(m, dtype=bool) for m in clusters.masks]
    if len(masks) < 3:
        return clusters
    union, frame, sub = _on_union_box(masks, touch_px)
    r_open = max(2, int(round(0.4 * cable_half_width_px(union))))
    k_open = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r_open + 1,) * 2)
    k_touch = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * touch_px + 1,) * 2)
    near = [cv2.dilate(m.astype(np.uint8), k_touch) > 0 for m in sub]
    w = np.array([lightness_weight, 1.0, 1.0])
    lab = cv2.cvtColor(np.ascontiguousarray(rgb[frame], np.uint8), cv2.COLOR_RGB2LAB)
    cent = np.asarray(clusters.centres_lab, float) * w
    moves = []
    for k, m in enumerate(sub):
        thin = m & ~(cv2.morphologyEx(m.astype(np.uint8), cv2.MORPH_OPEN, k_open) > 0)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(
            thin.astype(np.uint8), connectivity=8
        )
        for c in range(1, n):
            bx, by, bw, bh = (int(v) for v in stats[c, :4])
            box = np.s_[by : by + bh, bx : bx + bw]
            piece = labels[box] == c
            others = [j for j in range(len(sub)) if j != k and (piece & near[j][box]).any()]
            if len(others) < 2:
                continue
            x = lab[box][piece].astype(float).mean(axis=0) * w
            best = min(
                (_to_segment(x, cent[i], cent[j]), i, j) for i in others for j in others if i < j
            )
            if best[0] < float(np.linalg.norm(x - cent[k])):
                moves.append((k, box, piece, best[1], best[2]))
    if not moves:
        return clusters
    dist = [cv2.distanceTransform((~m).astype(np.uint8), cv2.DIST_L2, 3) for m in sub]
    for k, box, piece, i, j in moves:
        to_i = piece & (dist[i][box] <= dist[j][box])
        sub[k][box] &= ~piece
        sub[i][box] |= to_i
        sub[j][box] |= piece & ~to_i
    out = _pasted(sub, union.shape, frame)
    return Clusters(out, clusters.centres_lab)


@pytest.mark.parametrize("seed", range(10))
def test_blended_seams_on_each_clusters_box_are_those_on_the_unions_box(seed):
    """The seams' pieces found on each cluster's own box move as they did on the union's."""
    rng = np.random.default_rng(100 + seed)
    masks = _random_partition(rng, k=3 + seed % 2)
    rgb = rng.integers(0, 256, (*masks[0].shape, 3)).astype(np.uint8)
    cent = rng.random((len(masks), 3)) * 255
    for i, m in enumerate(masks):  # each cluster about its centre's colour, blends between
        rgb[m] = cv2.cvtColor(cent[i].astype(np.uint8)[None, None], cv2.COLOR_LAB2RGB)[0, 0]
    rgb = cv2.GaussianBlur(rgb, (5, 5), 0)
    clusters = Clusters(masks, cent)
    want = _blended_seams_whole_box(clusters, rgb)
    got = give_blended_seams(clusters, rgb)
    assert all(np.array_equal(g, w) for g, w in zip(got.masks, want.masks, strict=True))


@pytest.mark.parametrize("n", [3, 40, 2000, 20000])
@pytest.mark.parametrize("seed", [0, 7])
def test_fit_plane_inliers_are_the_legacy_clouds(n, seed):
    """The tensor cloud's RANSAC (the legacy one run on the same points) gives the
    inliers the legacy cloud's segment_plane gives, at any stopping probability."""
    import open3d as o3d

    from perception.plane import fit_plane

    rng = np.random.default_rng(n + seed)
    pts = np.column_stack([rng.uniform(-0.3, 0.3, (n, 2)), rng.normal(0.0, 0.001, n)])
    out = rng.random(n) < 0.4
    pts[out, 2] += rng.uniform(0.005, 0.05, int(out.sum()))  # things above the plane
    for threshold, prob in ((0.003, 0.99999999), (0.001, 0.9999)):
        o3d.utility.random.seed(seed)
        threads = o3d.utility.get_max_threads()
        o3d.utility.set_max_threads(1)
        try:
            cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
            _, want = cloud.segment_plane(threshold, 3, 150, probability=prob)
        finally:
            o3d.utility.set_max_threads(threads)
        got = fit_plane(pts, threshold, num_iterations=150, seed=seed, probability=prob)
        assert np.array_equal(got.inliers, np.asarray(want, dtype=np.int64))


@pytest.mark.parametrize("n", [1, 2, 3, 10, 1001, 34504])
def test_median_and_mad_of_roots_are_numpys(n):
    """The colour threshold's median and spread of the roots, from the counts of each
    squared distance, are numpy's medians of every root (float32, ties, odd and even)."""
    from perception.segment_classical import _median_and_mad_of_roots

    rng = np.random.default_rng(n)
    for top in (1, 3, 400, 195076):
        sq = rng.integers(0, top, n).astype(np.float32)
        de = np.sqrt(sq)
        med = float(np.median(de))
        assert _median_and_mad_of_roots(sq) == (med, float(np.median(np.abs(de - med))))
