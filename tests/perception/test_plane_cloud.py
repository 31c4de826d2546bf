"""Plane fitting, deprojection and point-cloud operations."""

from __future__ import annotations

import numpy as np
import pytest

from perception.cloud import (
    downsample_and_filter,
    merge_close_points,
    project_on_plane,
    resample_chain,
    voxel_downsample,
)
from perception.deprojection import (
    InvalidDepthError,
    deproject_pixels,
    pixel_rays,
)
from perception.plane import Plane, _right_singular_vectors, fit_plane

K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])


def _tilted_plane_points(rng: np.random.Generator, n: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    normal = np.array([0.0, np.sin(np.deg2rad(20)), np.cos(np.deg2rad(20))])
    u = np.cross(normal, [1.0, 0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    a, b = rng.uniform(-0.2, 0.2, (2, n))
    pts = np.outer(a, u) + np.outer(b, v) + [0.4, 0.0, 0.1]
    pts += rng.normal(0, 0.0007, pts.shape)
    outliers = rng.uniform([0.2, -0.2, 0.1], [0.6, 0.2, 0.2], (n // 5, 3))
    return np.vstack([pts, outliers]), normal


def test_fit_plane_finds_tilted_plane_among_outliers_and_orients_normal_to_viewpoint():
    rng = np.random.default_rng(1)
    pts, normal = _tilted_plane_points(rng)
    plane = fit_plane(pts, 0.003, viewpoint=np.array([0.4, 0.0, 0.6]))
    angle = np.degrees(np.arccos(abs(plane.normal @ normal)))
    assert angle < 0.3
    assert plane.normal @ normal > 0  # toward the camera (up)
    assert abs(plane.signed_distance(np.array([[0.4, 0.0, 0.1]]))[0]) < 0.001
    assert 3800 <= plane.inliers.size <= 4300
    below = fit_plane(pts, 0.003, viewpoint=np.array([0.4, 0.0, -1.0]))
    assert below.normal @ normal < 0


def test_fit_plane_stopping_at_a_lower_probability_finds_the_same_plane():
    """The segmenter's RANSAC stops at 99.99 % (fewer samples): on a support that is
    ~55 % of the cloud it still finds the plane, within the noise of the full run's."""
    rng = np.random.default_rng(2)
    pts, normal = _tilted_plane_points(rng, 3000)
    pts = np.vstack([pts, rng.uniform([0.2, -0.2, 0.1], [0.6, 0.2, 0.2], (1800, 3))])
    full = fit_plane(pts, 0.003, viewpoint=np.array([0.4, 0.0, 0.6]))
    for seed in range(5):
        quick = fit_plane(
            pts,
            0.003,
            viewpoint=np.array([0.4, 0.0, 0.6]),
            probability=0.9999,
            num_iterations=150,
            seed=seed,
        )
        assert np.degrees(np.arccos(min(1.0, abs(quick.normal @ normal)))) < 0.3
        assert abs(full.signed_distance(quick.point[None])[0]) < 0.0005
        assert quick.inliers.size > 0.95 * full.inliers.size


def test_fit_plane_skips_non_finite_points_and_indexes_the_given_ones():
    """Rows with a NaN or an inf are left out: the plane of the finite rows alone, its
    inliers indexing the rows as given."""
    rng = np.random.default_rng(4)
    pts, _ = _tilted_plane_points(rng, 1500)
    bad = np.sort(rng.choice(len(pts), 40, replace=False))
    holed = pts.copy()
    holed[bad[::2], 0] = np.nan
    holed[bad[1::2], 2] = np.inf
    kept = np.setdiff1d(np.arange(len(pts)), bad)
    got, want = fit_plane(holed, 0.003), fit_plane(pts[kept], 0.003)
    assert np.array_equal(got.point, want.point) and np.array_equal(got.normal, want.normal)
    assert np.array_equal(got.inliers, kept[want.inliers])
    wide = np.zeros((len(pts), 6))
    wide[:, ::2] = pts
    strided = fit_plane(wide[:, ::2], 0.003)  # the same points as a view, not contiguous
    assert np.array_equal(strided.normal, fit_plane(pts, 0.003).normal)


def test_right_singular_vectors_are_numpys_svd_bit_for_bit():
    # the normal's SVD by way of the QR's R gives numpy's own V, to the last bit, at any
    # row count (fewer than 5 rows: the plain SVD) and spread
    rng = np.random.default_rng(3)
    for n in [3, 4, 5, 6, 9, 50, 3600, 33000]:
        for _ in range(5):
            x = rng.normal(size=(n, 3)) * rng.uniform(1e-4, 1.0, size=3)
            x = x @ np.linalg.qr(rng.normal(size=(3, 3)))[0]
            a = x - x.mean(axis=0)
            assert np.array_equal(
                _right_singular_vectors(a), np.linalg.svd(a, full_matrices=False)[2]
            )


def test_fit_plane_rejects_bad_shapes():
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        fit_plane(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="at least 3"):
        fit_plane(np.zeros((2, 3)))


def test_deprojection_with_depth_and_with_plane_for_missing_depth():
    pose = np.eye(4)
    pose[:3, 3] = [0.1, 0.2, 0.3]
    depth = np.full((480, 640), 0.5, np.float32)
    depth[100:200, 100:200] = 0.0
    pix = np.array([[320.0, 240.0], [150.0, 150.0], [600.0, 50.0]])
    plane = Plane(np.array([0.0, 0.0, 0.3 + 0.6]), np.array([0.0, 0.0, -1.0]))
    dep = deproject_pixels(pix, depth, K, pose, plane)
    assert dep.from_plane.tolist() == [False, True, False]
    np.testing.assert_allclose(dep.points[0], [0.1, 0.2, 0.8], atol=1e-9)
    ray = pixel_rays(pix[1:2], K)[0]
    np.testing.assert_allclose(dep.points[1], pose[:3, 3] + ray * 0.6, atol=1e-9)
    np.testing.assert_allclose(dep.points[2, 2], 0.8, atol=1e-9)


def test_deprojection_of_entirely_invalid_depth_says_so():
    with pytest.raises(InvalidDepthError, match="entirely invalid"):
        deproject_pixels(np.array([[1.0, 1.0]]), np.zeros((10, 10)), K, np.eye(4))


def test_voxel_downsample_and_merge_leave_no_pair_closer_than_t_P():
    rng = np.random.default_rng(2)
    t = np.linspace(0, 1, 3000)
    pts = np.column_stack([0.4 * t, 0.05 * np.sin(8 * t), np.zeros_like(t)])
    pts += rng.normal(0, 0.0005, pts.shape)
    down = voxel_downsample(pts, 0.02)
    assert 20 <= down.shape[0] <= 60
    out = downsample_and_filter(pts, 0.02, 0.008)
    d = np.linalg.norm(out[:, None] - out[None], axis=2) + np.eye(len(out))
    assert d.min() >= 0.008
    merged = merge_close_points(np.array([[0, 0, 0], [0.004, 0, 0], [1, 0, 0.0]]), 0.008)
    assert merged.shape == (2, 3)
    assert np.any(np.all(np.isclose(merged, [0.002, 0, 0]), axis=1))


def test_projection_on_plane_and_offset():
    plane = Plane(np.zeros(3), np.array([0.0, 0.0, 1.0]))
    p = project_on_plane(np.array([[0.1, 0.2, 0.05], [0, 0, -0.02]]), plane)
    np.testing.assert_allclose(p[:, 2], 0.0)
    np.testing.assert_allclose(p[:, :2], [[0.1, 0.2], [0, 0]])
    lifted = project_on_plane(np.array([[0.1, 0.2, 0.05]]), plane, offset_m=0.003)
    np.testing.assert_allclose(lifted[0], [0.1, 0.2, 0.003])


def test_resample_chain_keeps_ends_and_order():
    t = np.linspace(0, 1, 500)
    chain = np.column_stack([0.3 * t, np.zeros_like(t), np.zeros_like(t)])
    out = resample_chain(chain, 0.01)
    np.testing.assert_allclose(out[0], chain[0])
    np.testing.assert_allclose(out[-1], chain[-1])
    assert np.all(np.diff(out[:, 0]) > 0)
    assert 28 <= out.shape[0] <= 32
