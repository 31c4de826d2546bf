"""The cheaper forms of the 3-D pipeline's operations give exactly what the operations
they replace give (the speed work of issue 11 keeps outputs bit-identical)."""

from __future__ import annotations

import time
import warnings

import cv2
import numpy as np
import pytest
from synth_scenes import curve_px, make_scene

from perception.clustering import cable_half_width_px
from perception.deprojection import _row_nanmedian, has_valid_depth, valid_depth
from perception.pipeline import VisualParams, process_cluster, run_visual_pipeline
from perception.segment_classical import _filled, _median_u8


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
def test_median_u8_is_numpys_median(n):
    rng = np.random.default_rng(n)
    for top in (1, 2, 17, 256):  # few values (ties) to the full range
        v = rng.integers(0, top, (n, 3)).astype(np.uint8)
        got, want = _median_u8(v), np.median(v, axis=0)
        assert got.dtype == want.dtype and np.array_equal(got, want)


def test_pipeline_reuses_the_stages_split_by_cables_ran_and_times_them_once():
    """Default mode's ClusterCables runs each colour cluster's stages to see whether it
    holds several cables; a cluster left whole keeps them, and the pipeline gives exactly
    what running them again (process_cluster) gives, with each stage timed once."""
    scene = make_scene(
        [curve_px("wave"), curve_px("wave_low")], [(25, 25, 28), (30, 70, 170)], seed=8
    )
    p = VisualParams()
    t0 = time.perf_counter()
    res = run_visual_pipeline(scene.rgb, scene.depth_m, scene.K, scene.camera_pose, p)
    whole_ms = 1e3 * (time.perf_counter() - t0)
    assert len(res.clusters.stages) == len(res.cluster_results) == 2
    assert all(d is c for d, c in zip(res.clusters.stages, res.cluster_results, strict=True))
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
