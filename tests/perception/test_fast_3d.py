"""The cheaper forms of the 3-D pipeline's operations give exactly what the operations
they replace give (the speed work of issue 11 keeps outputs bit-identical)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from perception.deprojection import _row_nanmedian
from perception.segment_classical import _median_u8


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
