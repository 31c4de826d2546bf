"""The values leaves pass each other on the blackboard while a cable is rebuilt.

* :class:`CableWork` -- one cluster being reconstructed: its sorted visual
  points and endpoints, the endpoints already reached, the tactile points,
  the touches and the reasons of what went wrong. Mutable: the exploration
  leaves add to it.
* :class:`EndpointTask` -- one endpoint to explore from (what the ``ForEach``
  over endpoints iterates).
* :class:`ExplorationState` -- Algorithm 2's loop state for one endpoint (its
  ``crossing`` part a :class:`CrossingWalk`), with the :class:`Decision` and
  :class:`FailureKind` of the current step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from perception import splicing
from perception.exploration import RotationSchedule
from perception.ordering import Ordering
from perception.plane import Plane
from perception.spline import CableSpline
from perception.walk import pad_height


@dataclass
class CableWork:
    """One cluster on its way to a cable model."""

    index: int
    mask: np.ndarray | None = None
    color: np.ndarray | None = None
    skeleton: np.ndarray | None = None  # bool skeleton image
    radius_m: float = 0.0
    chains: list[np.ndarray] = field(default_factory=list)  # default mode: ordered 3-D chains
    skeleton_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=int))
    skeleton_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    down_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    proj_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ordering: Ordering | None = None
    sorted_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    segments: list[np.ndarray] = field(default_factory=list)
    # the other clusters' seen pixels in the world (every few pixels; other_cable)
    others_seen: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    # what the camera sees standing on the support, not cable, in the world: (N, 3) points
    # and their heights above the plane (every few pixels; visual_clearance)
    standing_seen: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    standing_heights: np.ndarray = field(default_factory=lambda: np.zeros(0))
    endpoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    reached: set[int] = field(default_factory=set)
    partner: dict[int, int] = field(default_factory=dict)  # endpoint -> endpoint across its gap
    # one per finished exploration: (start endpoint, reached endpoint or None, points in order)
    walks: list[tuple[int, int | None, list[np.ndarray]]] = field(default_factory=list)
    true_ends: set[int] = field(default_factory=set)  # endpoints whose walk found a true end
    tactile_points: list[np.ndarray] = field(default_factory=list)
    # (visual point, felt point, unit tangent) of each registration probe (touch_registration)
    registration_pairs: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(
        default_factory=list
    )
    touches: int = 0
    reasons: list[str] = field(default_factory=list)
    merged_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    final_ordering: Ordering | None = None
    final_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    spline: CableSpline | None = None

    def tactile_array(self) -> np.ndarray:
        return np.array(self.tactile_points).reshape(-1, 3)


@dataclass(frozen=True)
class EndpointTask:
    """Explore past ``point`` (endpoint ``index`` of ``cable``), coming from ``previous_point``.

    ``history`` is the visual chain leading to the endpoint (endpoint last);
    ``target``/``target_tangent`` name the matching endpoint across a gap
    when the ordering knows it (used by the ``default`` mode's prediction).
    """

    cable: CableWork
    index: int
    point: np.ndarray
    previous_point: np.ndarray
    history: np.ndarray
    target: np.ndarray | None = None
    target_tangent: np.ndarray | None = None


class Decision(StrEnum):
    """What a touch was taken for (``touches.jsonl``'s ``decision``)."""

    PENDING = ""  # no touch classified yet this step
    CABLE = "cable"  # the indicator is above t_H: the cable under the pad
    PLANE = "plane"  # the support (or an obstacle's edge, height_check)
    NONE = "none"  # no contact in the whole descent
    CROSSING = "crossing"  # the other branch at a self-crossing (crossing_step)
    UNREACHABLE = "unreachable"  # the point could not be reached: the search rotates on
    ABANDON = "abandon"  # the touch kept failing: the endpoint is given up


class FailureKind(StrEnum):
    """Why the last probe failed (``ProbeFailed`` reads it)."""

    NONE = ""
    UNREACHABLE = "unreachable"  # IK, limits or the envelope: nothing moved
    FAULT = "fault"  # the motion faulted (controller, pad overload)
    SENSOR = "sensor"  # the tactile sensor was unavailable


@dataclass(slots=True)
class CrossingWalk:
    """``crossing_step``'s part of the loop state: the walk near a self-crossing."""

    crossed: int = 0  # steps in a row stepped over a crossing
    stepped_over: int = 0  # points of this walk that were steps over, not felt
    on_raised: bool = False  # the last felt point was on the raised (upper) branch
    ref_height: float | None = None  # the pad's stop height on the seen cable (the probe)


@dataclass(slots=True)
class ExplorationState:
    """Algorithm 2's loop variables for one endpoint (every field declared: slots)."""

    task: EndpointTask
    plane: Plane
    schedule: RotationSchedule
    R_d: np.ndarray
    last_point: np.ndarray
    history: list[np.ndarray]
    target: np.ndarray | None = None  # the matching endpoint across the gap (prediction)
    target_tangent: np.ndarray | None = None
    steps: int = 0
    target_point: np.ndarray | None = None
    pose_above: np.ndarray | None = None  # world_T_pad at the safe height over target_point
    down_pose: np.ndarray | None = None  # where the pad is down from an earlier step, if it is
    pad_down: bool = False  # the pad may be below the safe height
    touched: bool = False
    contact_pose: np.ndarray | None = None  # world_T_pad where the descent stopped
    contact_time: float = 0.0
    tactile_map: np.ndarray | None = None
    indicator: float = 0.0
    decision: Decision = Decision.PENDING
    failure: FailureKind = FailureKind.NONE  # kind of the last failure
    failure_reason: str = ""
    done: bool = False
    reason: str = ""
    new_points: list[np.ndarray] = field(default_factory=list)
    added: list[np.ndarray] = field(default_factory=list)  # this walk's tactile points, in order
    reached: int | None = None  # the endpoint this walk reached
    true_end: bool = False  # the walk ended because the bounded search found nothing
    # default (touch_registration): a first probe on the visible cable before the endpoint
    registration_point: np.ndarray | None = None  # visual point to probe (pending while set)
    registration_tangent: np.ndarray | None = None
    probing_registration: bool = False
    crossing: CrossingWalk = field(default_factory=CrossingWalk)

    def finish(self, reason: str) -> None:
        if not self.done:
            self.done = True
            self.reason = reason

    def begin_step(self, target_point: np.ndarray, pose_above: np.ndarray) -> None:
        """A new exploration step toward ``target_point``: the last touch forgotten (but
        where the pad still is, when it is down: the next move rises from there)."""
        if self.pad_down and self.contact_pose is not None:  # (else it has not moved since)
            self.down_pose = self.contact_pose
        self.steps += 1
        self.target_point, self.pose_above = target_point, pose_above
        self.touched, self.decision = False, Decision.PENDING
        self.failure, self.failure_reason = FailureKind.NONE, ""
        self.tactile_map, self.contact_pose = None, None

    def add_point(self, p_new: np.ndarray, R_d: np.ndarray) -> None:
        """p_new joins P_tactile and the walk; the search restarts about ``R_d``."""
        self.task.cable.tactile_points.append(p_new)
        self.added.append(p_new)
        self.history.append(p_new)
        self.last_point = p_new
        self.R_d = R_d
        self.schedule.reset(R_d)

    @property
    def contact_height(self) -> float | None:
        """Height (m) of the pad's stop above the plane (None without a contact pose)."""
        return pad_height(self.contact_pose, self.plane.point, self.plane.normal)

    @property
    def contact_raise(self) -> float:
        """How much higher (m) the pad stopped than on the seen cable (its registration
        probe); 0 without a probe or a contact."""
        ref, h = self.crossing.ref_height, self.contact_height
        return 0.0 if ref is None or h is None else h - ref

    @property
    def felt_any(self) -> bool:
        """Whether this walk has felt the cable itself (not only stepped over): from the
        start a high contact is the cloth tented over a crossing, not the cable."""
        return len(self.added) > self.crossing.stepped_over


def endpoint_tasks(cable: CableWork, ordering: Ordering) -> list[EndpointTask]:
    """One task per endpoint of ``ordering`` (segment k has endpoints 2k, 2k+1).

    The history of an endpoint is its segment oriented so the endpoint comes
    last. When the endpoint faces a gap, the other end of the gap is its
    ``target`` and the direction the cable goes on into that segment (minus
    its outward direction) the ``target_tangent``. Sets ``cable.partner``
    (endpoint -> endpoint across its gap).
    """
    across: dict[int, int] = {}
    for gap in ordering.gaps:
        a, b = gap.endpoints
        across[a], across[b] = b, a
    cable.partner = dict(across)
    tasks = []
    for e, point in enumerate(ordering.endpoints):
        seg = np.asarray(ordering.segments[e // 2], dtype=float)
        chain = seg if e % 2 == 1 else seg[::-1]
        other = across.get(e)
        tasks.append(
            EndpointTask(
                cable=cable,
                index=e,
                point=np.asarray(point, dtype=float).copy(),
                previous_point=np.asarray(ordering.previous_points[e], dtype=float).copy(),
                history=chain.copy(),
                target=None if other is None else np.asarray(ordering.endpoints[other]).copy(),
                target_tangent=None if other is None else -np.asarray(ordering.directions[other]),
            )
        )
    return tasks


_SPLICE_DEFAULTS = splicing.SpliceTolerances()


def splice_walks(
    cable: CableWork,
    bridge: bool = False,
    tolerances: splicing.SpliceTolerances = _SPLICE_DEFAULTS,
) -> np.ndarray | None:
    """``cable``'s points in order from its segments and walks (None: re-sort instead);
    see :func:`perception.splicing.splice_walks`."""
    return splicing.splice_walks(
        cable.ordering,
        cable.walks,
        cable.true_ends,
        cable.partner,
        cable.registration_pairs,
        bridge=bridge,
        tolerances=tolerances,
    )
