"""SimTactileSensor on the contact model, and the same pad over the serial emulator."""

import time

import numpy as np
import pytest

from perception.tactile import analyse_tactile_map
from robot.clock import VirtualClock
from robot.interfaces import SensorUnavailable, TactileFrame, TactileSensor
from robot.sim.contact import ContactModel, PadGeometry
from robot.sim.scene import scene_from_dict
from robot.sim.tactile import EmulatedSerialTactileSensor, SimTactileSensor
from robot.sim.world import World
from robot.suntouch import SUNTouchDriver
from robot.suntouch.emulator import SUNTouchEmulator, contact_source

PLANE_Z = 0.10
RADIUS = 0.004


@pytest.fixture(scope="module")
def contact():
    scene = scene_from_dict(
        {
            "name": "one_cable",
            "plane": {"center": [0.42, 0.0, PLANE_Z], "rpy_deg": [0, 0, 0], "size": [0.4, 0.3]},
            "cables": [
                {"name": "c", "radius": RADIUS, "control_points": [[-0.15, 0.0], [0.15, 0.0]]}
            ],
        }
    )
    return ContactModel(World.from_scene(scene), PadGeometry(), seed=1)


def frames_after_change(sensor, count: int = 10, skip: int = 2, timeout_s: float = 5.0):
    """The ``count`` frames that follow a pose change, read as they arrive.

    Call it right after the pose changed: frames stamped after the newest one so far
    are collected, the first ``skip`` dropped (a poll in flight may carry the old
    pose), and the wait ends once ``count`` more came. On a loaded machine the reader
    thread may run late; a fixed sleep then read a frame of the old pose.
    """
    newest = sensor.latest()
    t0 = newest.timestamp if isinstance(newest, TactileFrame) else -np.inf
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        frames = sensor.frames_since(t0)
        if len(frames) >= skip + count:
            return frames[skip : skip + count]
        time.sleep(0.005)
    raise AssertionError(f"fewer than {skip + count} frames in {timeout_s} s after the change")


def pad_over_cable(offset_x: float, height: float) -> np.ndarray:
    """Pad y along the cable (world x), pad x across it; the cable at pad x = offset_x."""
    T = np.eye(4)
    T[:3, :3] = [[0, 1, 0], [-1, 0, 0], [0, 0, 1]]  # pad x = -world y, pad y = world x
    T[:3, 3] = (0.42, offset_x, height)
    return T


class Descent:
    """A pad pose that descends at ``speed`` from ``start`` on the clock."""

    def __init__(self, clock, offset_x, start, speed):
        self.clock, self.offset_x, self.start, self.speed = clock, offset_x, start, speed

    def __call__(self):
        return pad_over_cable(self.offset_x, self.start - self.speed * self.clock.now())


def test_is_a_tactile_sensor_and_reads_zero_in_the_air(contact):
    clock = VirtualClock()
    sensor = SimTactileSensor(contact, lambda: pad_over_cable(0.0, 0.13), clock)
    assert isinstance(sensor, TactileSensor)
    assert isinstance(sensor.latest(), SensorUnavailable)
    with sensor:
        assert sensor.bias_ready()
        frame = sensor.latest()
        assert isinstance(frame, TactileFrame) and frame.timestamp == 0.0
        assert np.abs(frame.deformation_m).max() < 2e-5  # 2 mV noise = 4 um
        np.testing.assert_allclose(frame.volts, frame.raw_volts - sensor.bias)


def test_descending_onto_the_cable_follows_the_contact_model(contact):
    clock = VirtualClock()
    top = PLANE_Z + 2 * RADIUS
    pose = Descent(clock, 0.0, top + 0.002, 0.005)  # 5 mm/s from 2 mm above the cable
    with SimTactileSensor(contact, pose, clock) as sensor:
        clock.advance(0.8)  # 4 mm down: pressed 2 mm into the cable
        frame = sensor.latest()
        assert frame.timestamp == pytest.approx(0.8)
        true = contact.deformation(pose())
        assert true.max() > 0.001  # between two rows: both read about half the press
        # nominal calibration is 1 % off the true one, noise 2 mV = 4 um
        np.testing.assert_allclose(frame.deformation_m, true, rtol=0.04, atol=2e-5)
        a = analyse_tactile_map(frame.deformation_m, 0.004)
        assert a.decision == "cable"
        assert abs(a.centroid_pad[0]) < 0.001


def test_lazy_sampling_one_frame_per_period(contact):
    clock = VirtualClock()
    sensor = SimTactileSensor(contact, lambda: pad_over_cable(0.0, 0.12), clock, rate_hz=1000)
    sensor.connect()
    first = sensor.latest()
    assert sensor.latest() is first  # same clock time, same frame
    clock.advance(0.0004)
    assert sensor.latest() is first  # less than a period later
    clock.advance(0.0006)
    second = sensor.latest()
    assert second is not first and second.timestamp == pytest.approx(0.001)
    assert [f.timestamp for f in sensor.frames_since(0.0)] == [second.timestamp]


