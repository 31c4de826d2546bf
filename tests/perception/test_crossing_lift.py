"""The default mode lifts the pass of a cable that lies over another (crossing_lift)."""

from __future__ import annotations

import numpy as np

from perception.deprojection import MAX_LIFT_RADII, crossing_lift
from perception.mask_distance import MaskDistance
from perception.pipeline import StageCloud, VisualParams, image_to_point_cloud, plane_projection
from perception.plane import Plane
from perception.skeleton_graph import SkeletonTrace

R = 0.003  # cable radius
H = 0.5  # camera height over the plane


PLANE = Plane(np.zeros(3), np.array([0.0, 0, 1]))


def frame_with(
    raised: list[tuple[int, int]], under_m: float = 2 * R, u: np.ndarray | None = None
) -> tuple[tuple, np.ndarray]:
    """(depth_m, K, camera_pose) of a camera H above a cable along row 240, and its chain
    (columns ``u``, 100-300 by default); ``raised``: column ranges where it lies over a
    cable ``under_m`` thick."""
    K = np.array([[900.0, 0, 320], [0, 900.0, 240], [0, 0, 1]])
    pose = np.array([[0.0, -1, 0, 0], [-1, 0, 0, 0], [0, 0, -1, H], [0, 0, 0, 1]])
    depth = np.full((480, 640), H, dtype=np.float32)
    u = np.arange(100, 301) if u is None else u
    depth[240, u] = H - 2 * R  # the cable's top
    for a, b in raised:
        depth[240, a:b] = H - 2 * R - under_m  # its top where it lies over another cable
    chain = np.column_stack([u, np.full(len(u), 240)])
    return (depth, K, pose), chain


def test_a_long_raised_stretch_is_lifted_a_short_one_or_an_end_is_not():
    f, chain = frame_with([(180, 240), (120, 128), (290, 301)])
    lift = crossing_lift(chain, *f, PLANE, R)
    u = chain[:, 0]
    assert np.allclose(lift[(u >= 190) & (u < 230)], 2 * R, atol=1e-4)  # over the crossing
    assert np.all(lift[u < 170] == 0)  # the pass under a crossing: too short to be on top
    assert np.all(lift[u >= 250] == 0)  # a raised end (a connector) is left alone


def test_no_lift_on_a_flat_cable():
    f, chain = frame_with([])
    assert np.all(crossing_lift(chain, *f, PLANE, R) == 0)


def test_a_thick_cable_over_a_thin_one_is_lifted_by_the_thin_ones_diameter():
    # a 3 mm cable over a 1.2 mm one: raised by 2.4 mm, less than its own radius
    f, chain = frame_with([(180, 240)], under_m=2.4e-3)
    lift = crossing_lift(chain, *f, PLANE, R)
    u = chain[:, 0]
    assert np.allclose(lift[(u >= 190) & (u < 230)], 2.4e-3, atol=1e-4)
    assert np.all(lift[(u < 170) | (u >= 250)] == 0)


def test_a_thin_cable_over_a_thick_one_is_lifted_by_the_thick_ones_diameter():
    # 3 mm over 5.1 mm: 10.2 mm = 3.4 r, more than the cable's own diameter
    f, chain = frame_with([(180, 240)], under_m=10.2e-3)
    lift = crossing_lift(chain, *f, PLANE, R)
    u = chain[:, 0]
    assert np.allclose(lift[(u >= 190) & (u < 230)], 10.2e-3, atol=1e-4)
    # and never more than MAX_LIFT_RADII radii, whatever the depth says
    f, chain = frame_with([(180, 240)], under_m=30e-3)
    assert crossing_lift(chain, *f, PLANE, R).max() == MAX_LIFT_RADII * R


def test_a_short_chain_mostly_over_a_crossing_is_lifted():
    # 81 pixels of chain, 60 of them over the other cable: the chain's median height is
    # the raised one, the cable's top (2 r) is the usual height
    f, chain = frame_with([(110, 170)], u=np.arange(100, 181))
    lift = crossing_lift(chain, *f, PLANE, R)
    u = chain[:, 0]
    assert np.allclose(lift[(u >= 120) & (u < 160)], 2 * R, atol=1e-4)
    assert np.all(lift[u < 105] == 0)


