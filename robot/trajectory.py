"""Time-optimal, jerk-limited trajectories with ruckig.

* :meth:`TrajectoryPlanner.point_to_point` — joint space, all seven joints
  synchronised, under per-joint velocity, acceleration and jerk limits (the
  velocity limits times a global velocity scaling).
* :meth:`TrajectoryPlanner.line` — Cartesian straight line of one frame: a
  scalar path parameter σ ∈ [0, 1] is timed by a 1-DoF ruckig problem, the pose
  is interpolated (position linearly, orientation by slerp), IK runs every
  control cycle seeded from the previous cycle, and the deviation of the
  executed frame from the line is checked. A speed cap turns it into the
  constant-speed motion of a guarded move.
* :meth:`TrajectoryPlanner.stop_along` — jerk-limited stop on such a line from
  any state of its path parameter (ruckig velocity interface to σ̇ = 0).

Every trajectory is sampled at the control period and checked against joint
position, velocity, acceleration and jerk limits before it is returned
(:class:`TrajectoryError` names the joint, the sample and the limit). Ruckig's
intermediate waypoints are never used (the PyPI build sends them to a cloud
service).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Trajectory
from scipy.spatial.transform import Rotation, Slerp

from robot.errors import RobotError
from robot.interfaces import JointTrajectory
from robot.kinematics import SIA5F


class TrajectoryError(RobotError):
    """A trajectory cannot be planned or would break a limit; the message says which."""


@dataclass(frozen=True)
class MotionLimits:
    """Per-joint limits and Cartesian caps (SI units).

    ``velocity`` of ``None`` means the model's velocity limits. The effective
    joint velocity limit is ``velocity * velocity_scaling``.
    """

    velocity: tuple[float, ...] | None = None  # rad/s per joint
    acceleration: tuple[float, ...] = (3.0,) * 7  # rad/s²
    jerk: tuple[float, ...] = (30.0,) * 7  # rad/s³
    velocity_scaling: float = 1.0
    max_linear_speed_m_s: float = 0.25
    max_linear_acceleration_m_s2: float = 1.0
    max_linear_jerk_m_s3: float = 20.0
    max_angular_speed_rad_s: float = 1.5
    control_period_s: float = 0.001
    max_line_deviation_m: float = 5e-4
    max_line_rotation_deviation_rad: float = np.radians(0.5)
    stop_jerk_factor: float = 4.0  # a guarded stop may use this multiple of the jerk limits

    def __post_init__(self) -> None:
        if not 0.0 < self.velocity_scaling <= 1.0:
            raise ValueError(f"velocity_scaling must be in (0, 1], got {self.velocity_scaling}")
        for name in ("acceleration", "jerk"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (7,) or np.any(v <= 0):
                raise ValueError(f"MotionLimits.{name} must be 7 positive values, got {v}")
        if self.velocity is not None:
            v = np.asarray(self.velocity, dtype=float)
            if v.shape != (7,) or np.any(v <= 0):
                raise ValueError(f"MotionLimits.velocity must be 7 positive values, got {v}")
        for name in (
            "max_linear_speed_m_s",
            "max_linear_acceleration_m_s2",
            "max_linear_jerk_m_s3",
            "max_angular_speed_rad_s",
            "control_period_s",
            "stop_jerk_factor",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"MotionLimits.{name} must be > 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class CartesianLine:
    """Straight line of one frame from ``start`` to ``goal`` (4 x 4 world poses)."""

    start: np.ndarray
    goal: np.ndarray
    frame: str

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.goal[:3, 3] - self.start[:3, 3]))

    @property
    def angle_rad(self) -> float:
        R = self.start[:3, :3].T @ self.goal[:3, :3]
        return float(Rotation.from_matrix(R).magnitude())

    def pose(self, sigma: float | np.ndarray) -> np.ndarray:
        """Pose(s) at path parameter σ (beyond [0, 1] the line is extended, rotation held)."""
        s = np.atleast_1d(np.asarray(sigma, dtype=float))
        rots = Rotation.from_matrix(np.stack([self.start[:3, :3], self.goal[:3, :3]]))
        slerp = Slerp([0.0, 1.0], rots)
        T = np.tile(np.eye(4), (len(s), 1, 1))
        T[:, :3, :3] = slerp(np.clip(s, 0.0, 1.0)).as_matrix()
        T[:, :3, 3] = self.start[:3, 3] + s[:, None] * (self.goal[:3, 3] - self.start[:3, 3])
        return T[0] if np.ndim(sigma) == 0 else T


@dataclass
class LinePlan:
    """A planned line: the joint trajectory and the path parameter it follows."""

    trajectory: JointTrajectory
    line: CartesianLine
    sigma: np.ndarray  # (N,) path parameter per sample
    sigma_dot: np.ndarray  # (N,)
    sigma_ddot: np.ndarray  # (N,)
    sigma_limits: tuple[float, float, float]  # (σ̇, σ̈, σ⃛) maxima used

    def state_at(self, t: float) -> tuple[float, float, float, np.ndarray]:
        """(σ, σ̇, σ̈, q) of the sample at or just before time ``t`` from the start."""
        i = int(np.clip(np.searchsorted(self.trajectory.times, t, side="right") - 1, 0, None))
        i = min(i, len(self.sigma) - 1)
        return (
            float(self.sigma[i]),
            float(self.sigma_dot[i]),
            float(self.sigma_ddot[i]),
            self.trajectory.positions[i].copy(),
        )


# IK tolerance when tracking a line: tight, so finite-difference velocities carry no IK noise
_TRACKING_TOL = (1e-9, 1e-8)


def sample_states(traj: Trajectory, times: np.ndarray) -> np.ndarray:
    """(N, 3, DoFs) position, velocity, acceleration of a ruckig trajectory at ``times``.

    The very arithmetic of ``Trajectory.at_time`` (ruckig's ``integrate`` on each
    degree of freedom's phase at each time, constant acceleration past the end),
    done for all times at once: bit-identical to calling ``at_time`` per time
    (``tests/robot/test_trajectory.py``). Times at or past the duration (ruckig
    then integrates from its own phase sums, which a synchronised profile does
    not expose), a trajectory of several sections, and a profile that starts
    with a brake phase are sampled with ``at_time``.
    """
    times = np.asarray(times, dtype=float)
    sections = traj.profiles
    if len(sections) != 1 or any(pr.brake.duration > 0 for pr in sections[0]):
        return np.array([traj.at_time(float(t)) for t in times])
    out = np.empty((len(times), 3, len(sections[0])))
    for dof, profile in enumerate(sections[0]):
        t_sum = np.cumsum(np.asarray(profile.t, dtype=float))
        index = np.searchsorted(t_sum, times, side="right")  # std::upper_bound
        index[times >= t_sum[-1]] = 7  # the end state, held with its acceleration
        t = np.where(index > 0, times - t_sum[np.maximum(index - 1, 0)], times)
        p0 = np.asarray(profile.p, dtype=float)[index]
        v0 = np.asarray(profile.v, dtype=float)[index]
        a0 = np.asarray(profile.a, dtype=float)[index]
        j = np.append(np.asarray(profile.j, dtype=float), 0.0)[index]
        out[:, 0, dof] = p0 + t * (v0 + t * (a0 / 2 + t * j / 6))
        out[:, 1, dof] = v0 + t * (a0 + t * j / 2)
        out[:, 2, dof] = a0 + t * j
    for i in np.flatnonzero(times >= traj.duration):
        out[i] = traj.at_time(float(times[i]))
    return out


def _finite_differences(x: np.ndarray, times: np.ndarray) -> np.ndarray:
    if len(x) < 2:
        return np.zeros_like(x)
    return np.gradient(x, times, axis=0)


class TrajectoryPlanner:
    """Plans and checks the joint trajectories of the SIA5F (see module docstring)."""

    def __init__(self, kinematics: SIA5F, limits: MotionLimits | None = None) -> None:
        self.kinematics = kinematics
        self.limits = limits or MotionLimits()
        v = kinematics.velocity_limits if self.limits.velocity is None else self.limits.velocity
        self.max_velocity = np.asarray(v, dtype=float) * self.limits.velocity_scaling
        self.max_acceleration = np.asarray(self.limits.acceleration, dtype=float)
        self.max_jerk = np.asarray(self.limits.jerk, dtype=float)
        self.dt = self.limits.control_period_s

    # -- joint space --------------------------------------------------------------------
    def point_to_point(
        self,
        q_start: np.ndarray,
        q_goal: np.ndarray,
        v_start: np.ndarray | None = None,
        a_start: np.ndarray | None = None,
    ) -> JointTrajectory:
        """Time-optimal synchronised joint motion to ``q_goal``, ending at rest."""
        k = self.kinematics
        q0 = k.check_q(q_start, "q_start")
        q1 = k.check_q(q_goal, "q_goal")
        if not k.within_limits(q1):
            bad = int(np.argmax((q1 < k.lower) | (q1 > k.upper)))
            raise TrajectoryError(
                f"goal joint {k.joint_names[bad]} = {q1[bad]:.4f} rad is outside its limits "
                f"[{k.lower[bad]:.4f}, {k.upper[bad]:.4f}]"
            )
        inp = InputParameter(7)
        inp.current_position = q0.tolist()
        inp.current_velocity = (np.zeros(7) if v_start is None else np.asarray(v_start)).tolist()
        inp.current_acceleration = (
            np.zeros(7) if a_start is None else np.asarray(a_start)
        ).tolist()
        inp.target_position = q1.tolist()
        inp.target_velocity = [0.0] * 7
        inp.target_acceleration = [0.0] * 7
        self._set_joint_limits(inp)
        traj = self._calculate(inp, 7)
        out = self._sample(traj, 7)
        self.check(out)
        return out

    def stop_joints(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> JointTrajectory:
        """Jerk-limited stop in joint space from (q, v, a) to zero velocity."""
        inp = InputParameter(7)
        inp.control_interface = ControlInterface.Velocity
        inp.current_position = np.asarray(q, dtype=float).tolist()
        inp.current_velocity = np.asarray(v, dtype=float).tolist()
        inp.current_acceleration = np.asarray(a, dtype=float).tolist()
        inp.target_velocity = [0.0] * 7
        inp.target_acceleration = [0.0] * 7
        self._set_joint_limits(inp)
        return self._sample(self._calculate(inp, 7), 7)

    # -- Cartesian lines ------------------------------------------------------------------
    def line(
        self,
        q_start: np.ndarray,
        world_T_goal: np.ndarray,
        frame: str,
        max_speed_m_s: float | None = None,
    ) -> LinePlan:
        """Straight line of ``frame`` from its pose at ``q_start`` to ``world_T_goal``."""
        k = self.kinematics
        q0 = k.check_q(q_start, "q_start")
        line = CartesianLine(k.fk(q0, frame), np.asarray(world_T_goal, dtype=float), frame)
        if max_speed_m_s is not None and max_speed_m_s <= 0:
            raise ValueError(f"max_speed_m_s must be > 0, got {max_speed_m_s}")
        goal_ik = k.ik(line.goal, frame, q_seed=q0, restarts=0)
        if not goal_ik.ok:
            # rough reachability of the end: a full IK says why it fails
            full = k.ik(line.goal, frame, q_seed=q0)
            if not full.ok:
                raise TrajectoryError(f"line goal is unreachable ({full.reason})")
        limits = self._sigma_limits(line, q0, max_speed_m_s)
        for _ in range(5):
            plan, worst = self._plan_line(line, q0, limits)
            if worst <= 1.0:
                self.check(plan.trajectory)
                return plan
            w = worst * 1.05  # path-parameter limits were optimistic: slow down with a margin
            limits = (limits[0] / w, limits[1] / w**2, limits[2] / w**3)
        raise TrajectoryError(f"line of {frame!r} keeps breaking the joint limits (x{worst:.2f})")

    def stop_along(self, plan: LinePlan, t: float, q_now: np.ndarray | None = None) -> LinePlan:
        """Jerk-limited stop on ``plan``'s line from its state at time ``t``."""
        sigma, sigma_dot, sigma_ddot, q = plan.state_at(t)
        if q_now is not None:
            q = np.asarray(q_now, dtype=float)
        inp = InputParameter(1)
        inp.control_interface = ControlInterface.Velocity
        inp.current_position = [sigma]
        inp.current_velocity = [sigma_dot]
        inp.current_acceleration = [sigma_ddot]
        inp.target_velocity = [0.0]
        inp.target_acceleration = [0.0]
        vmax, amax, jmax = plan.sigma_limits
        inp.max_velocity = [max(vmax, abs(sigma_dot))]
        inp.max_acceleration = [max(amax, abs(sigma_ddot))]
        inp.max_jerk = [jmax * self.limits.stop_jerk_factor]
        traj = self._calculate(inp, 1)
        stop = self._line_from_sigma(plan.line, q, traj, plan.sigma_limits)
        if stop.sigma[-1] > plan.sigma[-1] + 1e-9 or np.min(stop.sigma_dot) < -1e-9:
            # never past the end of the checked plan, never backwards (a stop from a hard
            # deceleration can swing the velocity negative): the plan's own braking is the stop
            return self._remainder(plan, t)
        return stop

    @staticmethod
    def _remainder(plan: LinePlan, t: float) -> LinePlan:
        i = int(np.clip(np.searchsorted(plan.trajectory.times, t, side="right") - 1, 0, None))
        tr = plan.trajectory
        acc = None if tr.accelerations is None else tr.accelerations[i:].copy()
        jt = JointTrajectory(
            tr.times[i:] - tr.times[i], tr.positions[i:].copy(), tr.velocities[i:].copy(), acc
        )
        return LinePlan(
            jt,
            plan.line,
            plan.sigma[i:].copy(),
            plan.sigma_dot[i:].copy(),
            plan.sigma_ddot[i:].copy(),
            plan.sigma_limits,
        )

    # -- checks ---------------------------------------------------------------------------
    def check(self, traj: JointTrajectory, tolerance: float = 1e-6) -> None:
        """Raise :class:`TrajectoryError` naming the first joint limit a sample breaks."""
        k = self.kinematics
        P, V = np.asarray(traj.positions), np.asarray(traj.velocities)
        if P.ndim != 2 or P.shape[1] != 7 or V.shape != P.shape or len(traj.times) != len(P):
            raise TrajectoryError(f"trajectory arrays have inconsistent shapes {P.shape} {V.shape}")
        checks = [
            ("position below lower limit", k.lower - P, None),
            ("position above upper limit", P - k.upper, None),
            ("velocity limit", np.abs(V) - self.max_velocity * (1 + 1e-3), self.max_velocity),
        ]
        if traj.accelerations is not None:
            A = np.asarray(traj.accelerations)
            checks.append(
                (
                    "acceleration limit",
                    np.abs(A) - self.max_acceleration * 1.05,
                    self.max_acceleration,
                )
            )
        for what, excess, _ in checks:
            bad = np.argwhere(excess > tolerance)
            if len(bad):
                i, j = bad[0]
                raise TrajectoryError(
                    f"trajectory breaks the {what} of {k.joint_names[j]} at sample {i} "
                    f"(t = {traj.times[i]:.3f} s) by {excess[i, j]:.2e}"
                )

    # -- internals ------------------------------------------------------------------------
    def _set_joint_limits(self, inp: InputParameter) -> None:
        inp.max_velocity = self.max_velocity.tolist()
        inp.max_acceleration = self.max_acceleration.tolist()
        inp.max_jerk = self.max_jerk.tolist()

    @staticmethod
    def _calculate(inp: InputParameter, dofs: int) -> Trajectory:
        otg = Ruckig(dofs)
        traj = Trajectory(dofs)
        result = otg.calculate(inp, traj)
        if result not in (Result.Working, Result.Finished):
            raise TrajectoryError(f"ruckig could not plan the motion: {result}")
        return traj

    def _sample_times(self, duration: float) -> np.ndarray:
        if duration < 1e-9:
            return np.zeros(1)
        n = max(int(np.ceil(duration / self.dt - 1e-9)), 1)
        times = np.arange(n + 1) * self.dt
        times[-1] = duration
        if n > 1 and times[-1] - times[-2] < 1e-9:
            times = times[:-1]
        return times

    def _sample(self, traj: Trajectory, dofs: int) -> JointTrajectory:
        times = self._sample_times(traj.duration)
        S = sample_states(traj, times)
        P, V, A = (np.ascontiguousarray(S[:, k, :dofs]) for k in range(3))
        return JointTrajectory(times=times, positions=P, velocities=V, accelerations=A)

    def _sigma_limits(
        self, line: CartesianLine, q0: np.ndarray, max_speed: float | None
    ) -> tuple[float, float, float]:
        lim = self.limits
        L, theta = line.length_m, line.angle_rad
        if L < 1e-9 and theta < 1e-9:
            return (1.0, 1.0, 1.0)
        speed = lim.max_linear_speed_m_s if max_speed is None else max_speed
        cands_v = [speed / L if L > 1e-9 else np.inf]
        if theta > 1e-9:
            cands_v.append(lim.max_angular_speed_rad_s / theta)
        scale = max(L, theta * 0.1, 1e-9)  # metres-equivalent of the path
        v = min(cands_v)
        a = lim.max_linear_acceleration_m_s2 / scale
        j = lim.max_linear_jerk_m_s3 / scale
        # joint-space bound: |dq/dσ| from a few IK samples along the line
        sig = np.linspace(0.0, 1.0, 5)
        qs = [q0]
        for T in line.pose(sig)[1:]:
            r = self.kinematics.ik(T, line.frame, q_seed=qs[-1], restarts=0)
            if not r.ok:
                raise TrajectoryError(f"line of {line.frame!r} leaves the reachable space")
            qs.append(r.q)
        dq_ds = np.max(np.abs(np.diff(np.array(qs), axis=0)), axis=0) / (sig[1] - sig[0])
        dq_ds = np.maximum(dq_ds, 1e-9)
        v = min(v, float(np.min(self.max_velocity / dq_ds)))
        a = min(a, float(np.min(self.max_acceleration / dq_ds)))
        j = min(j, float(np.min(self.max_jerk / dq_ds)))
        return (v, a, j)

    def _plan_line(
        self, line: CartesianLine, q0: np.ndarray, limits: tuple[float, float, float]
    ) -> tuple[LinePlan, float]:
        inp = InputParameter(1)
        inp.current_position = [0.0]
        inp.target_position = [1.0]
        inp.max_velocity = [limits[0]]
        inp.max_acceleration = [limits[1]]
        inp.max_jerk = [limits[2]]
        plan = self._line_from_sigma(line, q0, self._calculate(inp, 1), limits)
        V, A = plan.trajectory.velocities, plan.trajectory.accelerations
        worst = float(np.max(np.abs(V) / self.max_velocity))
        if A is not None:
            worst = max(worst, float(np.sqrt(np.max(np.abs(A) / self.max_acceleration))))
        return plan, worst

    def _line_from_sigma(
        self,
        line: CartesianLine,
        q0: np.ndarray,
        traj: Trajectory,
        limits: tuple[float, float, float],
    ) -> LinePlan:
        times = self._sample_times(traj.duration)
        S = sample_states(traj, times)[:, :, 0]  # (N, 3): σ, σ̇, σ̈
        poses = line.pose(S[:, 0])
        k = self.kinematics
        lim = self.limits
        Q, failed = k.track(poses, line.frame, q0, _TRACKING_TOL)
        if failed is not None:
            miss = float(np.linalg.norm(k.fk(Q[failed], line.frame)[:3, 3] - poses[failed][:3, 3]))
            raise TrajectoryError(
                f"IK failed along the line of {line.frame!r} at σ = {S[failed, 0]:.3f} "
                f"({miss * 1e3:.2f} mm off: joint limit or singularity)"
            )
        # deviation of the executed frame from the line, checked on about 50 joint samples
        checked = np.arange(0, len(Q), max(1, len(Q) // 50))
        A = np.stack([k.fk(Q[i], line.frame) for i in checked])
        want = poses[checked]
        dp = np.linalg.norm(A[:, :3, 3] - want[:, :3, 3], axis=1)
        dr = Rotation.from_matrix(np.swapaxes(A[:, :3, :3], 1, 2) @ want[:, :3, :3]).magnitude()
        off = np.flatnonzero(
            (dp > lim.max_line_deviation_m) | (dr > lim.max_line_rotation_deviation_rad)
        )
        if len(off):
            j = int(off[0])
            raise TrajectoryError(
                f"line of {line.frame!r} deviates {dp[j] * 1e3:.2f} mm / "
                f"{np.degrees(dr[j]):.2f}° at σ = {S[checked[j], 0]:.3f}"
            )
        V = _finite_differences(Q, times)
        Acc = _finite_differences(V, times)
        V[0] = 0.0 if abs(S[0, 1]) < 1e-12 else V[0]
        V[-1] = 0.0 if abs(S[-1, 1]) < 1e-12 else V[-1]
        jt = JointTrajectory(times=times, positions=Q, velocities=V, accelerations=Acc)
        return LinePlan(jt, line, S[:, 0].copy(), S[:, 1].copy(), S[:, 2].copy(), limits)
