"""Mask processing and metrics."""

from __future__ import annotations

import numpy as np
import pytest

from perception.masks import NonBinaryMaskWarning, binarize, check_same_shape, process_cable_mask
from perception.metrics import (
    evaluate_reconstruction,
    gap_endpoint_errors,
    hidden_part_report,
    hidden_runs,
    icp_rmse,
    mask_iou,
    point_to_polyline,
)


def test_binarize_thresholds_non_binary_masks_with_a_warning():
    m = np.array([[0, 10, 200], [255, 0, 90]], np.uint8)
    with pytest.warns(NonBinaryMaskWarning, match="not binary"):
        b = binarize(m)
    assert b.tolist() == [[False, False, True], [True, False, False]]
    assert binarize(np.array([[0, 255]], np.uint8)).tolist() == [[False, True]]


def test_shape_mismatch_names_both_shapes():
    with pytest.raises(ValueError, match=r"\(4, 5, 3\).*\(4, 6\)"):
        check_same_shape("rgb", np.zeros((4, 5, 3)), "mask", np.zeros((4, 6)))


def test_process_cable_mask_removes_specks_and_fills_small_holes():
    m = np.zeros((200, 300), bool)
    m[90:110, 20:280] = True
    m[100, 150] = False  # a hole
    m[10:13, 10:13] = True  # a speck
    out = process_cable_mask(m, blur_kernel_px=5, min_area_px=50)
    assert out[100, 150]
    assert not out[10:13, 10:13].any()
    assert abs(int(out.sum()) - 20 * 260) < 200


def test_point_to_polyline_measures_distance_to_segments_not_vertices():
    line = np.array([[0, 0, 0], [1.0, 0, 0]])
    d = point_to_polyline(np.array([[0.5, 0.002, 0], [2.0, 0, 0]]), line)
    np.testing.assert_allclose(d, [0.002, 1.0])


def _arc(n: int = 400, offset: float = 0.0) -> np.ndarray:
    th = np.linspace(0, np.pi, n)
    return np.column_stack([(0.1 + offset) * np.cos(th), (0.1 + offset) * np.sin(th), np.zeros(n)])


def test_evaluate_reconstruction_numbers():
    truth = _arc()
    shifted = _arc(offset=0.002)
    m = evaluate_reconstruction([shifted], [truth])
    assert m["cable_count"] == 1
    assert m["centerline_mean_m"] == pytest.approx(0.002, abs=1e-4)
    assert m["hausdorff_m"] == pytest.approx(0.002, abs=1e-4)
    assert m["completeness"] == pytest.approx(1.0)
    assert m["topology_ok"]
    assert m["icp_rmse_m"] < 0.002
    # only the first half reconstructed: completeness 0.5, ends wrong
    half = truth[:200]
    m2 = evaluate_reconstruction([half], [truth], truth_hidden=[np.arange(400) >= 200])
    assert m2["completeness"] == pytest.approx(0.5, abs=0.01)
    assert m2["hidden_completeness"] < 0.03  # only the 3 mm next to the seen end
    assert not m2["topology_ok"]
    # two curves for one cable: topology broken
    m3 = evaluate_reconstruction([truth[:200], truth[200:]], [truth])
    assert not m3["topology_ok"] and m3["cable_count"] == 2


def test_icp_rmse_is_zero_for_identical_clouds_and_grows_with_noise():
    rng = np.random.default_rng(0)
    a = _arc()
    assert icp_rmse(a, a)[0] < 1e-9
    noisy = a + rng.normal(0, 0.001, a.shape)
    rmse, fitness = icp_rmse(noisy, a)
    assert 0.0005 < rmse < 0.002 and fitness > 0.9


def test_gap_endpoint_errors():
    truth = _arc()
    hidden = np.zeros(400, bool)
    hidden[150:250] = True
    ends = np.vstack([truth[149] + [0.003, 0, 0], truth[250]])
    d = gap_endpoint_errors(ends, truth, hidden)
    np.testing.assert_allclose(d, [0.003, 0.0], atol=1e-9)


def test_mask_iou_tolerates_two_pixels():
    t = np.zeros((100, 100), bool)
    t[40:50, 10:90] = True
    p = np.roll(t, 2, axis=0)
    assert mask_iou(p, t, tolerance_px=2) == pytest.approx(1.0)
    assert mask_iou(p, t, tolerance_px=0) < 0.7
    far = np.roll(t, 30, axis=0)
    assert mask_iou(far, t) == 0.0


def test_hidden_runs_and_hidden_part_report():
    truth = _arc()
    hidden = np.zeros(400, bool)
    hidden[100:150] = True
    hidden[300:320] = True
    assert hidden_runs(hidden) == [(100, 149), (300, 319)]
    recon = [truth[:100], truth[150:]]  # sees the second hidden part, not the first
    ends = np.vstack([truth[99], truth[150] + [0.004, 0, 0]])
    rep = hidden_part_report(ends, recon, truth, hidden)
    assert [r["covered"] for r in rep] == [False, True]
    np.testing.assert_allclose(rep[0]["side_errors_m"], [0.0, 0.004], atol=1e-9)
