"""Scene files: schema validation, built-in scenes, world geometry (crossings, sampling)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from robot.sim.scene import SceneError, list_scenes, load_scene, save_scene, scene_from_dict
from robot.sim.world import World

BUILT_IN = ["cs1_clear", "cs1_occluded", "cs2_clear", "cs2_occluded", "long_gap", "tangle"]


def _minimal() -> dict:
    return {
        "name": "t",
        "cables": [{"name": "c", "radius": 0.004, "control_points": [[-0.1, 0.0], [0.1, 0.0]]}],
    }


def test_built_in_scenes_are_listed():
    assert set(BUILT_IN) <= set(list_scenes())


@pytest.mark.parametrize("name", BUILT_IN)
def test_built_in_scene_validates_and_cables_fit_the_image(name):
    scene = load_scene(name)
    world = World.from_scene(scene)
    cam = scene.camera
    T = cam.world_T_camera
    for cable in world.cables:
        assert 0.25 <= cable.length <= 0.45, f"{name}/{cable.name}: {cable.length:.3f} m"
        spacing = np.linalg.norm(np.diff(cable.centerline, axis=0), axis=1)
        assert spacing.max() <= 0.001 + 1e-9
        # every cable point projects inside the image with a 20 px margin
        pc = (cable.centerline - T[:3, 3]) @ T[:3, :3]
        u = cam.fx * pc[:, 0] / pc[:, 2] + cam.cx
        v = cam.fy * pc[:, 1] / pc[:, 2] + cam.cy
        assert u.min() > 20 and u.max() < cam.width - 20, name
        assert v.min() > 20 and v.max() < cam.height - 20, name


def test_cs1_is_inclined_20_degrees_and_crosses_itself_once():
    world = World.from_scene(load_scene("cs1_clear"))
    tilt = np.degrees(np.arccos(world.plane_normal @ [0, 0, 1]))
    assert tilt == pytest.approx(20.0, abs=1e-6)
    assert len(world.crossings) == 1
    x = world.crossings[0]
    assert x.upper == x.lower == 0 and x.upper_sample > x.lower_sample


def test_crossing_is_lifted_without_interpenetration():
    world = World.from_scene(load_scene("tangle"))
    assert len(world.crossings) >= 3
    for x in world.crossings:
        up, lo = world.cables[x.upper], world.cables[x.lower]
        # the upper cable rests on the lower one: closest centres r1 + r2 apart near the crossing
        a = up.centerline[max(0, x.upper_sample - 60) : x.upper_sample + 60]
        b = lo.centerline[max(0, x.lower_sample - 60) : x.lower_sample + 60]
        d = np.linalg.norm(a[:, None] - b[None], axis=2).min()
        assert d == pytest.approx(up.radius + lo.radius, abs=3e-4)
        assert up.plane_uvw[x.upper_sample, 2] > up.radius + 0.8 * 2 * lo.radius
        # nowhere do two different pieces penetrate each other by more than 0.1 mm
        gap = np.linalg.norm(up.centerline[:, None] - lo.centerline[None], axis=2)
        if x.upper == x.lower:
            s = up.arc_length
            gap[np.abs(s[:, None] - s[None]) < 0.05] = np.inf
        assert gap.min() >= up.radius + lo.radius - 1e-4
    # farther than a bump's reach (6 cm) from every crossing, cables lie on the plane
    far_total = 0
    for cable in world.cables:
        near = np.zeros(len(cable.centerline), bool)
        for x in world.crossings:
            if x.upper == cable.index:
                s0 = cable.arc_length[x.upper_sample]
                near |= np.abs(cable.arc_length - s0) < 0.065
        far_total += (~near).sum()
        assert np.allclose(cable.plane_uvw[~near, 2], cable.radius)
    assert far_total > 300


def test_crossing_lift_is_smooth():
    world = World.from_scene(load_scene("cs1_clear"))
    w = world.cables[0].plane_uvw[:, 2]
    slope = np.diff(w) / 0.001
    assert np.abs(slope).max() < 0.6  # no steps: a gentle bump, not a jump


def test_save_and_load_round_trip(tmp_path: Path):
    scene = load_scene("cs2_occluded")
    path = tmp_path / "s.yaml"
    save_scene(scene, path)
    assert load_scene(path) == scene


def test_unknown_key_is_named(tmp_path: Path):
    data = _minimal()
    data["cables"][0]["radiuss"] = 0.004
    with pytest.raises(SceneError, match=r"cables\.0\.radiuss"):
        scene_from_dict(data)


def test_out_of_range_radius_is_named():
    data = _minimal()
    data["cables"][0]["radius"] = 0.02
    with pytest.raises(SceneError, match=r"cables\.0\.radius"):
        scene_from_dict(data)


def test_cable_outside_plane_is_named():
    data = _minimal()
    data["cables"][0]["control_points"] = [[-0.1, 0.0], [0.3, 0.0]]
    with pytest.raises(SceneError, match=r"cables\.0\.control_points\.1"):
        scene_from_dict(data)


def test_bad_file_names_the_file(tmp_path: Path):
    path = tmp_path / "bad.yaml"
    data = _minimal()
    data["occluders"] = [{"name": "o", "kind": "cube", "center": [0, 0], "size": [0.1, 0.1, 0.1]}]
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(SceneError, match=r"bad\.yaml: occluders\.0\.kind"):
        load_scene(path)


def test_unknown_scene_lists_the_built_ins():
    with pytest.raises(SceneError, match="cs1_clear"):
        load_scene("no_such_scene")


def test_camera_pose_looks_down_with_image_up_along_x():
    scene = load_scene("cs2_clear")
    T = scene.camera.world_T_camera
    assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3))
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
    assert np.allclose(T[:3, 2], [0, 0, -1])  # optical axis down
    assert np.allclose(-T[:3, 1], [1, 0, 0])  # image up = away from the robot


def test_spline_leaving_the_plane_is_named():
    data = _minimal()
    # control points inside, but the interpolating spline swings out past v = 0.15
    data["cables"][0]["control_points"] = [[-0.1, 0.1], [0.1, 0.145], [0.12, 0.0]]
    with pytest.raises(SceneError, match=r"cables\.0\.control_points: the interpolated"):
        World.from_scene(scene_from_dict(data))
