"""MaskDistance: one distance transform per mask gives every window's values."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from perception.mask_distance import MaskDistance, window_distance


def _cables(seed: int, shape: tuple[int, int] = (120, 160)) -> np.ndarray:
    """A few thick random polylines (cables of 2-9 px half-width), some off the image."""
    rng = np.random.default_rng(seed)
    img = np.zeros(shape, np.uint8)
    for _ in range(4):
        pts = rng.integers(-20, max(shape) + 20, size=(4, 2)).astype(np.int32)
        cv2.polylines(img, [pts], False, 1, thickness=int(rng.integers(4, 19)))
    return img > 0


@pytest.mark.parametrize("seed", range(6))
def test_windowed_equals_each_windows_own_transform(seed: int) -> None:
    mask = _cables(seed)
    dist = MaskDistance(mask)
    rng = np.random.default_rng(100 + seed)
    v_all, u_all = np.nonzero(mask)
    checked_shared = 0
    for _ in range(40):
        k = rng.integers(1, 60)
        pick = rng.choice(v_all.size, size=k, replace=False)
        v, u = v_all[pick], u_all[pick]
        pad = int(rng.integers(1, 25))
        want = window_distance(mask, v, u, pad)
        got = dist.windowed(v, u, pad)
        assert got.dtype == want.dtype and np.array_equal(got, want)
        checked_shared += int(float(dist.at(v, u).max()) <= pad)
    assert checked_shared >= 10  # most windows are read from the one transform


def test_values_are_the_whole_images_transform_outside_background() -> None:
    mask = _cables(7)
    full = cv2.distanceTransform(
        cv2.copyMakeBorder(mask.astype(np.uint8), 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0),
        cv2.DIST_L2,
        5,
    )[1:-1, 1:-1]
    v, u = np.nonzero(np.ones_like(mask))
    assert np.array_equal(MaskDistance(mask).at(v, u), full[v, u])
    assert float(full.max()) > 3.0  # thick cables: the values are not all 1


def test_bad_masks_and_empty_queries() -> None:
    with pytest.raises(ValueError, match="2-D bool"):
        MaskDistance(np.zeros((4, 4), np.uint8))
    with pytest.raises(ValueError, match="2-D bool"):
        MaskDistance(np.zeros((4, 4, 1), bool))
    empty = MaskDistance(np.zeros((5, 6), bool))
    assert np.array_equal(empty.at(np.array([0, 4]), np.array([5, 0])), [0.0, 0.0])
    assert empty.windowed(np.zeros(0, int), np.zeros(0, int), 3).size == 0


def test_along_reads_the_nearest_pixels_of_a_chain_clipped_into_the_image() -> None:
    mask = np.zeros((20, 30), dtype=bool)
    mask[5:16, :] = True  # a band 11 px wide along the rows, through both image edges
    d = MaskDistance(mask)
    chain = np.array([[15.4, 10.4], [15.6, 10.6], [-2.0, 10.0], [40.0, 5.2]])  # (u, v)
    expected = d.at(np.array([10, 11, 10, 5]), np.array([15, 16, 0, 29]))
    assert np.array_equal(d.along(chain), expected)
    # the band's middle row, the row next to it, and two points off the image's sides
    assert expected.tolist() == [6.0, 5.0, 1.0, 1.0]
