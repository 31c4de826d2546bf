"""Damped least-squares inverse kinematics on SE(3) for a Pinocchio model.

The error of a frame pose is the body twist ``log6(oMf⁻¹ · oMd)`` (frame LOCAL);
the frame Jacobian is taken in LOCAL too and corrected by ``Jlog6`` so the
iteration is the closed-loop CLIK of Pinocchio's documentation. Each step is

    dq = J⁺ e + (I − J⁺J) k_null (q_rest − q),   J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹

followed by clamping to the joint limits. When an attempt stalls, the solver
restarts from random seeds drawn (with a fixed seed, so results are
deterministic) inside the limits, and classifies failures as ``out_of_reach``
(the wrist centre is outside the arm's reach annulus), ``joint_limits`` (the
best attempt ended pressed against a limit) or ``did_not_converge``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import get_lapack_funcs

# LAPACK's symmetric positive-definite solver, called directly: the 6 x 6 damped
# normal equations are far too small for numpy.linalg.solve's per-call overhead.
_POSV = get_lapack_funcs("posv", (np.eye(6),))


def _solve_spd(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    _, x, info = _POSV(A, b, lower=False, overwrite_a=False, overwrite_b=False)
    if info != 0:
        return np.linalg.lstsq(A, b, rcond=None)[0]
    return x


IK_REASONS = ("ok", "out_of_reach", "joint_limits", "did_not_converge")


@dataclass(frozen=True)
class IKResult:
    """Answer of an IK query.

    ``q`` is the solution when ``ok``, else the best configuration found (never
    to be executed). ``reason`` is one of :data:`IK_REASONS`.
    """

    q: np.ndarray
    ok: bool
    reason: str
    position_error_m: float
    rotation_error_rad: float
    iterations: int


@dataclass(frozen=True)
class IKParameters:
    """Tuning of the damped least-squares solver (SI units)."""

    position_tolerance_m: float = 1e-5
    rotation_tolerance_rad: float = 1e-4
    damping: float = 1e-3  # λ of the damped pseudo-inverse
    step_gain: float = 1.0  # fraction of the Newton step applied per iteration
    max_step_rad: float = 0.5  # largest joint change per iteration
    null_space_gain: float = 0.1  # pull toward the rest posture
    null_space_below_m: float = 1e-3  # no pull once the error is this small (exact convergence)
    max_iterations: int = 80  # per attempt
    restarts: int = 25  # extra attempts from random seeds
    stall_iterations: int = 12  # no 1 % progress over this many iterations → restart
    seed: int = 0  # of the restart generator (re-seeded per solve: deterministic)

    def __post_init__(self) -> None:
        for name in ("position_tolerance_m", "rotation_tolerance_rad", "damping", "step_gain"):
            if getattr(self, name) <= 0:
                raise ValueError(f"IKParameters.{name} must be > 0, got {getattr(self, name)}")
        if self.max_iterations < 1 or self.restarts < 0:
            raise ValueError("IKParameters: max_iterations must be >= 1 and restarts >= 0")


class DampedLeastSquaresIK:
    """Closed-loop IK of one Pinocchio model (any of its frames).

    ``reach_check(world_T_frame, frame_id) -> bool`` (optional) answers whether
    a target is geometrically within reach; it decides ``out_of_reach``.
    """

    def __init__(
        self,
        model: pin.Model,
        params: IKParameters | None = None,
        q_rest: np.ndarray | None = None,
        reach_check: Callable[[pin.SE3, int], bool] | None = None,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.params = params or IKParameters()
        self.lower = np.asarray(model.lowerPositionLimit, dtype=float).copy()
        self.upper = np.asarray(model.upperPositionLimit, dtype=float).copy()
        self.q_rest = (
            np.asarray(q_rest, dtype=float).copy()
            if q_rest is not None
            else 0.5 * (self.lower + self.upper)
        )
        self._reach_check = reach_check

    # -- one attempt ---------------------------------------------------------------
    def _errors(self, q: np.ndarray, fid: int, target: pin.SE3) -> tuple[np.ndarray, pin.SE3]:
        pin.framesForwardKinematics(self.model, self.data, q)
        i_M_d = self.data.oMf[fid].actInv(target)
        return pin.log6(i_M_d).vector, i_M_d

    def _attempt(
        self,
        q0: np.ndarray,
        fid: int,
        target: pin.SE3,
        q_rest: np.ndarray,
        tol: tuple[float, float],
    ) -> tuple[np.ndarray, float, float, int, bool]:
        p = self.params
        tol_p, tol_r = tol
        q = np.clip(q0, self.lower, self.upper)
        eye6 = np.eye(6)
        eye_n = np.eye(self.model.nv)
        lam2 = p.damping**2
        best_norm = np.inf
        since_progress = 0
        err, i_M_d = self._errors(q, fid, target)
        it = 0
        for it in range(1, p.max_iterations + 1):
            pos_err = float(np.linalg.norm(err[:3]))
            rot_err = float(np.linalg.norm(err[3:]))
            if pos_err <= tol_p and rot_err <= tol_r:
                return q, pos_err, rot_err, it - 1, True
            norm = pos_err + 0.1 * rot_err
            if norm < 0.99 * best_norm:
                best_norm = norm
                since_progress = 0
            else:
                since_progress += 1
                if since_progress >= p.stall_iterations:
                    break
            J = pin.computeFrameJacobian(self.model, self.data, q, fid, pin.LOCAL)
            J = pin.Jlog6(i_M_d.inverse()) @ J
            JJt = J @ J.T
            JJt[np.diag_indices(6)] += lam2
            J_pinv = J.T @ _solve_spd(JJt, eye6)
            dq = p.step_gain * (J_pinv @ err)
            if p.null_space_gain > 0 and norm > p.null_space_below_m:
                dq += (eye_n - J_pinv @ J) @ (p.null_space_gain * (q_rest - q))
            biggest = float(np.max(np.abs(dq)))
            if biggest > p.max_step_rad:
                dq *= p.max_step_rad / biggest
            q = np.clip(q + dq, self.lower, self.upper)
            err, i_M_d = self._errors(q, fid, target)
        pos_err = float(np.linalg.norm(err[:3]))
        rot_err = float(np.linalg.norm(err[3:]))
        return q, pos_err, rot_err, it, pos_err <= tol_p and rot_err <= tol_r

    def track(
        self,
        targets: np.ndarray,
        frame_id: int,
        q_start: np.ndarray,
        tolerance: tuple[float, float],
        max_iterations: int = 10,
    ) -> tuple[np.ndarray, int | None]:
        """Follow a dense sequence of poses (N x 4 x 4), each solve seeded by the last.

        The same damped least-squares step as :meth:`solve` (no null-space term, no
        restarts), with one kinematics pass per iteration serving both the frame
        pose and its Jacobian: the control-cycle IK of a Cartesian line. Returns
        the joints (N x nq) and the index of the first pose it could not reach
        within ``tolerance`` = (m, rad) and the joint limits (None when all were).
        """
        model, data = self.model, self.data
        lam2 = self.params.damping**2
        tol_p2, tol_r2 = tolerance[0] ** 2, tolerance[1] ** 2
        max_step = self.params.max_step_rad
        lower, upper = self.lower, self.upper
        Q = np.empty((len(targets), model.nq))
        q = np.clip(np.asarray(q_start, dtype=float), lower, upper)
        reg = lam2 * np.eye(6)
        # The pose of the frame at q is kept current after every step (forward kinematics
        # only); the Jacobians are computed only when a step is taken. Most samples are
        # reached after one step, and the next sample starts from the same q, so its
        # first check costs no kinematics at all.
        pin.forwardKinematics(model, data, q)
        oMf = pin.updateFramePlacement(model, data, frame_id)
        for i, T in enumerate(targets):
            target = pin.SE3(T[:3, :3], T[:3, 3])
            reached = False
            for _ in range(max_iterations):
                i_M_d = oMf.actInv(target)
                err = pin.log6(i_M_d).vector
                e_p, e_r = err[:3], err[3:]
                if np.dot(e_p, e_p) <= tol_p2 and np.dot(e_r, e_r) <= tol_r2:
                    reached = True
                    break
                pin.computeJointJacobians(model, data, q)
                J = pin.Jlog6(i_M_d.inverse()) @ pin.getFrameJacobian(
                    model, data, frame_id, pin.LOCAL
                )
                dq = J.T @ _solve_spd(J @ J.T + reg, err)
                biggest = abs(dq).max()
                if biggest > max_step:
                    dq *= max_step / biggest
                q = np.minimum(np.maximum(q + dq, lower), upper)
                pin.forwardKinematics(model, data, q)
                oMf = pin.updateFramePlacement(model, data, frame_id)
            if not reached:
                Q[i:] = q
                return Q, i
            Q[i] = q
        return Q, None

    def _last_joint_flips(self, seed: np.ndarray) -> list[np.ndarray]:
        """The seed with the last joint (tool roll) turned by ±π/2 and π, kept in limits.

        A target whose roll differs from the seed's by about π makes the log6
        error ill-conditioned; these seeds restart next to the right roll.
        """
        out = []
        for turn in (np.pi, np.pi / 2, -np.pi / 2):
            q = np.array(seed, dtype=float)
            q[-1] += turn
            if q[-1] > self.upper[-1]:
                q[-1] -= 2 * np.pi
            if q[-1] < self.lower[-1]:
                q[-1] += 2 * np.pi
            out.append(np.clip(q, self.lower, self.upper))
        return out

    # -- public ---------------------------------------------------------------------
    def solve(
        self,
        world_T_frame: np.ndarray,
        frame_id: int,
        q_seed: np.ndarray | None = None,
        q_rest: np.ndarray | None = None,
        restarts: int | None = None,
        tolerance: tuple[float, float] | None = None,
    ) -> IKResult:
        """Joints placing frame ``frame_id`` at ``world_T_frame`` (4 x 4).

        ``tolerance`` = (metres, radians) overrides the parameters' tolerances.
        """
        tol = tolerance or (self.params.position_tolerance_m, self.params.rotation_tolerance_rad)
        target = pin.SE3(np.asarray(world_T_frame, dtype=float))
        rest = self.q_rest if q_rest is None else np.asarray(q_rest, dtype=float)
        seed = self.q_rest if q_seed is None else np.asarray(q_seed, dtype=float)
        n_restarts = self.params.restarts if restarts is None else int(restarts)

        q, pe, re, it, ok = self._attempt(seed, frame_id, target, rest, tol)
        if ok:
            return IKResult(q, True, "ok", pe, re, it)
        if self._reach_check is not None and not self._reach_check(target, frame_id):
            return IKResult(q, False, "out_of_reach", pe, re, 0)
        total_iterations = it
        best: tuple[np.ndarray, float, float] = (q, pe, re)
        if n_restarts > 0:
            rng = np.random.default_rng(self.params.seed)
            flips = self._last_joint_flips(seed)
            for attempt in range(1, n_restarts + 1):
                if attempt <= len(flips):
                    start = flips[attempt - 1]
                else:
                    start = rng.uniform(self.lower, self.upper)
                q, pe, re, it, ok = self._attempt(start, frame_id, target, rest, tol)
                total_iterations += it
                if ok:
                    return IKResult(q, True, "ok", pe, re, total_iterations)
                if pe + 0.1 * re < best[1] + 0.1 * best[2]:
                    best = (q, pe, re)
        q, pe, re = best
        span = self.upper - self.lower
        at_limit = bool(np.any((q - self.lower < 1e-6 * span) | (self.upper - q < 1e-6 * span)))
        reason = "joint_limits" if at_limit else "did_not_converge"
        return IKResult(q, False, reason, pe, re, total_iterations)
