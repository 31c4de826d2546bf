"""perception.pad_mount: the mount offset from presses on one point, and the peg in a cloud."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from perception.pad_mount import PadMountError, locate_peg, solve_pad_offset

NORMAL = np.array([0.0, 0.0, 1.0])


def _presses(e: np.ndarray, f: np.ndarray, yaws_deg, rng, aim_error: np.ndarray):
    """Told pad poses (z along the normal) yawed about the aim, each pressed until the true
    pad's face (the told one moved by e) is at f; where the true pad feels f."""
    poses, centroids = [], []
    aim = f + aim_error
    for yaw in yaws_deg:
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("z", yaw, degrees=True).as_matrix()
        T[:3, 3] = aim + [*rng.normal(0, 1e-4, 2), -e[2]]
        true_origin = T[:3, :3] @ e + T[:3, 3]
        c = T[:3, :3].T @ (f - true_origin)  # the point in the (true) pad frame
        assert abs(c[2]) < 1e-12  # on the face
        poses.append(T)
        centroids.append(c[:2])
    return np.array(poses), np.array(centroids)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_offset_and_point_are_recovered_apart_from_the_aim_error(seed: int) -> None:
    rng = np.random.default_rng(seed)
    e = np.array([*rng.uniform(-1e-3, 1e-3, 2), 0.4e-3])
    f = np.array([0.32, 0.1, 0.11])
    aim_error = np.array([*rng.uniform(-2e-3, 2e-3, 2), 0.0])  # the camera's: 2 mm off
    P, c = _presses(e, f, (0, 90, 180, 270), rng, aim_error)
    fit = solve_pad_offset(P, c, e[2])
    assert np.allclose(fit.offset_pad, e, atol=1e-9)
    assert np.allclose(fit.point_world, f, atol=1e-9)
    assert fit.rms_m < 1e-9
    assert np.degrees(fit.yaw_span_rad) == pytest.approx(180.0)


def test_centroid_noise_averages_down() -> None:
    rng = np.random.default_rng(3)
    e = np.array([0.6e-3, -0.3e-3, 0.0])
    f = np.array([0.3, 0.0, 0.1])
    P, c = _presses(e, f, np.arange(0, 360, 45), rng, np.zeros(3))
    c = c + rng.normal(0, 50e-6, c.shape)  # 50 um per centroid
    fit = solve_pad_offset(P, c, 0.0)
    assert np.linalg.norm(fit.offset_pad - e) < 40e-6
    assert 20e-6 < fit.rms_m < 100e-6  # the residual shows the noise


def test_one_yaw_cannot_tell_the_mount_from_the_point() -> None:
    rng = np.random.default_rng(4)
    P, c = _presses(np.zeros(3), np.zeros(3), (0, 10, 20, 30), rng, np.zeros(3))
    with pytest.raises(PadMountError, match="span 30 degrees"):
        solve_pad_offset(P, c, 0.0)
    with pytest.raises(PadMountError, match="at least 3 presses"):
        solve_pad_offset(P[:2], c[:2], 0.0)
    with pytest.raises(PadMountError, match="centroids must be"):
        solve_pad_offset(P, c[:, :1], 0.0)
    bad = c.copy()
    bad[1, 0] = np.nan
    with pytest.raises(PadMountError, match="finite"):
        solve_pad_offset(P, bad, 0.0)
    tilted = P.copy()
    tilted[2, :3, :3] = tilted[2, :3, :3] @ Rotation.from_euler("x", 5, degrees=True).as_matrix()
    with pytest.raises(PadMountError, match="z axes differ"):
        solve_pad_offset(tilted, c, 0.0)


def _cloud(rng, pegs, cable=True):
    """A plane z = 0.1 with depth noise, ``pegs`` (xy) pins 12 mm tall with 6 mm tops, and
    a cable 8 mm tall."""
    xy = rng.uniform(-0.1, 0.1, (40000, 2)) + [0.3, 0.0]
    pts = [np.column_stack([xy, 0.1 + rng.normal(0, 5e-4, len(xy))])]
    for p in pegs:
        r = 0.003 * np.sqrt(rng.uniform(0, 1, 150))
        a = rng.uniform(0, 2 * np.pi, 150)
        top = np.column_stack([p[0] + r * np.cos(a), p[1] + r * np.sin(a)])
        pts.append(np.column_stack([top, 0.112 + rng.normal(0, 5e-4, 150)]))
    if cable:
        s = rng.uniform(-0.08, 0.08, 2000)
        pts.append(
            np.column_stack(
                [0.35 + rng.normal(0, 0.002, 2000), s, 0.108 + rng.normal(0, 5e-4, 2000)]
            )
        )
    return np.vstack(pts)


def test_the_peg_is_the_one_blob_of_its_size_at_its_height() -> None:
    rng = np.random.default_rng(5)
    peg = np.array([0.27, 0.04])
    seen = locate_peg(_cloud(rng, [peg]), [0, 0, 0.1], NORMAL, 0.012, (0.006, 0.006))
    assert np.linalg.norm(seen.top_center[:2] - peg) < 3e-4
    assert seen.top_center[2] == pytest.approx(0.112, abs=3e-4)
    assert seen.points > 100


def test_no_peg_or_two_pegs_is_refused_with_what_was_found() -> None:
    rng = np.random.default_rng(6)
    with pytest.raises(PadMountError, match="0 blobs"):
        locate_peg(_cloud(rng, [[0.25, 0.0]]), [0, 0, 0.1], NORMAL, 0.012, (0.015, 0.015))
    with pytest.raises(PadMountError, match="2 blobs"):
        locate_peg(
            _cloud(rng, [[0.25, 0.0], [0.25, 0.05]]), [0, 0, 0.1], NORMAL, 0.012, (0.006, 0.006)
        )
    with pytest.raises(PadMountError, match="does not see the peg"):
        locate_peg(_cloud(rng, [], cable=False), [0, 0, 0.1], NORMAL, 0.012, (0.006, 0.006))


def test_a_cable_seen_through_a_tilted_plane_is_not_taken_for_the_peg() -> None:
    """The told camera's plane is 0.3 degrees off: 0.15 m away, a cable 8 mm tall reads
    9 mm; broken by dropouts into pieces of about the peg's size, it still is not the peg."""
    rng = np.random.default_rng(7)
    pieces = []
    for x in (0.45, 0.47, 0.49):  # 6 x 4 mm pieces of a cable's top at 9 mm
        xy = rng.uniform([x, 0.13], [x + 0.006, 0.134], (60, 2))
        pieces.append(np.column_stack([xy, 0.109 + rng.normal(0, 3e-4, 60)]))
    cloud = np.vstack([_cloud(rng, [[0.32, 0.1]], cable=False), *pieces])
    seen = locate_peg(cloud, [0, 0, 0.1], NORMAL, 0.012, (0.006, 0.006))
    assert np.linalg.norm(seen.top_center[:2] - [0.32, 0.1]) < 3e-4