def _mask(chain: np.ndarray, half_px: float, wider_from_u: int | None = None) -> MaskDistance:
    """The cable's mask along ``chain`` (row 240), ``half_px`` either side; from column
    ``wider_from_u`` on, 1.6 times as wide (a connector)."""
    mask = np.zeros((480, 640), dtype=bool)
    for u in chain[:, 0]:
        half = half_px * (1.6 if wider_from_u is not None and u >= wider_from_u else 1.0)
        mask[int(240 - half) : int(240 + half) + 1, u] = True
    return MaskDistance(mask)


def test_a_chain_end_lying_over_a_cable_is_lifted_a_connector_is_not():
    # the last 60 pixels (33 mm) raised by a diameter: a tip lying on another cable...
    f, chain = frame_with([(241, 301)])
    half_px = R * 900.0 / H  # the cable's half-width in the image, 5.4 px
    u = chain[:, 0]
    lift = crossing_lift(chain, *f, PLANE, R, widths=_mask(chain, half_px))
    assert np.allclose(lift[(u >= 250) & (u < 295)], 2 * R, atol=1e-4)
    assert np.all(lift[u < 230] == 0)
    # ... unless the mask is wider there (a connector), or there is no mask to tell
    wide = _mask(chain, half_px, wider_from_u=241)
    assert np.all(crossing_lift(chain, *f, PLANE, R, widths=wide) == 0)
    assert np.all(crossing_lift(chain, *f, PLANE, R) == 0)


def test_a_raised_chain_end_a_diameter_long_is_lifted_a_shorter_one_is_not():
    # a chain's end lies short of the cable's tip: the raised end of a tip lying on
    # another cable may be shorter than the 4 radii a pass over a cable needs inside it
    half_px = R * 900.0 / H
    f, chain = frame_with([(283, 301)])  # the last 18 pixels, 10 mm (3.3 r)
    lift = crossing_lift(chain, *f, PLANE, R, widths=_mask(chain, half_px))
    assert np.allclose(lift[chain[:, 0] >= 288], 2 * R, atol=1e-4)
    assert np.all(lift[chain[:, 0] < 275] == 0)
    f, chain = frame_with([(293, 301)])  # the last 8 pixels, 4.4 mm (1.5 r): too short
    assert np.all(crossing_lift(chain, *f, PLANE, R, widths=_mask(chain, half_px)) == 0)
    # inside the chain, 10 mm raised is an under-pass's reading: left alone
    f, chain = frame_with([(200, 218)])
    assert np.all(crossing_lift(chain, *f, PLANE, R, widths=_mask(chain, half_px)) == 0)


def test_the_axis_keeps_a_lift_above_the_diameter():
    # chain tops 2 r + lift over the plane: the axis one radius under the top, the lift
    # kept up to MAX_LIFT_RADII radii
    lifts = np.array([0.0, 2 * R, 3.4 * R, 6 * R])
    top = np.column_stack([np.arange(4) * 0.01, np.zeros(4), 2 * R + lifts])
    out = plane_projection(StageCloud.of_chains([top]), PLANE, R, VisualParams())
    assert np.allclose(out.points[:, 2], R + np.minimum(lifts, MAX_LIFT_RADII * R))


def test_a_short_chain_is_measured_along_the_plane_not_up_its_lift():
    # 12 mm of chain whose far end reads 10 mm high (a box's edge behind a stub): 16 mm
    # of 3-D arc, but a 12 mm stub, shorter than min_chain_length_m (15 mm), is dropped
    x = np.linspace(0.0, 0.012, 7)
    top = np.column_stack([x, np.zeros(7), 2 * R + np.r_[0, 0, 0, 0, 0.004, 0.008, 0.010]])
    p = VisualParams()
    assert p.min_chain_length_m == 0.015
    assert plane_projection(StageCloud.of_chains([top]), PLANE, R, p).chains == ()
    longer = top * [1.5, 1, 1]  # 18 mm along the plane: kept, its lift with it
    (out,) = plane_projection(StageCloud.of_chains([longer]), PLANE, R, p).chains
    assert np.allclose(out[:, 2], R + np.minimum(longer[:, 2] - 2 * R, MAX_LIFT_RADII * R))


