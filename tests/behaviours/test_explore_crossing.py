"""The default policy's crossing_step / probe_shift geometry (a self-crossing under a cloth)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from behaviours.backends import ExplorationParams
from behaviours.policy import DefaultPolicy
from behaviours.state import CableWork, EndpointTask, ExplorationState
from perception import exploration as geo
from perception import walk
from perception.plane import Plane

Z = np.array([0.0, 0.0, 1.0])
PLANE = Plane(point=np.zeros(3), normal=Z)


def _state(history: list[list[float]]) -> ExplorationState:
    cable = CableWork(index=0, radius_m=0.004)
    h = np.asarray(history, dtype=float)
    task = EndpointTask(cable=cable, index=1, point=h[-1], previous_point=h[-2], history=h)
    R = geo.orientation_from(Z, h[-2], h[-1])
    sched = geo.RotationSchedule(math.radians(15), math.radians(60))
    sched.reset(R)
    return ExplorationState(
        task=task,
        plane=PLANE,
        schedule=sched,
        R_d=R,
        last_point=h[-1].copy(),
        history=[q.copy() for q in h],
    )


def test_column_balance_tells_a_cable_along_the_pad_from_a_corner_clip():
    along = np.zeros((6, 2))
    along[2:4, :] = 1e-3  # the cable under both columns (along the pad's y)
    corner = np.zeros((6, 2))
    corner[5, 1] = 1e-3  # one taxel at the pad's edge: a corner clip
    assert walk.column_balance(along) == 1.0
    assert walk.column_balance(corner) < 0.1
    assert walk.column_balance(None) == 1.0
    assert walk.column_balance(np.zeros((6, 2))) == 1.0  # no contact: nothing to judge


def test_a_walk_counts_as_felt_only_with_a_point_it_did_not_step_over():
    st = _state([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])
    assert not st.felt_any
    st.added.append(np.array([0.02, 0.0, 0.0]))
    assert st.felt_any
    st.crossing.stepped_over = 1  # that point was a step over a crossing, not felt
    assert not st.felt_any
    assert st.crossing.crossed == 0


def test_the_state_has_every_field_declared():
    st = _state([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])
    with pytest.raises(AttributeError):
        st.crossed = 1  # a field added at run time: refused (slots)


def test_turn_is_measured_in_the_plane():
    assert math.isclose(
        walk.turn_angle(np.array([1.0, 0, 0]), np.array([1.0, 1.0, 5.0]), Z), math.pi / 4
    )
    assert walk.turn_angle(np.array([1.0, 0, 0]), np.zeros(3), Z) == 0.0


def test_probe_shift_moves_the_walk_across_the_cable_only():
    st = _state([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.02, 0.0, 0.0]])
    st.registration_tangent = np.array([1.0, 0.0, 0.0])
    st.target_point = np.zeros(3)
    policy = DefaultPolicy(ExplorationParams())
    policy.after_probe(st, np.array([0.003, -0.002, 0.001]))  # along, across, up
    assert np.allclose(st.last_point, [0.02, -0.002, 0.0])
    assert np.allclose(st.history[0], [0.0, -0.002, 0.0])
    before = st.last_point.copy()
    policy.after_probe(st, np.array([0.0, 0.02, 0.0]))  # 20 mm: a bad probe, ignored
    assert np.allclose(st.last_point, before)
    off = DefaultPolicy(ExplorationParams(disabled_ideas=("probe_shift",)))
    off.after_probe(st, np.array([0.0, -0.002, 0.0]))  # the idea off: the walk stays
    assert np.allclose(st.last_point, before)
    assert (
        walk.shift_across(np.array([0.0, 0.009, 0.0]), np.array([1.0, 0, 0]), Z, max_shift_m=0.008)
        is None
    )


def test_rotation_schedule_base_is_the_direction_it_rotates_about():
    R = geo.orientation_along(Z, np.array([0.0, 1.0, 0.0]))
    s = geo.RotationSchedule(math.radians(15), math.radians(60))
    s.reset(R)
    s.next()
    assert np.allclose(s.base, R)
    s.base[0, 0] = 5.0  # a copy
    assert np.allclose(s.base, R)


def test_raise_is_the_pad_stop_above_the_one_on_the_seen_cable():
    st = _state([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])
    assert st.contact_height is None and st.contact_raise == 0.0  # no contact yet
    st.contact_pose = np.eye(4)
    st.contact_pose[2, 3] = 0.013
    assert st.contact_raise == 0.0  # no registration probe: nothing to compare with
    st.crossing.ref_height = 0.008
    assert math.isclose(st.contact_raise, 0.005)  # 5 mm higher: over the other branch
    assert st.contact_raise > ExplorationParams().crossing_min_raise_m


def test_a_probe_where_the_camera_saw_the_cable_raised_refers_to_it_lying_flat():
    # the seen cable (r = 4 mm, axis 4 mm up) passes over another cable at x = 10 mm: its
    # visual point there is 5 mm higher. A probe there stops 5 mm higher than on the cable
    # lying flat: the walk's reference is that flat stop, so a later stop as high as the
    # probe's reads raised (the walk rising onto a crossing), not level
    st = _state([[0.0, 0.0, 0.004], [0.01, 0.0, 0.009], [0.02, 0.0, 0.004]])
    st.target_point = np.array([0.0101, 0.0, 0.0])  # the probe, on the plane under the pass
    st.contact_pose = np.eye(4)
    st.contact_pose[2, 3] = 0.0115  # the pad stopped 2.5 mm into a top 14 mm up
    DefaultPolicy(ExplorationParams()).after_probe(st, np.array([0.0101, 0.0, 0.013]))
    assert math.isclose(st.crossing.ref_height, 0.0065)
    assert st.contact_raise > ExplorationParams().crossing_min_raise_m
    flat = _state([[0.0, 0.0, 0.004], [0.01, 0.0, 0.004], [0.02, 0.0, 0.004]])
    flat.target_point, flat.contact_pose = st.target_point, st.contact_pose
    DefaultPolicy(ExplorationParams()).after_probe(flat, np.array([0.0101, 0.0, 0.008]))
    assert math.isclose(flat.crossing.ref_height, 0.0115)  # seen flat: the stop itself
    off = DefaultPolicy(ExplorationParams(disabled_ideas=("crossing_step",)))
    st.crossing.ref_height = None
    off.after_probe(st, np.array([0.0101, 0.0, 0.013]))
    assert math.isclose(st.crossing.ref_height, 0.0115)
