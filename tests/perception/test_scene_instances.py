"""Topology-first instances on rendered scenes: two identical black cables crossing."""

from __future__ import annotations

from perception.metrics import evaluate_reconstruction
from perception.pipeline import VisualParams, run_visual_pipeline
from robot.sim.ground_truth import compute_ground_truth
from robot.sim.renderer import Renderer
from robot.sim.scene import load_scene
from robot.sim.world import World


def _perceive(name: str, mode: str, partition: str = "topology"):
    scene = load_scene(name)
    renderer = Renderer(World.from_scene(scene))
    pose = scene.camera.world_T_camera
    pose = pose() if callable(pose) else pose
    frame, truth = renderer.render(pose), compute_ground_truth(renderer, pose)
    res = run_visual_pipeline(
        frame.rgb,
        frame.depth_m,
        frame.K,
        frame.world_T_camera,
        VisualParams(mode=mode, partition=partition),
    )
    m = evaluate_reconstruction(
        [c.spline.samples for c in res.cables],
        [c.centerline for c in truth.cables],
        [c.hidden for c in truth.cables],
        [c.endpoints for c in truth.cables],
    )
    return res, m


def test_two_identical_black_cables_crossing_are_two_cables():
    """No colour tells them apart: the topology does (2 curves, true ends, every mm)."""
    res, m = _perceive("twins", "default")
    assert len(res.cables) == 2 and m["topology_ok"]
    assert m["completeness"] >= 0.98 and m["centerline_mean_m"] <= 0.0015


def test_tangle_three_cables_of_three_colours():
    """Three cables touching at shallow crossings: the blended seams between red and
    blue are not traced as a fourth, black cable (3 curves, topology right)."""
    res, m = _perceive("tangle", "default", partition="colour")
    assert len(res.cables) == 3 and m["topology_ok"]
    assert m["completeness"] >= 0.93 and m["centerline_mean_m"] <= 0.0012
