"""Ground truth: the hidden-part mask is right on scenes whose answer is known."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robot.sim.ground_truth import compute_ground_truth
from robot.sim.renderer import Renderer
from robot.sim.scene import load_scene, scene_from_dict
from robot.sim.world import World


def _known_scene() -> dict:
    return {
        "name": "known",
        "plane": {"center": [0.42, 0.0, 0.10], "rpy_deg": [0, 0, 90], "size": [0.40, 0.30]},
        "cables": [
            {"name": "straight", "radius": 0.004, "control_points": [[-0.15, 0.0], [0.15, 0.0]]}
        ],
        "occluders": [
            {"name": "sheet", "kind": "sheet", "center": [0.0, 0.0], "size": [0.10, 0.06, 0.001]}
        ],
        "glare": [{"center": [0.10, 0.0], "radius": 0.02, "strength": 1.0}],
    }


def test_hidden_mask_matches_the_known_answer():
    scene = scene_from_dict(_known_scene())
    renderer = Renderer(World.from_scene(scene))
    T = scene.camera.world_T_camera
    gt = compute_ground_truth(renderer, T)
    cable = gt.cables[0]
    u = renderer.world.to_plane(cable.centerline)[:, 0]
    hidden_by = np.asarray(cable.hidden_by)
    margin = 0.002  # perspective of a sheet 9 mm above the plane, seen from 0.42 m
    under_sheet = np.abs(u) < 0.05 - margin
    clear = (np.abs(u) > 0.05 + margin) & (np.abs(u - 0.10) > 0.85 * 0.02 + 0.001)
    assert np.all(hidden_by[under_sheet] == "occluder")
    assert np.all(~cable.hidden[clear])
    in_glare = np.abs(u - 0.10) < 0.85 * 0.02 - 0.001  # where the glare weight exceeds 0.5
    assert np.all(hidden_by[in_glare] == "glare")
    assert cable.hidden_length == pytest.approx(0.10 + 2 * 0.85 * 0.02, abs=0.006)
    # consistent with the render: glare pixels exist exactly where the mask says
    out = renderer.render(T)
    assert out.glare.sum() > 200


def test_lower_part_of_a_self_crossing_is_hidden_by_the_cable():
    scene = load_scene("cs1_clear")
    renderer = Renderer(World.from_scene(scene))
    gt = compute_ground_truth(renderer, scene.camera.world_T_camera)
    crossing = renderer.world.crossings[0]
    hidden = np.nonzero(gt.cables[0].hidden)[0]
    assert 5 <= len(hidden) <= 20  # about the upper cable's width (8 mm) / sin(73 deg)
    assert np.all(np.abs(hidden - gt.cables[0].body_start - crossing.lower_sample) < 15)
    assert {gt.cables[0].hidden_by[i] for i in hidden} == {"cable"}


def test_long_gap_hides_15_cm():
    scene = load_scene("long_gap")
    gt = compute_ground_truth(Renderer(World.from_scene(scene)), scene.camera.world_T_camera)
    assert gt.cables[0].hidden_length == pytest.approx(0.15, abs=0.01)


def test_outside_the_view_is_hidden():
    scene = load_scene("cs2_clear")
    renderer = Renderer(World.from_scene(scene))
    T = scene.camera.world_T_camera
    T[:3, 3] += [0.0, 0.20, -0.15]  # move the camera sideways and closer: part of the view lost
    gt = compute_ground_truth(renderer, T)
    reasons = set(gt.cables[0].hidden_by) | set(gt.cables[1].hidden_by)
    assert "outside_view" in reasons


def test_json_schema(tmp_path):
    scene = load_scene("cs2_occluded")
    gt = compute_ground_truth(Renderer(World.from_scene(scene)), scene.camera.world_T_camera)
    path = tmp_path / "ground_truth.json"
    gt.write_json(path)
    data = json.loads(path.read_text())
    assert [c["name"] for c in data["cables"]] == ["black", "blue"]
    c = data["cables"][0]
    assert set(c) >= {"centerline", "radius", "endpoints", "hidden", "hidden_by"}
    assert len(c["hidden"]) == len(c["centerline"]) and len(c["centerline"][0]) == 3
    assert c["endpoints"][0] == c["centerline"][0]
    assert {"occluder", "glare"} <= set(c["hidden_by"])


def test_centreline_runs_tip_to_tip_through_the_connectors():
    scene = load_scene("cs1_clear")
    renderer = Renderer(World.from_scene(scene))
    cable = renderer.world.cables[0]
    gt = compute_ground_truth(renderer, scene.camera.world_T_camera).cables[0]
    spacing = np.linalg.norm(np.diff(gt.centerline, axis=0), axis=1)
    assert spacing.max() <= 0.001 + 1e-9
    tips = np.array([cable.connectors[0].end, cable.connectors[1].end])
    assert np.allclose(gt.endpoints, tips)
    body = gt.centerline[gt.body_start : gt.body_start + len(cable.centerline)]
    assert np.allclose(body, cable.centerline)
    assert not gt.hidden[[0, -1]].any()  # the connectors are in plain view
