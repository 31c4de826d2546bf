"""Issue 13, "50 cables reported as 'no cable found'": many cables side by side.

Fifty parallel cables 5.6 mm apart cover the plane so densely that RANSAC's
plane (3 mm threshold) straddled the support and the cable tops (2 mm cables)
or lay on the cable tops (2.5 mm cables, more cable than support in view):
nothing stood out from it and the pipeline said "no cable found". The support
is now the layer under the cables; cables with a gap between them are all
found, and touching ones are reported as what they look like (one region wider
than any cable) instead of "no cable found".
"""

from __future__ import annotations

from functools import cache

import numpy as np

from perception.pipeline import NO_CABLE, VisualParams, run_visual_pipeline
from perception.segmenters import segment
from robot.sim.renderer import CLASS_CABLE, CLASS_PLANE, Renderer
from robot.sim.scene import scene_from_dict
from robot.sim.world import World

PALETTE = [(22, 22, 24), (30, 70, 170), (175, 35, 30), (230, 230, 225), (40, 140, 60)]


def parallel_cables(n: int, radius: float, pitch: float) -> dict:
    """``n`` straight 30 cm cables along the plane's x, ``pitch`` apart across it."""
    cables = []
    for i in range(n):
        v = round(-pitch * (n - 1) / 2 + pitch * i, 5)
        cables.append(
            {
                "name": f"cable{i}",
                "radius": radius,
                "color": list(PALETTE[i % len(PALETTE)]),
                "control_points": [[-0.15, v], [0.0, v], [0.15, v]],
            }
        )
    return {"name": f"parallel_{n}", "cables": cables}


@cache
def rendered(n: int, radius: float, pitch: float):
    world = World.from_scene(scene_from_dict(parallel_cables(n, radius, pitch)))
    renderer = Renderer(world)
    return renderer.render(world.scene.camera.world_T_camera)


def test_fifty_cables_with_a_gap_between_them_are_all_found():
    frame = rendered(50, 0.002, 0.0056)
    res = run_visual_pipeline(
        frame.rgb, frame.depth_m, frame.K, frame.world_T_camera, VisualParams()
    )
    assert res.message == ""
    assert len(res.cables) == 50
    lengths = [
        float(np.linalg.norm(np.diff(c.spline.samples, axis=0), axis=1).sum()) for c in res.cables
    ]
    assert np.median(lengths) > 0.28 and min(lengths) > 0.25  # each one whole, 30 cm
    # the plane's yaw of 90 deg puts its x (along the cables) on world y: across is world x
    across = np.sort([float(np.median(c.spline.samples[:, 0])) for c in res.cables])
    assert np.allclose(np.diff(across), 0.0056, atol=0.0015)  # one per cable, none doubled


def test_support_under_cables_covering_more_than_it_is_the_plane_not_the_cable_tops():
    frame = rendered(50, 0.0025, 0.0056)  # touching: 5 mm cables 5.6 mm apart
    seg = segment(frame.rgb, frame.depth_m, frame.K)
    height = seg.extra["height_m"]
    plane_px = frame.classes == CLASS_PLANE
    assert abs(float(np.nanmedian(height[plane_px]))) < 0.001
    assert float(np.nanmedian(height[frame.classes == CLASS_CABLE])) > 0.004
    res = run_visual_pipeline(
        frame.rgb, frame.depth_m, frame.K, frame.world_T_camera, VisualParams(), plane=None
    )
    assert res.message != NO_CABLE
    assert "taken for obstacles" in res.message and "side by side" in res.message


def test_the_obstacle_note_speaks_only_when_obstacles_outweigh_the_cables():
    from perception.segmentation import SegmentationResult

    def result(cable_px: int, removed_px: int) -> SegmentationResult:
        mask = np.zeros((100, 100), bool)
        mask.flat[:cable_px] = True
        extra = {"obstacle_px": removed_px, "obstacle_width_px": 76.3}
        return SegmentationResult(np.zeros_like(mask), mask, extra=extra)

    assert result(500, 1000).obstacle_note() == ""  # a sheet over a cable: not the story
    assert result(500, 0).obstacle_note() == ""
    note = result(500, 1001).obstacle_note()
    assert note.startswith("1001 px standing out from the support") and "(76 px)" in note
    assert "side by side" in result(0, 10).obstacle_note()
    assert SegmentationResult(np.zeros((4, 4), bool), np.zeros((4, 4), bool)).obstacle_note() == ""