def test_continuous_mode_samples_every_period_in_a_stepper(contact):
    clock = VirtualClock()
    sensor = SimTactileSensor(contact, lambda: pad_over_cable(0.0, 0.12), clock, continuous=True)
    sensor.connect()
    clock.advance(0.05)
    frames = sensor.frames_since(0.0)
    assert len(frames) == 50
    np.testing.assert_allclose(np.diff([f.timestamp for f in frames]), 0.001)
    sensor.close()
    clock.advance(0.01)
    assert len(sensor.frames_since(0.0)) == 50


@pytest.mark.parametrize(
    "offset", [-0.0095, -0.005, -0.003, -0.0015, 0.0, 0.0008, 0.002, 0.0045, 0.007, 0.009]
)
def test_centroid_across_a_cable_within_a_millimetre_of_its_axis(contact, offset):
    clock = VirtualClock()
    top = PLANE_Z + 2 * RADIUS
    with SimTactileSensor(contact, lambda: pad_over_cable(offset, top + 0.01), clock) as s:
        s.pad_pose_source = lambda: pad_over_cable(offset, top - 0.002)
        clock.advance(0.001)
        a = analyse_tactile_map(s.latest().deformation_m, 0.004)
    # a cable over an end row is half off the pad: 2 mm deep it may stay under t_H
    assert a.decision == "cable" or abs(offset) > 0.008
    # pad x = -world y, so the cable axis (world y = 0) sits at pad x = offset
    assert abs(a.centroid_pad[0] - offset) < 0.001


def test_plane_press_is_a_plane(contact):
    clock = VirtualClock()
    pose = pad_over_cable(0.08, PLANE_Z + 0.01)
    with SimTactileSensor(contact, lambda: pose, clock) as s:
        pose[2, 3] = PLANE_Z - 0.002
        clock.advance(0.001)
        a = analyse_tactile_map(s.latest().deformation_m, 0.004)
    assert a.decision == "plane" and a.max_deformation_m == pytest.approx(0.002, rel=0.05)


def test_sim_and_emulated_serial_give_the_same_frames(contact):
    top = PLANE_Z + 2 * RADIUS
    state = {"pose": pad_over_cable(0.001, top + 0.01)}
    clock = VirtualClock()
    sim = SimTactileSensor(contact, lambda: state["pose"], clock, seed=3)
    emu = SUNTouchEmulator(source=contact_source(contact, lambda: state["pose"], seed=4))
    gain = contact.voltage.nominal.scale_m_per_v
    drv = SUNTouchDriver(emu.start(), gain_m_per_v=gain, glitch_threshold_v=None)
    try:
        sim.connect()
        drv.connect()
        drv.compute_bias()
        state["pose"] = pad_over_cable(0.001, top - 0.0015)
        serial_map = np.mean([f.deformation_m for f in frames_after_change(drv)], axis=0)
        clock.advance(0.001)
        sim_map = sim.latest().deformation_m
    finally:
        drv.close()
        emu.stop()
    assert sim_map.max() > 0.0008
    np.testing.assert_allclose(serial_map, sim_map, atol=3e-5)  # noise only: 2 mV = 4 um


def test_emulated_serial_backend_reads_the_contact_model_through_the_driver(contact):
    top = PLANE_Z + 2 * RADIUS
    state = {"pose": pad_over_cable(-0.002, top + 0.01)}
    sensor = EmulatedSerialTactileSensor(contact, lambda: state["pose"])
    assert isinstance(sensor, TactileSensor)
    assert isinstance(sensor.latest(), SensorUnavailable)
    with sensor:
        assert sensor.bias_ready()
        assert np.abs(sensor.latest().deformation_m).max() < 2e-5
        state["pose"] = pad_over_cable(-0.002, top - 0.002)
        frame = frames_after_change(sensor)[-1]
        true = contact.deformation(state["pose"])
        np.testing.assert_allclose(frame.deformation_m, true, rtol=0.04, atol=2e-5)
        assert analyse_tactile_map(frame.deformation_m, 0.004).decision == "cable"
        assert sensor.stats().frames > 100
    assert isinstance(sensor.latest(), SensorUnavailable)


def test_emulated_serial_over_a_chunking_adapter_reads_the_same_contact(contact):
    from robot.device import DeviceNotConnectedError

    top = PLANE_Z + 2 * RADIUS
    state = {"pose": pad_over_cable(-0.002, top + 0.01)}
    sensor = EmulatedSerialTactileSensor(
        contact, lambda: state["pose"], emulator_timing="chunked", pacing="on-answer"
    )
    with pytest.raises(DeviceNotConnectedError, match="not connected"):
        sensor.compute_bias()
    with sensor:
        assert sensor.is_connected and sensor.link.answer_bytes == 24
        assert sensor.driver.pacing == "on-answer" and sensor.emulator.timing.chunk_bytes == 8
        state["pose"] = pad_over_cable(-0.002, top - 0.002)
        frame = frames_after_change(sensor)[-1]
        np.testing.assert_allclose(
            frame.deformation_m, contact.deformation(state["pose"]), rtol=0.04, atol=2e-5
        )
        assert sensor.stats().finger_limited == 0
    assert not sensor.is_connected and sensor.link is None
