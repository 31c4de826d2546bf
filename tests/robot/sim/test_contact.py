"""Tactile contact model: deformation maps against plane, cables and occluders; voltages."""

from __future__ import annotations

import numpy as np
import pytest

from robot.sim.contact import ADC_V_REF, ContactModel, PadGeometry, VoltageModel
from robot.sim.scene import load_scene, scene_from_dict
from robot.sim.world import World


def _pad_pose(world: World, origin: np.ndarray, y_dir: np.ndarray) -> np.ndarray:
    """Pad flat on the plane (z = plane normal), y along ``y_dir``, at ``origin``."""
    n = world.plane_normal
    y = y_dir - (y_dir @ n) * n
    y /= np.linalg.norm(y)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = np.cross(y, n), y, n, origin
    return T


def _across_cable(world: World, cable: int, sample: int, press: float, x_offset: float = 0.0):
    """Pad with its y axis along the cable at ``sample``, pressed ``press`` into its top."""
    c = world.cables[cable]
    tangent = c.centerline[sample + 1] - c.centerline[sample - 1]
    top = c.centerline[sample] + c.radius * world.plane_normal
    T = _pad_pose(world, top - press * world.plane_normal, tangent)
    T[:3, 3] -= x_offset * T[:3, 0]  # the cable then sits at pad x = +x_offset
    return T


@pytest.mark.parametrize("name", ["cs2_clear", "cs1_clear"])
def test_bare_plane_pressed_1mm_gives_a_uniform_map(name):
    world = World.from_scene(load_scene(name))
    model = ContactModel(world)
    origin = world.from_plane(np.array([[0.14, -0.11, -0.001]]))[0]  # far from the cable
    T = _pad_pose(world, origin, world.world_T_plane[:3, 0])
    m = model.deformation(T)
    assert m.shape == (6, 2)
    assert np.allclose(m, 0.001, atol=2e-6)


def test_cable_across_the_pad_gives_a_ridge_along_the_6_taxel_side(cs2_world):
    model = ContactModel(cs2_world)
    row2_x = (2 - 2.5) * 0.004
    m = model.deformation(_across_cable(cs2_world, 1, 150, press=0.0015, x_offset=row2_x))
    peak = m.max()
    assert 0.0005 < peak < 0.003
    assert np.all(np.argmax(m, axis=0) == 2)  # the row nearest the cable, in both columns
    assert m[2, 0] == pytest.approx(m[2, 1], rel=0.05)
    # falls off on both sides of the ridge, to nothing at the far rows
    assert m[1].max() < 0.5 * peak and m[3].max() < 0.5 * peak
    assert m[5].max() < 1e-6 and m[0].max() < 0.05 * peak


def test_ridge_centroid_follows_the_cable(cs2_world):
    model = ContactModel(cs2_world)
    x = (np.arange(6) - 2.5) * 0.004
    for offset in (-0.004, 0.0, 0.002, 0.006):
        m = model.deformation(_across_cable(cs2_world, 1, 200, press=0.0015, x_offset=offset))
        centroid = (m.sum(axis=1) @ x) / m.sum()
        assert centroid == pytest.approx(offset, abs=0.0012)


def test_pad_in_the_air_reads_nothing(cs2_world):
    model = ContactModel(cs2_world)
    T = _across_cable(cs2_world, 0, 100, press=-0.002)  # 2 mm above the cable's top
    assert np.all(model.deformation(T) == 0.0)
    T[:3, 3] += 0.3 * cs2_world.plane_normal  # far above everything
    assert np.all(model.deformation(T) == 0.0)


def test_deformation_saturates_at_the_elastomer_thickness(cs2_world):
    model = ContactModel(cs2_world, PadGeometry(elastomer_thickness=0.002))
    origin = cs2_world.from_plane(np.array([[0.14, -0.11, -0.005]]))[0]
    m = model.deformation(_pad_pose(cs2_world, origin, np.array([0.0, 1.0, 0.0])))
    assert np.allclose(m, 0.002)


def test_feels_through_a_see_through_sheet():
    # long_gap: a cloth sheet over the middle of the cable
    world = World.from_scene(load_scene("long_gap"))
    assert world.occluders[0].see_through
    c = world.cables[0]
    mid = int(np.argmin(np.abs(c.plane_uvw[:, 0])))  # under the sheet
    m = ContactModel(world).deformation(_across_cable(world, 0, mid, press=0.0015))
    assert m.max() > 0.0005
    assert m[2:4].mean() > 5 * m[[0, 5]].mean()  # a ridge, as without the sheet


