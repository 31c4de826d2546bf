"""Curvature continuity across a gap: the ends' own circles and how far they miss."""

from __future__ import annotations

import numpy as np
import pytest

from perception.gap_curvature import arc_residuals_rad, end_shape


def _arc(radius: float, th0: float, th1: float) -> np.ndarray:
    th = np.linspace(th0, th1, 300)
    return np.column_stack([abs(radius) * np.sin(th), radius * (1.0 - np.cos(th))])


@pytest.mark.parametrize("radius", [40.0, 70.0, -70.0, 300.0])
def test_end_shape_of_an_arc_is_its_circle(radius):
    """The tip, tangent and signed curvature of an arc's end, out of either end."""
    arc = _arc(radius, -1.0, 0.0)  # ends at the origin heading +u
    point, tangent, kappa = end_shape(arc, True, 30.0, skip_px=10.0)
    assert kappa == pytest.approx(1.0 / radius, rel=1e-3)
    np.testing.assert_allclose(point, [0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(tangent, [1.0, 0.0], atol=1e-6)
    _, tangent_b, kappa_b = end_shape(arc[::-1], False, 30.0)  # the same end, reversed
    assert kappa_b == pytest.approx(kappa, rel=1e-6)
    np.testing.assert_allclose(tangent_b, tangent, atol=1e-6)


def test_end_shape_of_a_line_and_too_few_samples():
    line = np.column_stack([np.linspace(0.0, 100.0, 101), np.full(101, 5.0)])
    point, tangent, kappa = end_shape(line, False, 30.0)
    assert kappa == 0.0
    np.testing.assert_allclose(point, [0.0, 5.0], atol=1e-9)
    np.testing.assert_allclose(tangent, [-1.0, 0.0], atol=1e-9)
    assert end_shape(line[:3], True, 30.0) is None
    assert end_shape(line, True, 30.0, measured=np.zeros(101, bool)) is None


def test_two_ends_of_one_arc_continue_each_other_and_a_straight_end_does_not():
    """Residuals 0 across a gap of one arc (its chord angles are 0.35 rad each); a line
    facing the bending end head-on misses its arc by kappa * L / 2."""
    arc = _arc(70.0, -1.0, 1.7)
    a, b = arc[arc[:, 0] < 0.0], arc[(arc[:, 0] > 45.0) & (np.arange(300) > 150)]
    ea, eb = end_shape(a, True, 30.0), end_shape(b, False, 30.0)
    ra, rb = arc_residuals_rad(*ea, *eb)
    assert ra < 1e-3 and rb < 1e-3
    line = np.column_stack([np.linspace(50.0, 150.0, 101), np.zeros(101)])
    ec = end_shape(line, False, 30.0)
    rc_a, rc_c = arc_residuals_rad(*ea, *ec)
    assert rc_a == pytest.approx(np.arcsin(50.0 / 70.0 / 2.0), rel=0.02) and rc_c < 1e-3
