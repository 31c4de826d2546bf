"""Tactile-map processing on maps whose answer is known."""

import numpy as np
import pytest

from perception.tactile import (
    T_H_DEFAULT,
    analyse_tactile_map,
    classify,
    contact_centroid,
    hessian_components,
    hessian_norms,
    indicator,
    is_touch,
    taxel_positions,
)

PITCH = 0.004
XS, YS = taxel_positions(6, 2, PITCH)
X, Y = np.meshgrid(XS, YS, indexing="ij")


def ridge(x0, depth, sigma=0.0025, angle=0.0):
    """A cable-like Gaussian ridge along y through x0 (tilted by ``angle``)."""
    u = (X - x0) * np.cos(angle) - Y * np.sin(angle)
    return depth * np.exp(-0.5 * (u / sigma) ** 2)


def test_positions_follow_the_pad_frame_convention():
    np.testing.assert_allclose(XS, [-0.01, -0.006, -0.002, 0.002, 0.006, 0.01])
    np.testing.assert_allclose(YS, [-0.002, 0.002])
    with pytest.raises(ValueError, match="pitch_m"):
        taxel_positions(6, 2, 0.0)


def test_flat_and_tilted_planes_have_zero_indicator():
    assert indicator(np.full((6, 2), 0.001)) == pytest.approx(0.0, abs=1e-15)
    tilted = 0.001 + 0.05 * X - 0.03 * Y  # a pad 3 deg off the support
    assert indicator(tilted) == pytest.approx(0.0, abs=1e-15)


def test_quadratic_map_gives_its_second_derivative_in_taxel_units():
    i = np.arange(6)[:, None] * np.ones((1, 2))
    T = 1e-4 * i**2  # T_xx = 2e-4 m per taxel^2 everywhere, ends included
    txx, txy, tyy = hessian_components(T)
    np.testing.assert_allclose(txx, 2e-4)
    np.testing.assert_allclose(txy, 0.0, atol=1e-18)
    np.testing.assert_allclose(tyy, 0.0)
    assert indicator(T) == pytest.approx(2e-4 * np.sqrt(12))


def test_twist_map_gives_the_cross_derivative():
    i = np.arange(6)[:, None]
    j = np.arange(2)[None, :]
    T = 3e-4 * i * j  # T_xy = 3e-4, T_xx = 0
    txx, txy, _ = hessian_components(T)
    np.testing.assert_allclose(txx, 0.0, atol=1e-18)
    np.testing.assert_allclose(txy, 3e-4)
    np.testing.assert_allclose(hessian_norms(T), np.sqrt(2) * 3e-4)


def test_three_columns_use_the_second_difference_along_y_too():
    j = np.arange(3)[None, :] * np.ones((6, 1))
    assert hessian_components(1e-4 * j**2)[2] == pytest.approx(np.full((6, 3), 2e-4))


def test_cable_ridge_exceeds_t_h_and_noisy_plane_stays_below():
    rng = np.random.default_rng(0)
    plane = [0.001 + rng.normal(0, 2e-5, (6, 2)) for _ in range(200)]
    cable = [ridge(rng.uniform(-0.006, 0.006), rng.uniform(0.0008, 0.002)) for _ in range(200)]
    assert max(indicator(T) for T in plane) < 0.5 * T_H_DEFAULT  # noise gain ~10 sigma
    assert min(indicator(T) for T in cable) > T_H_DEFAULT
    assert {classify(T) for T in plane} == {"plane"}
    assert {classify(T) for T in cable} == {"cable"}


def test_touch_needs_the_threshold_and_classify_says_none_without():
    assert not is_touch(np.full((6, 2), 1.5e-4))
    assert is_touch(ridge(XS[2], 2.5e-4))  # on a taxel: 0.25 mm there
    assert classify(np.full((6, 2), 1e-4)) == "none"


def test_centroid_of_a_symmetric_ridge_is_its_axis():
    for x0 in XS[1:-1]:
        c = contact_centroid(ridge(x0, 0.001), PITCH)
        assert c[0] == pytest.approx(x0, abs=1e-5)
        assert c[1] == pytest.approx(0.0, abs=1e-12)
        assert c[2] == 0.0


def test_centroid_of_a_parabolic_ridge_is_exact_between_taxels():
    for x0 in np.linspace(-0.006, 0.006, 13):
        T = np.maximum(0.0, 0.003 - (X - x0) ** 2 / (2 * 0.008))  # r = 8 mm, 3 mm deep
        assert contact_centroid(T, PITCH, "parabola")[0] == pytest.approx(x0, abs=1e-4)
        assert contact_centroid(T, PITCH)[0] == pytest.approx(x0, abs=5e-4)  # Gaussian fit


def test_gaussian_fit_places_a_ridge_over_the_end_row():
    for x0 in (0.0095, 0.011, -0.0105):
        T = 0.0002 + ridge(x0, 0.0015, sigma=0.003)
        assert abs(contact_centroid(T, PITCH)[0] - x0) < 5e-4
        assert abs(contact_centroid(T, PITCH, "weighted")[0] - x0) > 1e-3  # pulled inward
    with pytest.raises(ValueError, match="centroid method must be"):
        contact_centroid(ridge(0.0, 0.001), PITCH, "median")


def test_centroid_within_a_millimetre_of_a_gaussian_ridge_axis_above_a_plane():
    for x0 in np.linspace(-0.008, 0.008, 33):
        T = 0.0004 + ridge(x0, 0.001, sigma=0.003)  # the pad also presses the plane
        assert abs(contact_centroid(T, PITCH)[0] - x0) < 0.001


def test_centroid_y_follows_an_uneven_press():
    T = np.zeros((6, 2))
    T[2:4, 1] = 0.001
    assert contact_centroid(T, PITCH)[1] == pytest.approx(YS[1])


def test_analysis_bundles_everything():
    a = analyse_tactile_map(ridge(0.001, 0.0015), PITCH)
    assert a.touched and a.decision == "cable" and a.indicator > T_H_DEFAULT
    assert a.centroid_pad.shape == (3,) and a.hessian_norms.shape == (6, 2)
    assert a.max_deformation_m == pytest.approx(ridge(0.001, 0.0015).max())
    flat = analyse_tactile_map(np.full((6, 2), 0.001), PITCH)
    assert flat.decision == "plane" and np.allclose(flat.centroid_pad, 0.0)
    air = analyse_tactile_map(np.zeros((6, 2)), PITCH)
    assert air.decision == "none" and air.centroid_pad is None


def test_bad_maps_are_named():
    with pytest.raises(ValueError, match=r"shape \(12,\)"):
        indicator(np.zeros(12))
    with pytest.raises(ValueError, match=r"shape \(2, 2\)"):
        indicator(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        indicator(np.full((6, 2), np.nan))
    with pytest.raises(ValueError, match="uniform"):
        contact_centroid(np.zeros((6, 2)), PITCH)
