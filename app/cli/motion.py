"""``cabletouch motion``: forward/inverse kinematics and reachability of the SIA5F.

* ``motion fk Q1 .. Q7 [--frame pad]`` — the frame's pose (4 x 4, world) at those joints (rad).
* ``motion ik X Y Z [--rpy-deg R P Y] [--frame pad]`` — joints for a pose; exit 1 if the IK
  fails (the reason is printed: out_of_reach, joint_limits, did_not_converge).
* ``motion reach SCENE [--height 0.02]`` — which part of a scene's support plane the pad
  reaches face-down at every yaw (a map, and the share of the cable points reached).

Tool frames come from the configuration's calibration (``--config``).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the configuration (pydantic), Pinocchio and scipy load with a command
    from robot.kinematics import SIA5F


def _model(config: str | None) -> SIA5F:
    from app.config import load_config
    from robot.kinematics import SIA5F

    cfg = load_config(config)
    frames = {
        "camera": cfg.calibration.flange_T_camera.matrix(),
        "pad": cfg.calibration.flange_T_pad.matrix(),
    }
    return SIA5F(tool_frames=frames)


def _error(message: str) -> int:
    print(f"cabletouch motion: error: {message}", file=sys.stderr)
    return 2


def _fk(args: argparse.Namespace) -> int:
    from app.config import ConfigError

    try:
        k = _model(args.config)
        T = k.fk(np.asarray(args.q, dtype=float), args.frame)
    except (ConfigError, ValueError) as e:
        return _error(str(e))
    with np.printoptions(precision=5, suppress=True):
        print(T)
    return 0


def _ik(args: argparse.Namespace) -> int:
    from scipy.spatial.transform import Rotation

    from app.config import ConfigError

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", args.rpy_deg, degrees=True).as_matrix()
    T[:3, 3] = args.xyz
    try:
        k = _model(args.config)
        r = k.ik(T, args.frame)
    except (ConfigError, ValueError) as e:
        return _error(str(e))
    with np.printoptions(precision=5, suppress=True):
        print(
            f"{r.reason}: q = {r.q} rad ({r.iterations} iterations, "
            f"{r.position_error_m * 1e3:.4f} mm, {math.degrees(r.rotation_error_rad):.4f} deg)"
        )
    return 0 if r.ok else 1


def _face_down(normal: np.ndarray, yaw: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    z = normal / np.linalg.norm(normal)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z]) @ Rotation.from_euler("z", yaw).as_matrix()


def _reachable(k: SIA5F, p: np.ndarray, normal: np.ndarray, height: float) -> bool:
    for yaw in np.linspace(-np.pi, np.pi, 8, endpoint=False):
        T = np.eye(4)
        T[:3, :3] = _face_down(normal, yaw)
        T[:3, 3] = p + height * normal
        if not k.ik(T, "pad", restarts=6).ok:
            return False
    return True


def _reach(args: argparse.Namespace) -> int:
    from scipy.spatial.transform import Rotation

    from app.config import ConfigError
    from robot.sim.scene import load_scene
    from robot.sim.world import World

    try:
        k = _model(args.config)
        scene = load_scene(args.scene)
    except (ConfigError, ValueError, FileNotFoundError) as e:
        return _error(str(e))
    world = World.from_scene(scene)
    n = np.asarray(world.plane_normal, dtype=float)
    R = Rotation.from_euler("xyz", scene.plane.rpy_deg, degrees=True).as_matrix()
    c = np.asarray(scene.plane.center, dtype=float)
    sx, sy = scene.plane.size
    print(
        f"{args.scene}: pad face-down, 8 yaws, {args.height * 1e3:.0f} mm above the plane "
        f"('#' reached, '.' not); rows along the plane's {sy:.2f} m side"
    )
    for v in np.linspace(-sy / 2, sy / 2, 7):
        row = "".join(
            "#" if _reachable(k, c + R @ np.array([u, v, 0.0]), n, args.height) else "."
            for u in np.linspace(-sx / 2, sx / 2, 9)
        )
        print(f"  {row}   (row through world x = {float((c + R @ [0.0, v, 0.0])[0]):.3f} m)")
    pts = np.vstack([cable.centerline[::20] for cable in world.cables])
    ok = np.mean([_reachable(k, p, n, args.height) for p in pts])
    print(f"cable points reached: {ok:.0%} of {len(pts)}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("motion", help="kinematics and reachability of the arm")
    sub = p.add_subparsers(dest="motion_cmd", required=True)
    fk = sub.add_parser("fk", help="pose of a frame at joint positions (rad)")
    fk.add_argument("q", type=float, nargs=7)
    fk.add_argument("--frame", default="pad")
    fk.add_argument("--config", default=None)
    fk.set_defaults(func=_fk)
    ik = sub.add_parser("ik", help="joint positions for a frame pose")
    ik.add_argument("xyz", type=float, nargs=3, help="position in metres (world)")
    ik.add_argument(
        "--rpy-deg",
        type=float,
        nargs=3,
        default=(0.0, 0.0, 0.0),
        help="roll pitch yaw in degrees, fixed XYZ axes (default 0 0 0: the pad's "
        "z up, i.e. the pad face-down)",
    )
    ik.add_argument("--frame", default="pad")
    ik.add_argument("--config", default=None)
    ik.set_defaults(func=_ik)
    reach = sub.add_parser("reach", help="reachable part of a scene's support plane")
    reach.add_argument("scene", help="built-in scene name or scene YAML path")
    reach.add_argument("--height", type=float, default=0.02, help="pad height above the plane (m)")
    reach.add_argument("--config", default=None)
    reach.set_defaults(func=_reach)
