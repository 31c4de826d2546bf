"""Topology-first instances on rendered scenes: two identical black cables crossing."""

from __future__ import annotations

import numpy as np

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


def test_one_colour_cluster_of_two_cables_becomes_one_cluster_per_cable():
    """The tree fits one spline per cluster: two identical black cables (one colour
    cluster) must come out of ``find_clusters`` as two clusters, each traced into the
    one cable it holds (within a cable radius of that cable's true centreline)."""
    res, _ = _perceive("twins", "default", partition="colour")
    assert len(res.clusters.masks) == 2
    per_cluster = [[c for c in res.cables if c.cluster == i] for i in range(2)]
    assert [len(cs) for cs in per_cluster] == [1, 1]
    scene = load_scene("twins")
    renderer = Renderer(World.from_scene(scene))
    pose = scene.camera.world_T_camera
    truth = compute_ground_truth(renderer, pose() if callable(pose) else pose)
    matched = set()
    for (cable,) in per_cluster:
        d = [
            np.median(np.linalg.norm(cable.points[:, None] - t.centerline[None], axis=2).min(1))
            for t in truth.cables
        ]
        matched.add(int(np.argmin(d)))
        assert min(d) <= 0.0015
    assert matched == {0, 1}


def test_a_cluster_of_one_cable_is_not_split():
    """cs1_occluded: one cable crossing itself under an occluder stays one cluster."""
    res, m = _perceive("cs1_occluded", "default", partition="colour")
    assert len(res.clusters.masks) == 1 and len(res.cables) == 1 and m["topology_ok"]
