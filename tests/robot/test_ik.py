"""Damped least-squares IK: accuracy over random poses, failure reasons, reachability."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robot.ik import IK_REASONS, IKParameters
from robot.kinematics import SIA5F, default_urdf_path
from robot.sim.arm import NOMINAL_Q_HOME, NOMINAL_TOOL_FRAMES

POS_TOL_M = 1e-4
ROT_TOL_RAD = np.radians(0.1)


@pytest.fixture(scope="module")
def arm() -> SIA5F:
    return SIA5F(tool_frames=NOMINAL_TOOL_FRAMES)


def _pose_error(arm: SIA5F, q: np.ndarray, T: np.ndarray, frame: str) -> tuple[float, float]:
    A = arm.fk(q, frame)
    dp = float(np.linalg.norm(A[:3, 3] - T[:3, 3]))
    dr = float(Rotation.from_matrix(A[:3, :3].T @ T[:3, :3]).magnitude())
    return dp, dr


def test_1000_random_reachable_poses_solved(arm: SIA5F) -> None:
    rng = np.random.default_rng(1234)
    solved = 0
    for _ in range(1000):
        q_true = rng.uniform(arm.lower, arm.upper)
        T = arm.fk(q_true, "tool0")
        r = arm.ik(T, "tool0")
        assert r.reason in IK_REASONS
        if r.ok:
            dp, dr = _pose_error(arm, r.q, T, "tool0")
            # an "ok" answer is never a wrong solution
            assert dp <= POS_TOL_M and dr <= ROT_TOL_RAD
            assert np.all(r.q >= arm.lower) and np.all(r.q <= arm.upper)
            solved += 1
    assert solved >= 990


def test_near_seed_converges_in_few_iterations(arm: SIA5F) -> None:
    rng = np.random.default_rng(7)
    iterations = []
    for _ in range(50):
        q_true = rng.uniform(0.7 * arm.lower, 0.7 * arm.upper)
        T = arm.fk(q_true, "pad")
        r = arm.ik(T, "pad", q_seed=q_true + rng.normal(0.0, 0.02, 7), restarts=0)
        assert r.ok and r.position_error_m <= 1e-5
        iterations.append(r.iterations)
    assert np.median(iterations) <= 6 and max(iterations) <= 30


@pytest.mark.parametrize("position", [(1.5, 0.0, 0.4), (0.02, 0.0, 0.31)], ids=["far", "close"])
def test_far_and_too_close_targets_are_out_of_reach(
    arm: SIA5F, position: tuple[float, float, float]
) -> None:
    # tool0 z along +x: the wrist centre sits 0.145 m behind the target (0.125 m from the
    # shoulder for the close one, inside the 0.145 m the folded elbow allows)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("y", 90, degrees=True).as_matrix()
    T[:3, 3] = position
    r = arm.ik(T, "tool0")
    assert not r.ok and r.reason == "out_of_reach"
    assert r.iterations == 0


def test_pose_behind_joint_limits_is_not_reported_as_solved(tmp_path) -> None:
    # A copy of the model with joint L limited to ±10°: a pose that needs L = 60°
    # is geometrically reachable, but only beyond the limits.
    urdf = default_urdf_path().read_text()
    lim = f'lower="{float(np.radians(-110))!r}" upper="{float(np.radians(110))!r}"'
    assert urdf.count(lim) == 2  # joints L and B
    ten = float(np.radians(10))
    narrow = urdf.replace(lim, f'lower="{-ten!r}" upper="{ten!r}"', 1)
    path = tmp_path / "narrow.urdf"
    path.write_text(narrow)
    q = np.zeros(7)
    q[1] = np.radians(60)
    T = SIA5F().fk(q)
    r = SIA5F(urdf_path=path, ik_parameters=IKParameters(restarts=5)).ik(T, "tool0")
    assert not r.ok
    assert r.reason in ("joint_limits", "did_not_converge")
    assert r.position_error_m > 1e-3


def test_solutions_are_deterministic(arm: SIA5F) -> None:
    T = arm.fk(np.array([2.5, -1.0, 2.0, 1.0, -2.0, 1.5, 3.0]))
    a = arm.ik(T, "tool0")
    b = arm.ik(T, "tool0")
    np.testing.assert_array_equal(a.q, b.q)


# -- reachability of the exploration workspace --------------------------------------------------
PLANE_CENTRE = np.array([0.42, 0.0, 0.10])


def _pad_face_down(p: np.ndarray, yaw: float, tilt: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = tilt @ Rotation.from_euler("z", yaw).as_matrix()
    T[:3, 3] = p
    return T


# (tilt, plane coordinate u range along the tilted x axis) that the pad reaches face-down
# with any yaw at 0 .. 5 cm above the plane; v spans the full ±0.15 m.
REACHABLE = [
    ("flat", np.eye(3), (-0.20, 0.10)),
    ("x+20", Rotation.from_euler("x", 20, degrees=True).as_matrix(), (-0.20, 0.05)),
    ("x-20", Rotation.from_euler("x", -20, degrees=True).as_matrix(), (-0.20, 0.05)),
    ("y+20", Rotation.from_euler("y", 20, degrees=True).as_matrix(), (-0.20, 0.0)),
    ("y-20", Rotation.from_euler("y", -20, degrees=True).as_matrix(), (-0.15, 0.20)),
]


@pytest.mark.parametrize("name, tilt, u_range", REACHABLE, ids=[r[0] for r in REACHABLE])
def test_pad_reaches_exploration_plane_face_down_any_yaw(
    arm: SIA5F, name: str, tilt: np.ndarray, u_range: tuple[float, float]
) -> None:
    failures = []
    for u in np.linspace(*u_range, 4):
        for v in (-0.15, 0.0, 0.15):
            for h in (0.0, 0.05):
                p = PLANE_CENTRE + tilt @ np.array([u, v, h])
                for yaw in np.linspace(-np.pi, np.pi, 6, endpoint=False):
                    T = _pad_face_down(p, yaw, tilt)
                    r = arm.ik(T, "pad", q_seed=NOMINAL_Q_HOME, restarts=8)
                    if not r.ok:
                        failures.append((round(u, 3), v, h, round(yaw, 2), r.reason))
    assert not failures, f"{name}: unreachable pad poses {failures[:5]}"


def test_far_edge_of_a_042_centred_040_plane_is_out_of_reach(arm: SIA5F) -> None:
    # x = 0.62 m: the wrist centre would be 0.63 m from the shoulder (reach 0.5596 m).
    T = _pad_face_down(PLANE_CENTRE + np.array([0.20, 0.0, 0.0]), 0.0, np.eye(3))
    r = arm.ik(T, "pad")
    assert not r.ok and r.reason == "out_of_reach"
    assert arm.wrist_distance(T, "pad") > arm.reach_annulus[1]


def _face_down_on(normal: np.ndarray) -> np.ndarray:
    z = normal / np.linalg.norm(normal)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def test_cables_of_the_built_in_scenes_are_reachable_face_down_any_yaw(arm: SIA5F) -> None:
    from robot.sim.scene import list_scenes, load_scene
    from robot.sim.world import World

    failures = []
    for name in list_scenes():
        world = World.from_scene(load_scene(name))
        normal = np.asarray(world.plane_normal, dtype=float)
        basis = _face_down_on(normal)
        for cable in world.cables:
            for p in cable.centerline[::40]:
                for h in (0.0, 0.02):  # on the plane and at the exploration's safe height
                    for yaw in np.linspace(-np.pi, np.pi, 6, endpoint=False):
                        T = np.eye(4)
                        T[:3, :3] = basis @ Rotation.from_euler("z", yaw).as_matrix()
                        T[:3, 3] = p + h * normal
                        if not arm.ik(T, "pad", q_seed=NOMINAL_Q_HOME, restarts=6).ok:
                            failures.append((name, np.round(p, 3).tolist(), h, round(yaw, 2)))
    assert not failures, f"unreachable cable points: {failures[:5]}"