def test_a_thick_cable_follows_a_thin_one_up_over_its_crossings():
    """random_1011: a 4.7 mm black cable passes three times over a 3.1 mm green one.
    Raised by 6.2 mm, it read more than its own radius above its usual height over
    only 20 mm of a 36 mm pass, too short to be a pass over a cable: the model lay
    flat, 4-6 mm under the cable there (the pass 8 mm from the black cable's tip is
    raised over 20 mm in all)."""

    from scipy.spatial import cKDTree

    from perception.pipeline import run_visual_pipeline
    from robot.sim.random_scene import generate
    from robot.sim.renderer import Renderer
    from robot.sim.world import World

    scene = generate(1011)
    world = World.from_scene(scene)
    pose = scene.camera.world_T_camera
    pose = pose() if callable(pose) else pose
    frame = Renderer(world).render(pose)
    res = run_visual_pipeline(frame.rgb, frame.depth_m, frame.K, frame.world_T_camera)
    black, green = world.cables[1], world.cables[0]
    assert (black.radius, green.radius) == (0.0047, 0.0031)
    truth = np.asarray(black.centerline)
    raised = np.flatnonzero(truth[:, 2] > truth[:, 2].min() + 2 * green.radius - 1e-3)
    passes = np.split(raised, np.flatnonzero(np.diff(raised) > 1) + 1)
    assert len(passes) == 3

    def along(points: np.ndarray) -> np.ndarray:  # the model, every 1 mm or closer
        t = np.linspace(0, 1, 6)[:, None, None]
        return (points[:-1][None] * (1 - t) + points[1:][None] * t).reshape(-1, 3)

    models = [along(c.points) for c in res.cables]
    near = [cKDTree(m[:, :2]).query(truth[:, :2]) for m in models]
    k = int(np.argmax([np.sum(d < 1.5e-3) for d, _ in near]))
    d, i = near[k]
    seen = d < 1.5e-3
    right = seen & (np.abs(truth[:, 2] - models[k][i, 2]) < 2.5e-3)
    assert all(right[p].sum() == seen[p].sum() > 0 for p in passes)  # each pass followed
    assert right.sum() / seen.sum() >= 0.98  # 0.75 before


def test_a_chain_lying_wholly_on_another_cable_is_lifted_by_the_cables_own_width():
    # a cable (5.4 px half-width) along row 240, columns 100-300, whose second chain
    # (columns 340-400, 33 mm) lies on another cable: raised by a diameter where the
    # depth reads, its first 14 pixels in glare (no depth, a thinner mask). That chain
    # has no rest with a width of its own to compare with: the cable's half-width
    # along both chains tells it from a connector
    u1, u2 = np.arange(100, 301), np.arange(340, 401)
    f, first = frame_with([], u=np.r_[u1, u2])
    depth = f[0]
    depth[240, 354:401] = H - 4 * R  # the top of the part on the other cable
    depth[240, 340:354] = 0.0  # glare: no depth
    mask = np.zeros((480, 640), dtype=bool)
    mask[235:246, 100:301] = True
    mask[235:246, 354:401] = True
    mask[239:242, 340:354] = True  # the glare's washed-out edge: a thinner mask
    chains = [first[: len(u1)].astype(float), first[len(u1) :].astype(float)]
    trace = SkeletonTrace(chains, [np.zeros(len(c), bool) for c in chains])
    cloud = image_to_point_cloud(mask, trace, depth, *f[1:], PLANE, R, VisualParams(), mask)
    flat, raised = cloud.chains
    assert np.allclose(flat[:, 2], 2 * R, atol=2e-4)  # the top, 2 r above the support
    on_other = raised[14:-4]  # where the depth reads the raised top (window ends aside)
    assert np.allclose(on_other[:, 2], 4 * R, atol=2e-4)
    # without the cable's width the chain's own glare end was the reference: no lift
    w = MaskDistance(mask)
    assert np.all(crossing_lift(chains[1], *f, PLANE, R, widths=w) == 0)
    # a connector, 1.6 times as wide as the cable, is still left alone
    wide = mask.copy()
    wide[231:250, 354:401] = True
    cloud = image_to_point_cloud(wide, trace, depth, *f[1:], PLANE, R, VisualParams(), wide)
    assert np.allclose(cloud.chains[1][:, 2], 2 * R, atol=2e-4)
