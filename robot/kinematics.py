"""Kinematics of the Motoman SIA5F on Pinocchio: FK, Jacobians, limits, IK.

The model is the meshless URDF shipped in ``robot/urdf/sia5f.urdf``. Tool frames
(``"camera"``, ``"pad"``) are added as operational frames on the ``flange`` from
calibration transforms given to the constructor (``flange_T_tool``, 4 x 4).

Frames: ``world`` is ``base_link``. :meth:`SIA5F.jacobian` is expressed in
``LOCAL_WORLD_ALIGNED`` (velocity of the frame origin, world axes); the IK uses
``LOCAL`` internally (see :mod:`robot.ik`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin

from robot.ik import DampedLeastSquaresIK, IKParameters, IKResult

N_JOINTS = 7
JOINT_NAMES = tuple(f"joint_{i}" for i in range(1, N_JOINTS + 1))
# Shoulder (L axis) and the spherical wrist centre (R, B, T axes meet at link_b's origin).
_WRIST_FRAME = "link_b"
_SHOULDER_FRAME = "link_l"


def default_urdf_path() -> Path:
    """Path of the packaged SIA5F URDF."""
    return Path(str(resources.files("robot") / "urdf" / "sia5f.urdf"))


def _check_pose(T: np.ndarray, what: str) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"{what} must be a 4x4 homogeneous transform, got shape {T.shape}")
    R = T[:3, :3]
    if not np.isfinite(T).all():
        raise ValueError(f"{what} contains non-finite values")
    if float(np.max(np.abs(R @ R.T - _EYE3))) > 1e-6 or np.linalg.det(R) < 0:
        raise ValueError(f"{what} has a rotation part that is not a proper rotation matrix")
    if T[3, 0] != 0 or T[3, 1] != 0 or T[3, 2] != 0 or T[3, 3] != 1:
        raise ValueError(f"{what} last row must be [0, 0, 0, 1], got {T[3]}")
    return T


_EYE3 = np.eye(3)


class SIA5F:
    """Forward/inverse kinematics, Jacobians and limits of the SIA5F (7 revolute joints).

    ``lower``/``upper`` (rad) and ``velocity_limits`` (rad/s) are read from the URDF.
    ``q_rest`` is the preferred posture the IK's null-space term pulls toward
    (default: :data:`Q_REST`).
    """

    def __init__(
        self,
        urdf_path: str | Path | None = None,
        tool_frames: Mapping[str, np.ndarray] | None = None,
        ik_parameters: IKParameters | None = None,
        q_rest: np.ndarray | None = None,
    ) -> None:
        path = Path(urdf_path) if urdf_path is not None else default_urdf_path()
        if not path.is_file():
            raise FileNotFoundError(f"SIA5F URDF not found: {path}")
        self.model: pin.Model = pin.buildModelFromUrdf(str(path))
        self._frame_ids: dict[str, int] = {}  # frames are only ever appended: ids stay
        if self.model.nq != N_JOINTS:
            raise ValueError(f"URDF {path} has {self.model.nq} joints, the SIA5F has {N_JOINTS}")
        flange_id = self._frame_id_or_raise("flange")
        flange = self.model.frames[flange_id]
        self.tool_frames: dict[str, np.ndarray] = {}
        for name, flange_T_tool in (tool_frames or {}).items():
            T = _check_pose(flange_T_tool, f"tool_frames[{name!r}]")
            if self.model.existFrame(name):
                raise ValueError(f"tool frame name {name!r} clashes with a frame of the URDF")
            placement = flange.placement * pin.SE3(T)
            self.model.addFrame(
                pin.Frame(name, flange.parentJoint, flange_id, placement, pin.FrameType.OP_FRAME)
            )
            self.tool_frames[name] = T.copy()
        self.data = self.model.createData()
        self.lower = np.asarray(self.model.lowerPositionLimit, dtype=float).copy()
        self.upper = np.asarray(self.model.upperPositionLimit, dtype=float).copy()
        self.velocity_limits = np.asarray(self.model.velocityLimit, dtype=float).copy()
        self.joint_names = tuple(self.model.names[1:])
        self._reach = self._reach_annulus()
        rest = Q_REST if q_rest is None else self.check_q(q_rest, "q_rest")
        self._ik = DampedLeastSquaresIK(self.model, ik_parameters, rest, self._reachable)

    # -- helpers --------------------------------------------------------------------
    @property
    def frame_names(self) -> list[str]:
        return [f.name for f in self.model.frames]

    @property
    def q_rest(self) -> np.ndarray:
        return self._ik.q_rest.copy()

    def _frame_id_or_raise(self, frame: str) -> int:
        fid = self._frame_ids.get(frame)
        if fid is not None:
            return fid
        if not self.model.existFrame(frame):
            known = ", ".join(f.name for f in self.model.frames if f.name != "universe")
            raise ValueError(f"unknown frame {frame!r}; known frames: {known}")
        fid = self._frame_ids[frame] = self.model.getFrameId(frame)
        return fid

    def check_q(self, q: np.ndarray, what: str = "q") -> np.ndarray:
        """``q`` as a float array of shape (7,), or ValueError naming the problem."""
        q = np.asarray(q, dtype=float)
        if q.shape != (N_JOINTS,):
            raise ValueError(f"{what} must have shape ({N_JOINTS},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"{what} contains non-finite values: {q}")
        return q

    def within_limits(self, q: np.ndarray, margin_rad: float = 0.0) -> bool:
        q = self.check_q(q)
        return bool(np.all(q >= self.lower + margin_rad) and np.all(q <= self.upper - margin_rad))

    # -- kinematics -----------------------------------------------------------------
    def fk(self, q: np.ndarray, frame: str = "tool0") -> np.ndarray:
        """``world_T_frame`` (4 x 4) at joint positions ``q``."""
        fid = self._frame_id_or_raise(frame)
        q = self.check_q(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[fid].homogeneous.copy()

    def fk_frames(self, q: np.ndarray, frames: Sequence[str]) -> list[np.ndarray]:
        """``world_T_frame`` of each of ``frames`` at ``q``, from one kinematics pass
        (the very matrices :meth:`fk` gives one by one)."""
        fids = [self._frame_id_or_raise(f) for f in frames]
        q = self.check_q(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return [self.data.oMf[fid].homogeneous.copy() for fid in fids]

    def jacobian(self, q: np.ndarray, frame: str = "tool0", local: bool = False) -> np.ndarray:
        """6 x 7 frame Jacobian [v; ω]: LOCAL_WORLD_ALIGNED, or LOCAL if ``local``."""
        fid = self._frame_id_or_raise(frame)
        q = self.check_q(q)
        ref = pin.LOCAL if local else pin.LOCAL_WORLD_ALIGNED
        return pin.computeFrameJacobian(self.model, self.data, q, fid, ref).copy()

    def ik(
        self,
        world_T_frame: np.ndarray,
        frame: str = "tool0",
        q_seed: np.ndarray | None = None,
        q_rest: np.ndarray | None = None,
        restarts: int | None = None,
        tolerance: tuple[float, float] | None = None,
    ) -> IKResult:
        """Joints placing ``frame`` at ``world_T_frame``; see :class:`robot.ik.IKResult`.

        ``q_seed`` starts the first attempt (default: the rest posture);
        ``restarts`` overrides the number of random restarts (0 for tracking);
        ``tolerance`` = (m, rad) overrides the solver's tolerances.
        """
        fid = self._frame_id_or_raise(frame)
        T = _check_pose(world_T_frame, "IK target world_T_frame")
        seed = None if q_seed is None else self.check_q(q_seed, "q_seed")
        rest = None if q_rest is None else self.check_q(q_rest, "q_rest")
        return self._ik.solve(T, fid, seed, rest, restarts, tolerance)

    def track(
        self,
        world_T_frames: np.ndarray,
        frame: str,
        q_start: np.ndarray,
        tolerance: tuple[float, float] = (1e-9, 1e-8),
    ) -> tuple[np.ndarray, int | None]:
        """Control-cycle IK along dense poses (N x 4 x 4) of ``frame``, seeded from
        ``q_start`` then each solution; see :meth:`robot.ik.DampedLeastSquaresIK.track`."""
        fid = self._frame_id_or_raise(frame)
        T = np.asarray(world_T_frames, dtype=float)
        if T.ndim != 3 or T.shape[1:] != (4, 4):
            raise ValueError(f"world_T_frames must have shape (N, 4, 4), got {T.shape}")
        return self._ik.track(T, fid, self.check_q(q_start, "q_start"), tolerance)

    # -- reach ------------------------------------------------------------------------
    def _reach_annulus(self) -> tuple[float, float]:
        """Min/max distance shoulder → wrist centre over the elbow (U) range."""
        data = self.model.createData()
        s_id = self.model.getFrameId(_SHOULDER_FRAME)
        w_id = self.model.getFrameId(_WRIST_FRAME)
        dists = []
        for u in np.linspace(self.lower[3], self.upper[3], 2001):
            q = np.zeros(N_JOINTS)
            q[3] = u
            pin.framesForwardKinematics(self.model, data, q)
            dists.append(np.linalg.norm(data.oMf[w_id].translation - data.oMf[s_id].translation))
        pin.framesForwardKinematics(self.model, data, np.zeros(N_JOINTS))
        self._shoulder = data.oMf[s_id].translation.copy()
        # wrist centre seen from link_t (the T axis passes through it, so it is constant)
        t_id = self.model.getFrameId("link_t")
        self._linkt_p_wrist = data.oMf[t_id].actInv(data.oMf[w_id]).translation.copy()
        return float(min(dists)), float(max(dists))

    def _reachable(self, target: pin.SE3, frame_id: int) -> bool:
        frame = self.model.frames[frame_id]
        joint_id = frame.parentJoint
        if joint_id != self.model.getJointId("joint_7"):
            return True  # frames before the wrist: no simple test, let IK decide
        linkt = self.model.frames[self.model.getFrameId("link_t")]
        frame_T_linkt = frame.placement.actInv(linkt.placement)
        wrist = target.act(frame_T_linkt.act(self._linkt_p_wrist))
        d = float(np.linalg.norm(wrist - self._shoulder))
        lo, hi = self._reach
        return lo - 1e-6 <= d <= hi + 1e-6

    def wrist_distance(self, world_T_frame: np.ndarray, frame: str) -> float:
        """Distance shoulder → wrist centre that a target pose of ``frame`` needs (m)."""
        fid = self._frame_id_or_raise(frame)
        frame_obj = self.model.frames[fid]
        linkt = self.model.frames[self.model.getFrameId("link_t")]
        frame_T_linkt = frame_obj.placement.actInv(linkt.placement)
        wrist = pin.SE3(_check_pose(world_T_frame, "world_T_frame")).act(
            frame_T_linkt.act(self._linkt_p_wrist)
        )
        return float(np.linalg.norm(wrist - self._shoulder))

    @property
    def reach_annulus(self) -> tuple[float, float]:
        """(min, max) distance from the shoulder to the wrist centre (m)."""
        return self._reach


# Preferred posture: elbow slightly bent, tool pointing down in front of the arm.
Q_REST = np.array([0.0, 0.3, 0.0, 0.3, 0.0, -1.5708, 0.0])
