"""The default mode's visual points lie on the cable's axis wherever the camera sees it from.

The ray through the middle of a round cable's silhouette passes through its axis at any
viewing angle; the ray's point at the height of the cable's top lies r·tan α short of the
axis (toward the camera), about 1 mm for a 4 mm cable 120 mm off the camera's axis at
0.42 m. Rendered by the simulator (ray-cast cylinders), not drawn around an assumed axis.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from perception.metrics import point_to_polyline
from perception.pipeline import run_visual_pipeline
from robot.sim.ground_truth import compute_ground_truth
from robot.sim.renderer import Renderer
from robot.sim.scene import scene_from_dict
from robot.sim.world import World

RADIUS_M = 0.004


def _scene(offset_m: float):
    """One straight black cable along the world x, at y = ``offset_m`` (the plane is turned 90°)."""
    return scene_from_dict(
        {
            "name": f"straight_{offset_m:+.3f}",
            "seed": 7,
            "plane": {"center": [0.42, 0.0, 0.1], "rpy_deg": [0.0, 0.0, 90.0], "size": [0.4, 0.3]},
            "cables": [
                {
                    "name": "cable0",
                    "control_points": [[offset_m, -0.06], [offset_m, 0.0], [offset_m, 0.06]],
                    "radius": RADIUS_M,
                    "color": [22, 22, 24],
                }
            ],
            "camera": {"position": [0.42, 0.0, 0.52], "look_at": [0.42, 0.0, 0.1]},
        },
        "test",
    )


@cache
def _offsets_m(offset_m: float) -> tuple[float, float]:
    """(median distance, median signed offset away from the camera's axis) of the visual
    points from the true axis, in the plane (m)."""
    scene = _scene(offset_m)
    renderer = Renderer(World.from_scene(scene))
    pose = scene.camera.world_T_camera
    pose = pose() if callable(pose) else pose
    frame = renderer.render(pose)
    truth = compute_ground_truth(renderer, pose).cables[0].centerline
    res = run_visual_pipeline(frame.rgb, frame.depth_m, frame.K, frame.world_T_camera)
    assert len(res.cables) == 1
    pts = res.cables[0].points
    middle = pts[np.abs(pts[:, 0] - 0.42) < 0.04]  # away from the cable's two tips
    d = point_to_polyline(middle, truth)
    outward = np.sign(offset_m) * (np.median(middle[:, 1]) - np.median(truth[:, 1]))
    return float(np.median(d)), float(outward)


@pytest.mark.parametrize("offset_m", [0.12, -0.12])
def test_the_visual_points_of_an_off_centre_cable_lie_on_its_axis(offset_m):
    dist, outward = _offsets_m(offset_m)
    # r·tan α = 4 mm × 0.12 / 0.42 = 1.1 mm would be the bias of the top's height
    assert dist <= 0.0004, f"median {dist * 1e3:.2f} mm from the axis"
    assert abs(outward) <= 0.0004, f"{outward * 1e3:+.2f} mm toward/away from the camera"
