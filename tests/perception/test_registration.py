"""Touch-to-vision registration: the camera's calibration error measured by touch."""

from __future__ import annotations

import numpy as np
import pytest

from perception.registration import across_offsets, estimate_planar_offset, probe_groups

Z = np.array([0.0, 0.0, 1.0])


def _arc(a0: float, a1: float, n: int = 60, r: float = 0.08) -> np.ndarray:
    a = np.linspace(a0, a1, n)
    return np.column_stack([0.4 + r * np.cos(a), r * np.sin(a), np.full(n, 0.1)])


def _felt_past_ends(polyline: np.ndarray, shift: np.ndarray, rng, k: int = 2) -> np.ndarray:
    """Points on the true cable (visual + shift) just past both ends, 1 mm of noise."""
    pts = []
    for end, prev in ((polyline[0], polyline[1]), (polyline[-1], polyline[-2])):
        d = (end - prev) / np.linalg.norm(end - prev)
        for s in range(1, k + 1):
            pts.append(end + 0.008 * s * d + shift)
    return np.asarray(pts) + rng.normal(0, 0.0003, (len(pts), 3)) * [1, 1, 0]


def test_recovers_an_in_plane_shift_from_a_curved_cable():
    rng = np.random.default_rng(0)
    shift = np.array([0.002, -0.0015, 0.0])
    seg_a, seg_b = _arc(0.0, 1.2), _arc(2.2, 3.4)
    groups = [
        (seg_a, _felt_past_ends(seg_a, shift, rng)),
        (seg_b, _felt_past_ends(seg_b, shift, rng)),
    ]
    fit = estimate_planar_offset(groups, Z)
    assert fit.rank == 2 and fit.used == 8
    assert np.linalg.norm(fit.offset - shift) < 0.0004  # within 0.4 mm of the true error
    assert fit.rms_after_m < 0.5 * fit.rms_before_m


def test_straight_cable_is_corrected_across_only():
    rng = np.random.default_rng(1)
    line = np.column_stack([np.linspace(0.3, 0.5, 40), np.zeros(40), np.full(40, 0.1)])
    shift = np.array([0.003, 0.002, 0.0])  # 3 mm along the cable, 2 mm across
    fit = estimate_planar_offset([(line, _felt_past_ends(line, shift, rng))], Z)
    assert fit.rank == 1
    assert fit.offset[1] == pytest.approx(0.002, abs=0.0004)  # across: measured
    assert abs(fit.offset[0]) < 0.0004  # along: not observable, not invented


def test_no_correction_without_evidence():
    seg = _arc(0.0, 1.2)
    far = seg[[10, 30]] + [0.0, 0.03, 0.0]  # touches nowhere near the visual curve
    assert estimate_planar_offset([(seg, far)], Z).rank == 0
    assert estimate_planar_offset([(seg, seg[[5]])], Z).rank == 0  # one point is not enough
    assert estimate_planar_offset([], Z).rank == 0


def test_implausibly_large_shift_is_refused():
    rng = np.random.default_rng(2)
    seg_a, seg_b = _arc(0.0, 1.2), _arc(2.2, 3.4)
    shift = np.array([0.0055, 0.0, 0.0])  # beyond a calibration error
    groups = [
        (seg_a, _felt_past_ends(seg_a, shift, rng)),
        (seg_b, _felt_past_ends(seg_b, shift, rng)),
    ]
    fit = estimate_planar_offset(groups, Z, max_distance_m=0.01)
    assert fit.rank == 0 and np.all(fit.offset == 0)


def test_points_match_only_their_own_segment():
    """A touch near a crossing strand is not pulled onto the other strand."""
    rng = np.random.default_rng(3)
    shift = np.array([0.0015, 0.0015, 0.0])
    seg_a, seg_b = _arc(0.0, 1.2), _arc(2.2, 3.4)
    other = np.column_stack(
        [np.full(30, seg_a[-1, 0] + 0.003), np.linspace(0.0, 0.1, 30), np.full(30, 0.1)]
    )
    groups = [
        (seg_a, _felt_past_ends(seg_a, shift, rng)),
        (seg_b, _felt_past_ends(seg_b, shift, rng)),
        (other, np.zeros((0, 3))),
    ]
    fit = estimate_planar_offset(groups, Z)
    assert np.linalg.norm(fit.offset - shift) < 0.0004


def test_a_probe_is_a_short_piece_of_the_seen_curve_and_its_felt_point_across_it():
    pairs = [
        (np.array([0.4, 0.0, 0.1]), np.array([0.401, 0.0015, 0.1]), np.array([1.0, 0.0, 0.0])),
        (np.array([0.5, 0.1, 0.1]), np.array([0.5, 0.1, 0.1]), np.array([0.0, -1.0, 0.0])),
    ]
    groups = probe_groups(pairs, half_length_m=0.005)
    assert np.allclose(groups[0][0], [[0.395, 0.0, 0.1], [0.405, 0.0, 0.1]])
    assert groups[0][1].shape == (1, 3)
    # 1.5 mm to the left of +x seen from +z; along the piece (1 mm) does not count
    assert across_offsets(groups, Z) == pytest.approx([0.0015, 0.0], abs=1e-12)
    assert across_offsets(groups, -Z) == pytest.approx([-0.0015, 0.0], abs=1e-12)
