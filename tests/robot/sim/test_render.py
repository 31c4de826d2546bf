"""RGB-D renderer: geometry, per-pixel ground truth, the depth sensor model, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from robot.sim.renderer import (
    CLASS_BACKGROUND,
    CLASS_CABLE,
    CLASS_OCCLUDER,
    CLASS_PLANE,
    Renderer,
)
from robot.sim.scene import list_scenes, load_scene, scene_from_dict
from robot.sim.world import World


def _flat_scene(**noise) -> dict:
    return {
        "name": "flat",
        "seed": 5,
        "plane": {"center": [0.42, 0.0, 0.10], "rpy_deg": [0, 0, 90], "size": [0.40, 0.30]},
        "cables": [
            {"name": "c", "radius": 0.004, "control_points": [[-0.18, -0.13], [-0.10, -0.13]]}
        ],
        "camera": {"position": [0.42, 0.0, 0.60], "look_at": [0.42, 0.0, 0.10]},
        "noise": noise,
    }


@pytest.mark.parametrize("name", list_scenes())
def test_every_built_in_scene_renders(name):
    scene = load_scene(name)
    world = World.from_scene(scene)
    out = Renderer(world).render(scene.camera.world_T_camera)
    assert out.rgb.shape == (720, 1280, 3) and out.rgb.dtype == np.uint8
    assert out.depth_m.shape == (720, 1280) and out.depth_m.dtype == np.float32
    # every cable is seen, and most of its pixels carry a depth reading
    for cable in world.cables:
        pix = out.instances == cable.index + 1
        assert pix.sum() > 500, f"{name}: cable {cable.name} has {pix.sum()} px"
        assert np.all(out.classes[pix] == CLASS_CABLE)
        assert (out.depth_m[pix] > 0).mean() > 0.5
    plane = out.classes == CLASS_PLANE
    assert plane.mean() > 0.3
    assert (out.depth_m[plane] > 0).mean() > 0.95
    if world.occluders:
        assert (out.classes == CLASS_OCCLUDER).sum() > 1000


def test_depth_is_the_true_range_along_the_optical_axis(cs1_occluded_renderer):
    r = cs1_occluded_renderer
    T = r.world.scene.camera.world_T_camera
    out = r.render(T)
    # centre pixel of the plane slab: compare with the analytic ray-plane intersection
    n, p0 = r.world.plane_normal, r.world.plane_point
    v, u = 600, 1000
    if out.classes[v, u] != CLASS_PLANE:
        pytest.skip("sample pixel not on the plane")
    d_cam = np.array([(u - r.K[0, 2]) / r.K[0, 0], (v - r.K[1, 2]) / r.K[1, 1], 1.0])
    d = T[:3, :3] @ d_cam
    z_true = n @ (p0 - T[:3, 3]) / (n @ d)
    assert out.depth_m[v, u] == pytest.approx(z_true, abs=0.004)  # within 4 sigma + 1 mm step


def test_depth_noise_matches_the_stereo_model():
    scene = scene_from_dict(_flat_scene(depth_quantize_mm=False, dark_dropout=0.0))
    r = Renderer(World.from_scene(scene))
    T = scene.camera.world_T_camera
    out = r.render(T)
    z_true = r.cast(r.rays(T))["t_hit"]
    plane = (out.classes == CLASS_PLANE) & (out.depth_m > 0)
    z = z_true[plane]
    nz = scene.noise
    sigma = z**2 * nz.depth_sigma_d_px / (nz.depth_focal_px * nz.depth_baseline_m)
    residual = (out.depth_m[plane] - z) / sigma
    assert plane.sum() > 100_000
    assert abs(np.mean(out.depth_m[plane] - z)) < 1e-4  # unbiased
    assert np.std(residual) == pytest.approx(1.0, rel=0.2)
    # and in millimetres at the plane's range (0.50 m): 0.94 mm
    assert np.std(out.depth_m[plane] - z) == pytest.approx(0.5**2 * 0.08 / (424 * 0.05), rel=0.2)


def test_depth_quantised_to_millimetres_by_default():
    scene = scene_from_dict(_flat_scene())
    out = Renderer(World.from_scene(scene)).render(scene.camera.world_T_camera)
    mm = out.depth_m[out.depth_m > 0] * 1000
    assert np.allclose(mm, np.rint(mm), atol=1e-3)


def test_dropout_at_depth_discontinuities_and_glare():
    scene = load_scene("cs2_occluded")
    world = World.from_scene(scene)
    r = Renderer(world)
    T = scene.camera.world_T_camera
    out = r.render(T)
    # the 3 cm block's outline is a > 8 mm depth jump: readings drop out there
    block_gid = next(i for i, o in enumerate(r.objects) if o.kind == "occluder" and o.index == 1)
    block = r.cast(r.rays(T))["geometry_ids"] == block_gid
    rim = block & ~np.roll(block, 1, axis=1)
    assert rim.sum() > 20 and (out.depth_m[rim] == 0).mean() > 0.9
    # glare: washed out towards the plane colour and no depth
    assert out.glare.sum() > 100
    assert np.all(out.depth_m[out.glare] == 0)
    assert np.all(out.classes[out.glare] == CLASS_CABLE)
    black = (out.instances == 1) & ~out.glare & (out.depth_m > 0)
    assert out.rgb[out.glare].mean() > out.rgb[black].mean() + 80
    # black cables are still mostly visible in depth
    assert (out.depth_m[(out.instances == 1) & ~out.glare] > 0).mean() > 0.7


@pytest.mark.parametrize(("tilt_deg", "dropped"), [(80.0, True), (65.0, False)])
def test_grazing_angles_drop_out(tilt_deg, dropped):
    data = _flat_scene(depth_quantize_mm=False, dark_dropout=0.0)
    data["plane"]["rpy_deg"] = [tilt_deg, 0, 90]
    scene = scene_from_dict(data)
    out = Renderer(World.from_scene(scene)).render(scene.camera.world_T_camera)
    centre = out.depth_m[350:370, 635:655]  # the optical axis meets the plane centre
    assert np.all(out.classes[350:370, 635:655] == CLASS_PLANE)
    assert np.all(centre == 0) if dropped else np.all(centre > 0)


def test_render_is_deterministic_per_seed():
    scene = load_scene("cs1_clear")
    world = World.from_scene(scene)
    T = scene.camera.world_T_camera
    a = Renderer(world).render(T)
    b = Renderer(world).render(T)
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth_m, b.depth_m)
    c = Renderer(world, seed=scene.seed + 1).render(T)
    assert not np.array_equal(a.rgb, c.rgb)
    assert np.array_equal(a.classes, c.classes)
    # successive frames of one renderer differ in noise only
    r = Renderer(world)
    f1, f2 = r.render(T), r.render(T)
    assert not np.array_equal(f1.depth_m, f2.depth_m)
    assert np.abs(f1.rgb.astype(int) - f2.rgb.astype(int)).mean() < 5


def test_background_and_bad_pose():
    scene = load_scene("cs2_clear")
    r = Renderer(
        World.from_scene(scene),
        width=320,
        height=180,
        K=np.array([[227.5, 0, 161.25], [0, 227.5, 90.0], [0, 0, 1]]),
    )
    out = r.render(scene.camera.world_T_camera)
    assert out.rgb.shape == (180, 320, 3)
    assert (out.classes == CLASS_BACKGROUND).any()  # the table around the plane
    with pytest.raises(ValueError, match="world_T_camera"):
        r.render(np.eye(3))


def test_plane_texture_is_fixed_to_the_plane():
    """The same plane point has the same colour seen from two camera poses."""
    scene = load_scene("cs2_clear")
    world = World.from_scene(scene)
    r = Renderer(world)
    T1 = scene.camera.world_T_camera
    T2 = T1.copy()
    T2[:3, 3] += [0.03, -0.04, 0.02]
    a, b = r.render(T1), r.render(T2)
    points = world.from_plane(np.array([[u, v, 0.0] for u in (-0.1, 0.05) for v in (0.0, 0.12)]))
    diffs = []
    for p in points:
        pix = []
        for T in (T1, T2):
            pc = (p - T[:3, 3]) @ T[:3, :3]
            pix.append(np.rint(r.K[:2, :2] @ (pc[:2] / pc[2]) + r.K[:2, 2]).astype(int))
        ca = a.rgb[pix[0][1] - 1 : pix[0][1] + 2, pix[0][0] - 1 : pix[0][0] + 2].mean((0, 1))
        cb = b.rgb[pix[1][1] - 1 : pix[1][1] + 2, pix[1][0] - 1 : pix[1][0] + 2].mean((0, 1))
        assert a.classes[pix[0][1], pix[0][0]] == CLASS_PLANE
        diffs.append(np.abs(ca - cb).max())
    assert max(diffs) < 4.0  # noise only (sigma 2 / 3 after averaging 9 px)
    # and the texture does vary across the plane
    assert np.ptp(a.rgb[a.classes == CLASS_PLANE][:, 0]) > 15


def test_stereo_shadow_left_of_a_near_object():
    """The second imager sits b to the right: no depth in a band left of the 3 cm block
    as wide as its disparity step, f b (1/z_top - 1/z_plane), and none on its right."""
    scene = load_scene("cs2_occluded")
    world = World.from_scene(scene)
    r = Renderer(world)
    T = scene.camera.world_T_camera
    out = r.render(T)
    hit = r.cast(r.rays(T))
    gid = next(i for i, o in enumerate(r.objects) if o.kind == "occluder" and o.index == 1)
    block = hit["geometry_ids"] == gid
    z_top = float(np.median(hit["t_hit"][block]))
    z_plane = float(np.median(hit["t_hit"][(out.classes == CLASS_PLANE)]))
    band = r.K[0, 0] * scene.noise.depth_baseline_m * (1 / z_top - 1 / z_plane)
    widths_left, widths_right = [], []
    rows = np.nonzero(block.any(axis=1))[0]
    for v in rows[len(rows) // 3 : 2 * len(rows) // 3 : 5]:
        cols = np.nonzero(block[v])[0]
        left = out.depth_m[v, cols.min() - 30 : cols.min()][::-1]
        right = out.depth_m[v, cols.max() + 1 : cols.max() + 31]
        widths_left.append(int(np.argmax(left > 0)))
        widths_right.append(int(np.argmax(right > 0)))
    assert np.median(widths_left) == pytest.approx(band, abs=2.5)
    assert np.median(widths_right) <= 2  # the discontinuity band only


def test_smaller_image_scales_the_intrinsics():
    scene = load_scene("cs2_clear")
    world = World.from_scene(scene)
    full = Renderer(world)
    half = Renderer(world, width=640, height=360)
    assert half.K[0, 0] == pytest.approx(455.0) and half.K[1, 1] == pytest.approx(455.0)
    # the same world point lands on the same relative image position
    p = world.cables[0].centerline[100]
    T = scene.camera.world_T_camera
    pc = (p - T[:3, 3]) @ T[:3, :3]
    uv_full = full.K[:2, :2] @ (pc[:2] / pc[2]) + full.K[:2, 2]
    uv_half = half.K[:2, :2] @ (pc[:2] / pc[2]) + half.K[:2, 2]
    assert np.allclose((uv_full + 0.5) / 2, uv_half + 0.5)
    out = half.render(T)
    v, u = np.rint(uv_half).astype(int)[::-1]
    assert out.instances[v, u] == 1
