"""Safety envelope of the cell, checked before any motion is sent.

Limits: a workspace box that the pad and the flange origins must stay in, the
maximum depth of the pad below the estimated support plane (once
:meth:`SafetyEnvelope.set_plane` was called), the joint limits shrunk by a
margin, and the velocity scaling (every joint velocity at most
``velocity_scaling`` times the model's limit; 0.1 on the real cell).

A violation raises :class:`SafetyError` at call time, *before anything moves*;
its ``limit`` attribute names the limit (``"workspace_box"``,
``"max_depth_below_plane"``, ``"joint_limits"``, ``"velocity_scaling"``) and the
message says which frame or joint, where, and by how much.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from robot.errors import RobotError
from robot.interfaces import JointTrajectory
from robot.kinematics import SIA5F


class SafetyError(RobotError):
    """A motion would leave the safety envelope; ``limit`` names the limit."""

    def __init__(self, limit: str, message: str) -> None:
        super().__init__(f"{limit}: {message}")
        self.limit = limit


class SafetyEnvelope:
    """Workspace box, depth below the plane, joint margin, velocity scaling (SI units).

    ``kinematics`` may be left out and bound later with :meth:`bind` (the
    :class:`robot.motion.MotionController` binds its own). ``joint_lower`` /
    ``joint_upper`` default to the model's limits. ``max_pad_deformation`` (m),
    when set, is checked by the guarded move's monitor on every tactile frame.
    """

    def __init__(
        self,
        kinematics: SIA5F | None = None,
        *,
        workspace_min: Sequence[float] = (0.15, -0.35, 0.0),
        workspace_max: Sequence[float] = (0.75, 0.35, 0.80),
        max_depth_below_plane: float = 0.004,
        joint_lower: Sequence[float] | None = None,
        joint_upper: Sequence[float] | None = None,
        joint_margin: float = float(np.radians(2.0)),
        velocity_scaling: float = 1.0,
        max_pad_deformation: float | None = None,
        checked_frames: Sequence[str] = ("pad", "flange"),
        depth_frame: str = "pad",
        tolerance_m: float = 1e-4,
    ) -> None:
        self.workspace_min = np.asarray(workspace_min, dtype=float)
        self.workspace_max = np.asarray(workspace_max, dtype=float)
        if self.workspace_min.shape != (3,) or self.workspace_max.shape != (3,):
            raise ValueError("workspace_min and workspace_max must be 3 values (x, y, z) m")
        if np.any(self.workspace_min >= self.workspace_max):
            raise ValueError(
                f"workspace_min {self.workspace_min} must be below workspace_max "
                f"{self.workspace_max} on every axis"
            )
        if max_depth_below_plane < 0:
            raise ValueError(f"max_depth_below_plane must be >= 0, got {max_depth_below_plane}")
        if joint_margin < 0:
            raise ValueError(f"joint_margin must be >= 0 rad, got {joint_margin}")
        if not 0 < velocity_scaling <= 1:
            raise ValueError(f"velocity_scaling must be in (0, 1], got {velocity_scaling}")
        if max_pad_deformation is not None and max_pad_deformation <= 0:
            raise ValueError(f"max_pad_deformation must be > 0, got {max_pad_deformation}")
        self.max_depth_below_plane = float(max_depth_below_plane)
        self.joint_margin = float(joint_margin)
        self.velocity_scaling = float(velocity_scaling)
        self.max_pad_deformation = max_pad_deformation
        self.checked_frames = tuple(checked_frames)
        self.depth_frame = depth_frame
        self.tolerance_m = float(tolerance_m)  # slack of the box and depth limits (IK accuracy)
        self._joint_lower = None if joint_lower is None else np.asarray(joint_lower, float)
        self._joint_upper = None if joint_upper is None else np.asarray(joint_upper, float)
        self.plane_point: np.ndarray | None = None
        self.plane_normal: np.ndarray | None = None
        self.kinematics: SIA5F | None = None
        if kinematics is not None:
            self.bind(kinematics)

    def bind(self, kinematics: SIA5F) -> None:
        """Use ``kinematics`` for the poses; checks the frames and joint limits against it."""
        known = kinematics.frame_names
        for f in (*self.checked_frames, self.depth_frame):
            if f not in known:
                raise ValueError(f"safety frame {f!r} is not a frame of the kinematic model")
        for name, lim in (("joint_lower", self._joint_lower), ("joint_upper", self._joint_upper)):
            if lim is not None and lim.shape != kinematics.lower.shape:
                raise ValueError(
                    f"{name} must have {len(kinematics.lower)} values, got {lim.shape}"
                )
        self.kinematics = kinematics
        self.joint_lower = kinematics.lower if self._joint_lower is None else self._joint_lower
        self.joint_upper = kinematics.upper if self._joint_upper is None else self._joint_upper

    def _model(self) -> SIA5F:
        if self.kinematics is None:
            raise RuntimeError("SafetyEnvelope has no kinematic model: call bind(kinematics)")
        return self.kinematics

    def set_plane(
        self, point: Sequence[float] | np.ndarray, normal: Sequence[float] | np.ndarray
    ) -> None:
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
        k = self._model()
        q = k.check_q(q)
        at = "" if t is None else f" at t = {t:.3f} s"
        frames = self.checked_frames
        poses = k.fk_frames(q, (*frames, self.depth_frame))  # one kinematics pass for all
        lo, hi = self.joint_lower + self.joint_margin, self.joint_upper - self.joint_margin
        bad = np.flatnonzero((q < lo) | (q > hi))
        if len(bad):
            j = int(bad[0])
            raise SafetyError(
                "joint_limits",
                f"{k.joint_names[j]} = {np.degrees(q[j]):.2f}° is outside "
                f"[{np.degrees(lo[j]):.2f}°, {np.degrees(hi[j]):.2f}°] "
                f"(limits less a {np.degrees(self.joint_margin):.1f}° margin){at}",
            )
        for frame, pose in zip(frames, poses, strict=False):
            p = pose[:3, 3]
            tol = self.tolerance_m
            out = np.flatnonzero((p < self.workspace_min - tol) | (p > self.workspace_max + tol))
            if len(out):
                a = int(out[0])
                axis = "xyz"[a]
                raise SafetyError(
                    "workspace_box",
                    f"{frame} {axis} = {p[a]:.4f} m is outside the box "
                    f"[{self.workspace_min[a]:.3f}, {self.workspace_max[a]:.3f}] m{at}",
                )
        if self.plane_point is not None and self.plane_normal is not None:
            p = poses[-1][:3, 3]
            height = float(self.plane_normal @ (p - self.plane_point))
            if height < -self.max_depth_below_plane - self.tolerance_m:
                raise SafetyError(
                    "max_depth_below_plane",
                    f"{self.depth_frame} would be {-height * 1e3:.2f} mm below the support "
                    f"plane (at most {self.max_depth_below_plane * 1e3:.2f} mm){at}",
                )

    def depth_allowance_along(self, q: np.ndarray, direction: np.ndarray) -> float | None:
        """How far the depth frame may go along ``direction`` from ``q`` before the depth
        limit (m), or None when there is no plane or the direction does not descend."""
        if self.plane_point is None or self.plane_normal is None:
            return None
        p = self._model().fk(q, self.depth_frame)[:3, 3]
        rate = float(self.plane_normal @ np.asarray(direction, dtype=float))
        if rate >= 0:
            return None
        height = float(self.plane_normal @ (p - self.plane_point))
        return max(0.0, (height + self.max_depth_below_plane) / -rate)

    def pad_overload(self, deformation_m: np.ndarray) -> str | None:
        """Why a tactile map breaks ``max_pad_deformation``, or None (also when unset)."""
        if self.max_pad_deformation is None:
            return None
        peak = float(np.max(deformation_m))
        if peak > self.max_pad_deformation:
            return (
                f"max_pad_deformation: pad compressed {peak * 1e3:.2f} mm "
                f"(at most {self.max_pad_deformation * 1e3:.2f} mm)"
            )
        return None

    def check_trajectory(self, traj: JointTrajectory, every: int = 5) -> None:
        """Check every sample's velocities, the last pose and every ``every``-th pose."""
        k = self._model()
        V = np.asarray(traj.velocities, dtype=float)
        vmax = k.velocity_limits * self.velocity_scaling
        excess = np.abs(V) - vmax * (1 + 1e-6)
        if np.any(excess > 0):
            i, j = np.argwhere(excess > 0)[0]
            raise SafetyError(
                "velocity_scaling",
                f"{k.joint_names[j]} would move at {abs(V[i, j]):.3f} rad/s at t = "
                f"{traj.times[i]:.3f} s, above {self.velocity_scaling:g} x its "
                f"{k.velocity_limits[j]:.3f} rad/s limit",
            )
        n = len(traj.times)
        # the end first (the usual offender, and the clearest message), then the way there
        for i in [n - 1, *range(0, n - 1, max(1, every))]:
            self.check_configuration(traj.positions[i], float(traj.times[i]))
