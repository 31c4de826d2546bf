"""Safety envelope of the cell, checked before any motion is sent.

Limits: a workspace box that the pad and the flange origins must stay in, the
maximum depth of the pad below the estimated support plane (once
:meth:`SafetyEnvelope.set_plane` was called), the joint limits shrunk by a
margin, and the velocity scaling (every joint velocity at most
``max_velocity_scaling`` times the model's limit; 0.1 on the real cell).

A violation raises :class:`SafetyError` at call time, *before anything moves*;
its ``limit`` attribute names the limit (``"workspace_box"``,
``"max_depth_below_plane"``, ``"joint_limits"``, ``"velocity_scaling"``) and the
message says which frame or joint, where, and by how much.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from robot.interfaces import JointTrajectory
from robot.kinematics import SIA5F


class SafetyError(RuntimeError):
    """A motion would leave the safety envelope; ``limit`` names the limit."""

    def __init__(self, limit: str, message: str) -> None:
        super().__init__(f"{limit}: {message}")
        self.limit = limit


class SafetyEnvelope:
    """Workspace box, depth below the plane, joint margin and velocity scaling (SI units)."""

    def __init__(
        self,
        kinematics: SIA5F,
        workspace_lower: Sequence[float] = (0.05, -0.45, 0.0),
        workspace_upper: Sequence[float] = (0.75, 0.45, 0.90),
        max_depth_below_plane_m: float = 0.004,
        joint_margin_rad: float = float(np.radians(2.0)),
        max_velocity_scaling: float = 1.0,
        checked_frames: Sequence[str] = ("pad", "flange"),
        depth_frame: str = "pad",
    ) -> None:
        self.kinematics = kinematics
        self.workspace_lower = np.asarray(workspace_lower, dtype=float)
        self.workspace_upper = np.asarray(workspace_upper, dtype=float)
        if self.workspace_lower.shape != (3,) or self.workspace_upper.shape != (3,):
            raise ValueError("workspace_lower and workspace_upper must be 3 values (x, y, z) m")
        if np.any(self.workspace_lower >= self.workspace_upper):
            raise ValueError(
                f"workspace_lower {self.workspace_lower} must be below workspace_upper "
                f"{self.workspace_upper} on every axis"
            )
        if max_depth_below_plane_m < 0:
            raise ValueError(f"max_depth_below_plane_m must be >= 0, got {max_depth_below_plane_m}")
        if joint_margin_rad < 0:
            raise ValueError(f"joint_margin_rad must be >= 0, got {joint_margin_rad}")
        if not 0 < max_velocity_scaling <= 1:
            raise ValueError(f"max_velocity_scaling must be in (0, 1], got {max_velocity_scaling}")
        known = kinematics.frame_names
        for f in (*checked_frames, depth_frame):
            if f not in known:
                raise ValueError(f"safety frame {f!r} is not a frame of the kinematic model")
        self.max_depth_below_plane_m = float(max_depth_below_plane_m)
        self.joint_margin_rad = float(joint_margin_rad)
        self.max_velocity_scaling = float(max_velocity_scaling)
        self.checked_frames = tuple(checked_frames)
        self.depth_frame = depth_frame
        self.plane_point: np.ndarray | None = None
        self.plane_normal: np.ndarray | None = None

    def set_plane(self, point: Sequence[float], normal: Sequence[float]) -> None:
        """Support plane estimate (world); the normal is oriented to point up (z ≥ 0)."""
        p = np.asarray(point, dtype=float)
        n = np.asarray(normal, dtype=float)
        if p.shape != (3,) or n.shape != (3,) or np.linalg.norm(n) < 1e-9:
            raise ValueError(f"set_plane needs a point (3,) and a non-zero normal (3,): {p}, {n}")
        n = n / np.linalg.norm(n)
        if n[2] < 0:
            n = -n
        self.plane_point, self.plane_normal = p, n

    def clear_plane(self) -> None:
        self.plane_point = self.plane_normal = None

    # -- checks -------------------------------------------------------------------------------
    def check_configuration(self, q: np.ndarray, t: float | None = None) -> None:
        """Raise :class:`SafetyError` if the arm at ``q`` is outside the envelope."""
        k = self.kinematics
        q = k.check_q(q)
        at = "" if t is None else f" at t = {t:.3f} s"
        lo, hi = k.lower + self.joint_margin_rad, k.upper - self.joint_margin_rad
        bad = np.flatnonzero((q < lo) | (q > hi))
        if len(bad):
            j = int(bad[0])
            raise SafetyError(
                "joint_limits",
                f"{k.joint_names[j]} = {np.degrees(q[j]):.2f}° is outside "
                f"[{np.degrees(lo[j]):.2f}°, {np.degrees(hi[j]):.2f}°] "
                f"(limits less a {np.degrees(self.joint_margin_rad):.1f}° margin){at}",
            )
        for frame in self.checked_frames:
            p = k.fk(q, frame)[:3, 3]
            out = np.flatnonzero((p < self.workspace_lower) | (p > self.workspace_upper))
            if len(out):
                a = int(out[0])
                axis = "xyz"[a]
                raise SafetyError(
                    "workspace_box",
                    f"{frame} {axis} = {p[a]:.4f} m is outside the box "
                    f"[{self.workspace_lower[a]:.3f}, {self.workspace_upper[a]:.3f}] m{at}",
                )
        if self.plane_point is not None and self.plane_normal is not None:
            p = k.fk(q, self.depth_frame)[:3, 3]
            height = float(self.plane_normal @ (p - self.plane_point))
            if height < -self.max_depth_below_plane_m:
                raise SafetyError(
                    "max_depth_below_plane",
                    f"{self.depth_frame} would be {-height * 1e3:.2f} mm below the support "
                    f"plane (at most {self.max_depth_below_plane_m * 1e3:.2f} mm){at}",
                )

    def check_trajectory(self, traj: JointTrajectory, every: int = 5) -> None:
        """Check every sample's velocities, the last pose and every ``every``-th pose."""
        k = self.kinematics
        V = np.asarray(traj.velocities, dtype=float)
        vmax = k.velocity_limits * self.max_velocity_scaling
        excess = np.abs(V) - vmax * (1 + 1e-6)
        if np.any(excess > 0):
            i, j = np.argwhere(excess > 0)[0]
            raise SafetyError(
                "velocity_scaling",
                f"{k.joint_names[j]} would move at {abs(V[i, j]):.3f} rad/s at t = "
                f"{traj.times[i]:.3f} s, above {self.max_velocity_scaling:g} x its "
                f"{k.velocity_limits[j]:.3f} rad/s limit",
            )
        n = len(traj.times)
        # the end first (the usual offender, and the clearest message), then the way there
        for i in [n - 1, *range(0, n - 1, max(1, every))]:
            self.check_configuration(traj.positions[i], float(traj.times[i]))
