"""Skeleton tracing through crossings (mBEST style) and B-spline fitting."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from perception.skeleton import radius_px, skeletonize
from perception.skeleton_graph import trace_skeleton
from perception.spline import estimate_noise, fit_bspline


def _hermite(p0, d0, p1, d1, n, scale):
    t = np.linspace(0, 1, n)[:, None]
    return (
        (2 * t**3 - 3 * t**2 + 1) * p0
        + (t**3 - 2 * t**2 + t) * d0 * scale
        + (-2 * t**3 + 3 * t**2) * p1
        + (t**3 - t**2) * d1 * scale
    )


def self_crossing_curve(angle_deg: float) -> np.ndarray:
    """Pixel curve entering a crossing at (640, 360), looping, and leaving it at
    ``angle_deg`` to where it came in."""
    a = np.deg2rad(angle_deg)
    c = np.array([640.0, 360.0])
    d1 = np.array([np.cos(-a / 2), np.sin(-a / 2)])
    d2 = np.array([np.cos(a / 2), np.sin(a / 2)])
    seg1 = np.linspace(c - 400 * d1, c + 250 * d1, 400)
    loop = _hermite(seg1[-1], d1, c + 250 * d2, -d2, 300, 600)
    seg2 = np.linspace(c + 250 * d2, c - 400 * d2, 400)
    return np.vstack([seg1, loop[1:-1], seg2])


def draw(curves: list[np.ndarray], width_px: int = 12) -> np.ndarray:
    img = np.zeros((720, 1280), np.uint8)
    for c in curves:
        cv2.polylines(
            img,
            [np.round(c * 16).astype(np.int32).reshape(-1, 1, 2)],
            False,
            255,
            width_px,
            lineType=cv2.LINE_AA,
            shift=4,
        )
    return img > 127


@pytest.mark.parametrize("angle", [90, 45, 25, 15])
def test_self_crossing_stays_one_chain_with_its_two_true_ends(angle):
    curve = self_crossing_curve(angle)
    mask = draw([curve])
    skel = skeletonize(mask)
    trace = trace_skeleton(skel, radius_px(mask, skel))
    assert len(trace.chains) == 1
    chain = trace.chains[0]
    ends = chain[[0, -1]]
    true = curve[[0, -1]]
    d = min(
        np.linalg.norm(ends - true, axis=1).max(), np.linalg.norm(ends[::-1] - true, axis=1).max()
    )
    assert d < 10.0  # px; the drawn line's round caps reach a half-width (6 px) beyond
    err, _ = cKDTree(curve).query(chain[~trace.bridged[0]])  # skeleton samples
    assert err.mean() < 1.0 and err.max() < 3.0
    assert trace.bridged[0].any() and trace.crossings.shape[0] == 1


def test_two_cables_crossing_give_two_chains():
    t = np.linspace(0, 1, 500)[:, None]
    a = np.hstack([200 + 800 * t, 360 + 0 * t])
    b = np.hstack([300 + 600 * t, 100 + 520 * t])
    mask = draw([a, b])
    skel = skeletonize(mask)
    trace = trace_skeleton(skel, radius_px(mask, skel))
    assert len(trace.chains) == 2
    for chain, bridged in zip(trace.chains, trace.bridged, strict=True):
        chain = chain[~bridged]
        da, _ = cKDTree(a).query(chain)
        db, _ = cKDTree(b).query(chain)
        assert min(da.max(), db.max()) < 3.0  # each chain is one of the two lines


def test_spurs_are_pruned():
    t = np.linspace(0, 1, 500)[:, None]
    a = np.hstack([200 + 800 * t, 360 + 0 * t])
    spur = np.array([[600.0, 360.0], [606.0, 372.0]])
    mask = draw([a, spur])
    skel = skeletonize(mask)
    trace = trace_skeleton(skel, radius_px(mask, skel))
    assert len(trace.chains) == 1
    assert np.abs(trace.chains[0][:, 1] - 360).max() < 2.5


def test_a_short_stub_whose_skeleton_forks_at_both_ends_is_one_chain():
    # 10 mm of a 6 mm cable seen beyond a box (random_1012): a 24 x 13 px blob whose
    # skeleton forks at both ends, every branch shorter than a spur; it was dropped
    mask = np.zeros((100, 100), np.uint8)
    corners = cv2.boxPoints(((50.0, 50.0), (24.0, 13.0), 30.0))  # (u, v), 30 degrees
    cv2.fillPoly(mask, [np.round(corners).astype(np.int32)], 1)
    skel = skeletonize(mask > 0)
    r = radius_px(mask > 0, skel)
    trace = trace_skeleton(skel, r)
    assert len(trace.chains) == 1
    (chain,) = trace.chains
    axis = np.array([np.cos(np.deg2rad(30.0)), np.sin(np.deg2rad(30.0))])
    along = (chain - 50.0) @ axis
    across = (chain - 50.0) @ np.array([-axis[1], axis[0]])
    assert np.abs(across).max() < 3.0  # along the blob's axis
    assert along.min() < -8 and along.max() > 8  # near tip to tip (24 px)


def test_a_y_of_spurs_keeps_its_longest_path():
    # three short strokes from one point: every branch is a spur, the piece is one
    # short stretch of cable, not nothing
    c = np.array([300.0, 300.0])
    arms = [c + np.outer(np.linspace(0, 1, 20), d) for d in ([16, 0], [-9, -9], [-9, 9])]
    mask = draw(arms, width_px=3)
    skel = skeletonize(mask)
    trace = trace_skeleton(skel, 4.0)
    assert len(trace.chains) == 1
    (chain,) = trace.chains  # the longest path: out along the long arm and a short one
    assert chain[:, 0].max() >= 314 and chain[:, 0].min() <= 293


def test_empty_skeleton_gives_no_chain():
    assert trace_skeleton(np.zeros((50, 50), bool)).chains == []


def test_bspline_smooths_noise_and_samples_every_millimetre():
    rng = np.random.default_rng(3)
    th = np.linspace(0, np.pi, 80)
    arc = np.column_stack([0.1 * np.cos(th), 0.1 * np.sin(th), np.zeros_like(th)])
    noisy = arc + rng.normal(0, 0.0008, arc.shape) * [1, 1, 0]
    assert 0.0005 < estimate_noise(noisy) < 0.0012
    spl = fit_bspline(noisy)
    r = np.linalg.norm(spl.samples[:, :2], axis=1)
    assert np.abs(r - 0.1).mean() < 0.0005  # better than the 0.8 mm point noise
    steps = np.linalg.norm(np.diff(spl.samples, axis=0), axis=1)
    assert 0.0008 < steps.mean() < 0.0012
    assert spl.length_m == pytest.approx(np.pi * 0.1, rel=0.03)
    assert spl.degree == 3 and spl.coefficients.shape[1] == 3
    np.testing.assert_allclose(spl.evaluate([0.0])[0], spl.samples[0], atol=1e-12)


def test_bspline_with_a_floor_never_dips_into_the_support():
    # wherever the fitted curve passes under the floor (here points that sink 1 mm
    # into the support), it is raised onto it; elsewhere it is the same curve
    from perception.spline import Floor

    x = np.arange(0.0, 0.2, 0.005)
    pts = np.column_stack([x, np.zeros_like(x), 0.002 + 0.003 * np.sin(40 * x)])
    free = fit_bspline(pts)
    assert free.samples[:, 2].min() < 0.0
    floor = Floor(np.zeros(3), np.array([0.0, 0, 1]), 0.0015)
    spl = fit_bspline(pts, floor=floor)
    assert spl.samples[:, 2].min() == pytest.approx(0.0015)
    above = free.samples[:, 2] >= 0.0015
    np.testing.assert_allclose(spl.samples[above], free.samples[above])  # the rest as fitted
    u = np.linspace(*spl.u_range, 50)
    assert spl.evaluate(u)[:, 2].min() >= 0.0015 - 1e-12
    assert spl.to_dict()["floor"] == {"point": [0, 0, 0], "normal": [0, 0, 1], "height_m": 0.0015}
    assert Floor.from_dict(spl.to_dict()["floor"]).height_m == 0.0015
    assert "floor" not in free.to_dict()


def test_bspline_degree_drops_for_few_points_and_fails_clearly_for_one():
    spl = fit_bspline(np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0.01, 0]]))
    assert spl.degree == 2
    with pytest.raises(ValueError, match="at least 2 distinct"):
        fit_bspline(np.array([[0.0, 0, 0], [0.0, 0, 0]]))