def test_solid_block_is_felt_and_blocks_the_cable_beneath():
    data = load_scene("cs2_occluded").model_dump(mode="json")
    world = World.from_scene(scene_from_dict(data))
    block = next(o for o in world.occluders if o.name == "block")
    assert not block.see_through
    top = block.world_T_box[:3, 3] + block.size[2] / 2 * world.plane_normal
    T = _pad_pose(world, top - 0.001 * world.plane_normal, block.world_T_box[:3, 1])
    m = ContactModel(world).deformation(T)
    assert np.allclose(m, 0.001, atol=1e-5)  # the flat top of the block, not the cable
    # the same block declared see-through: the pad at that height is in the air
    data["occluders"][1]["see_through"] = True
    ghost = World.from_scene(scene_from_dict(data))
    assert np.all(ContactModel(ghost).deformation(T) == 0.0)


def test_bad_pose_and_bad_geometry_are_named(cs2_world):
    with pytest.raises(ValueError, match="world_T_pad"):
        ContactModel(cs2_world).deformation(np.eye(3))
    with pytest.raises(ValueError, match="pitch"):
        PadGeometry(pitch=0.0)


def test_volts_stay_in_adc_range_and_the_nominal_map_inverts_them():
    vm = VoltageModel.sample(seed=3)
    assert np.all((vm.true.v_rest >= 2.0) & (vm.true.v_rest <= 2.5))
    spread = vm.true.gain_v_per_m.std() / vm.true.gain_v_per_m.mean()
    assert 0.005 < spread < 0.08  # a few % per taxel
    rng = np.random.default_rng(0)
    d = np.linspace(0.0, 0.003, 12).reshape(6, 2)
    v = vm.volts(d, rng)
    assert np.all((v > 0.0) & (v < ADC_V_REF))
    counts = v / ADC_V_REF * 4096
    assert np.allclose(counts, np.rint(counts))  # 12-bit quantised
    bias = vm.volts(np.zeros((6, 2)))
    recovered = vm.nominal.deformation(v - bias)
    assert np.abs(recovered - d).max() < 0.03 * 0.003 + 2e-5  # nominal error + noise
    assert not np.allclose(vm.nominal.gain_v_per_m, vm.true.gain_v_per_m)
    assert np.array_equal(VoltageModel.sample(seed=3).true.v_rest, vm.true.v_rest)


def test_told_calibration_matches_the_configuration_schema():
    vm = VoltageModel.sample(seed=1)
    told = vm.told_calibration()
    assert len(told["gain_m_per_V"]) == 12 and told["offset_m"] == 0.0
    assert np.allclose(told["gain_m_per_V"], 0.002, rtol=0.15)  # ~ 1 / (500 V/m)
    # the chain the drivers run: d = gain * (bias - volts) + offset recovers the deformation
    d = np.full((6, 2), 0.001)
    bias, v = vm.volts(np.zeros((6, 2))), vm.volts(d)
    gain = np.asarray(told["gain_m_per_V"]).reshape(6, 2)
    assert np.allclose(gain * (bias - v) + told["offset_m"], d, rtol=0.05, atol=2e-6)


def test_shortcuts_give_the_very_numbers_of_the_full_computation(cs2_world, monkeypatch):
    """The kept last map and the provably-clear zero map are bit-identical to the full sum.

    Poses descend onto a cable and onto the bare plane in 0.1 mm steps from 3 mm
    above to 2 mm into it (so both sides of first contact), tilted up to 20 degrees,
    each asked for twice (the second answer is the kept map); then from 30 mm above
    (where no neighbour search is needed) down to the cable.
    """
    rng = np.random.default_rng(5)
    poses = []
    for k in range(12):
        base = _across_cable(cs2_world, 1, 60 + 15 * k, press=0.0, x_offset=0.002 * (k % 3))
        if k % 4 == 3:  # the bare plane, far from the cable
            base[:3, 3] = cs2_world.from_plane(np.array([[0.14, -0.11, 0.0]]))[0]
        tilt = rng.normal(size=3)
        tilt *= np.radians(20 * (k % 2)) / np.linalg.norm(tilt)
        c, s, ax = np.cos(np.linalg.norm(tilt)), np.sin(np.linalg.norm(tilt)), tilt
        ax = ax / max(np.linalg.norm(ax), 1e-12)
        K = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
        base[:3, :3] = (np.eye(3) + s * K + (1 - c) * K @ K) @ base[:3, :3]
        for depth in (*np.arange(-0.003, 0.002, 0.0001), *np.arange(-0.03, -0.003, 0.002)):
            T = base.copy()
            T[:3, 3] -= depth * cs2_world.plane_normal
            poses.append(T)
    fast = ContactModel(cs2_world)
    got = [(fast.deformation(T), fast.deformation(T)) for T in poses]
    full = ContactModel(cs2_world)
    for proof in ("_clear_of_plane", "_high_above_spheres", "_clear_of_spheres"):
        monkeypatch.setattr(full, proof, lambda *a: False)
    zeros = touched = 0
    for T, (first, again) in zip(poses, got, strict=True):
        full._last = (None, np.zeros(0))  # no kept map
        want = full.deformation(T)
        assert first.tobytes() == want.tobytes() and again.tobytes() == want.tobytes()
        zeros += not want.any()
        touched += bool(want.any())
    assert zeros > 100 and touched > 100  # both sides of first contact were checked
