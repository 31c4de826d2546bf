"""The leaves of the exploration loop (the seed's Algorithm 2, one endpoint).

All of them read (and the first one writes) the ``state`` port, an
:class:`~behaviours.state.ExplorationState`, and ask the run's exploration
policy (:mod:`behaviours.policy`) at every choice; the geometry is in
``perception/exploration.py`` and ``perception/walk.py``. Each step of the
loop: ComputeExplorationPoint → MoveAbove → BiasTactile → Descend →
ReadTactileMap → ClassifyContact → (cable) AddTactilePoint → CheckStop |
(no cable) RotateSearch → ExplorationFinished; the motions are in
:mod:`behaviours.motion`, the pad's reading in :mod:`behaviours.sensing`.
"""

from __future__ import annotations

import typing

import numpy as np
from py_trees.common import Status
from py_trees.ports import PortInformation

from behaviours.base import Leaf
from behaviours.explore_base import StateLeaf
from behaviours.state import Decision, EndpointTask, ExplorationState, FailureKind
from perception import exploration as geo
from perception.plane import Plane
from perception.splicing import repair_partners
from perception.walk import pad_pose


class BeginExploration(Leaf):
    """Set up Algorithm 2 for one endpoint: R_d from ẑ and the previous sorted point, the
    policy's rotation search, gap target and registration probe.

    SUCCESS at once (state written). If the endpoint was already reached by an
    earlier exploration (no longer an endpoint), the state is born ``done``.
    """

    INPUT_PORTS: typing.ClassVar = {
        "endpoint": PortInformation(EndpointTask, description="the endpoint to explore from"),
        "plane": PortInformation(Plane, description="the support plane"),
    }
    OUTPUT_PORTS: typing.ClassVar = {"state": PortInformation(ExplorationState)}
    STAGE = "explore"

    def step(self) -> Status:
        task: EndpointTask = self.get_input("endpoint")
        plane: Plane = self.get_input("plane")
        policy = self.policy
        R_d = geo.orientation_from(plane.normal, task.previous_point, task.point)
        search = policy.search(task, R_d)
        point = geo.project_on_plane(task.point, plane.point, plane.normal)
        state = ExplorationState(
            task=task,
            plane=plane,
            schedule=search.schedule,
            R_d=R_d,
            last_point=point,
            history=[np.asarray(q, dtype=float) for q in task.history],
            target=search.target,
            target_tangent=search.target_tangent,
        )
        if task.index in task.cable.reached:
            state.finish(f"endpoint {task.index} already reached from another endpoint")
        else:
            state.registration_point, state.registration_tangent = policy.probe(task, plane)
        self.backends.motion.set_plane(plane.point, plane.normal)
        self.set_endpoint_progress({"cable": task.cable.index, "endpoint": task.index})
        self.backends.recorder.event(
            "explore_start",
            cable=task.cable.index,
            endpoint=task.index,
            point=point.tolist(),
            t=self.backends.clock.now(),
        )
        self._set_output("state", state)
        return Status.SUCCESS


class ComputeExplorationPoint(StateLeaf):
    """t_e ← last point + Δy along R_d's y, on the plane; pose above it at the safe height
    (first, when the policy asked for one, the registration probe on the seen cable).

    SUCCESS (one more step counted); never FAILURE unless the state is broken.
    """

    def step(self) -> Status:
        st, pl = self.state, self.state.plane
        st.probing_registration = st.registration_point is not None
        if st.probing_registration:
            target, R = (
                st.registration_point,
                geo.orientation_along(pl.normal, st.registration_tangent),
            )
            st.registration_point = None
        else:
            target, R = geo.exploration_point(st.last_point, st.R_d, self.params.delta_y), st.R_d
            target = geo.project_on_plane(target, pl.point, pl.normal)
        st.begin_step(target, pad_pose(R, target + self.params.safe_height_m * pl.normal))
        self.feedback_message = f"step {st.steps}: target {np.round(target, 4).tolist()}"
        return Status.SUCCESS


class ProbeFailed(StateLeaf):
    """What to do when the probe failed: skip an unreachable point, abandon on faults.

    ``unreachable`` → decision ``unreachable`` (the search rotates on);
    a touch that kept failing (sensor/motion fault) → the endpoint is
    abandoned (``done``, reason recorded). Always SUCCESS.
    """

    def step(self) -> Status:
        st = self.state
        reason = st.failure_reason or "probe failed"
        if st.failure == FailureKind.UNREACHABLE:
            st.decision = Decision.UNREACHABLE
            self.backends.recorder.event(
                "skip_point",
                cable=st.task.cable.index,
                endpoint=st.task.index,
                reason=reason,
                point=st.target_point.tolist(),
            )
        else:
            st.decision = Decision.ABANDON
            st.finish(f"abandoned: {reason}")
            st.task.cable.reasons.append(f"endpoint {st.task.index} abandoned: {reason}")
        self.feedback_message = f"{st.decision}: {reason}"
        return Status.SUCCESS


class AddTactilePoint(StateLeaf):
    """On a ``cable`` contact: add p_new to P_tactile and turn R_d as the policy says
    (``paper``: from the last point to p_new; ``default``: along the curve predicted so
    far, toward the gap's other end when known). A registration probe's contact is kept
    apart (the walk not moved, but the policy may shift its start). At a ``crossing``
    the policy may step over it instead.

    SUCCESS when a point was added (or stepped over, or the probe done); FAILURE
    "not a cable contact" otherwise (so a Selector falls through to RotateSearch).
    """

    def step(self) -> Status:
        st = self.state
        if st.probing_registration:
            return self._probe_done()
        if st.decision == Decision.CABLE and st.new_points:
            event = self.policy.suspects_crossing(st)
            if event is not None:
                st.decision = Decision.CROSSING
                self.backends.recorder.event(**event)
        if st.decision == Decision.CROSSING and self.policy.steps_over(st):
            st.crossing.crossed += 1
            st.crossing.stepped_over += 1
            st.add_point(*self.policy.step_over(st))
            self.feedback_message = f"crossing {st.crossing.crossed}: stepped over"
            return Status.SUCCESS
        if st.decision != Decision.CABLE or not st.new_points:
            self.feedback_message = "not a cable contact"
            return Status.FAILURE
        p_new = st.new_points[0]
        st.crossing.crossed = 0
        st.crossing.on_raised = st.contact_raise > self.params.crossing_min_raise_m
        try:
            R_d = self.policy.next_heading(st, p_new)
        except ValueError:
            R_d = st.R_d  # p_new coincides with the last point: keep R_d
        st.add_point(p_new, R_d)
        self.feedback_message = f"added {np.round(p_new, 4).tolist()}"
        return Status.SUCCESS

    def _probe_done(self) -> Status:
        st = self.state
        st.probing_registration = False
        if st.decision == Decision.CABLE and st.new_points:
            felt = st.new_points[0]
            st.task.cable.registration_pairs.append(
                (st.target_point.copy(), felt, st.registration_tangent)
            )
            self.policy.after_probe(st, felt)
        st.new_points = []
        self.feedback_message = f"registration probe: {st.decision}"
        return Status.SUCCESS


class CheckStop(StateLeaf):
    """Stop if p_new is within d_min of another endpoint (which is then no longer one).

    The policy says which endpoints count (``paper``: every one but the start,
    reached ones too; ``default``'s ``directed_stop``: only those the walk
    arrives into, not one it passes across at a crossing) and whether the walk
    has joined the seen cable (``join_stop``). A step that added no point (a
    registration probe before the walk) tests nothing: the endpoint itself is not a
    felt point, and a gap shorter than d_min would otherwise close untouched.
    Always SUCCESS.
    """

    def step(self) -> Status:
        st, policy = self.state, self.policy
        task, cable = st.task, st.task.cable
        if not st.added:  # a registration probe: the walk has not left its endpoint yet
            self.feedback_message = "go on"
            return Status.SUCCESS
        k = geo.within(
            st.last_point, cable.endpoints, self.params.d_min, exclude=policy.stop_exclusions(st)
        )
        if k is not None:
            cable.reached.update((k, task.index))
            st.finish(f"reached endpoint {k}")
            st.reached = k
            if policy.repairs_gaps:
                repair_partners(cable.partner, task.index, k)
        elif policy.joins_seen(st):
            cable.reached.add(task.index)
            st.finish("joined a seen segment")
        self.feedback_message = st.reason if st.done else "go on"
        return Status.SUCCESS


class RotateSearch(StateLeaf):
    """No cable here: R_d ← the next direction of the bounded rotation schedule.

    When the schedule is exhausted the endpoint is a true end (``done``).
    Always SUCCESS.
    """

    def step(self) -> Status:
        st = self.state
        if st.done:  # abandoned: nothing to search
            self.feedback_message = st.reason
            return Status.SUCCESS
        R = st.schedule.next()
        if R is None:
            st.task.cable.reached.add(st.task.index)
            st.true_end = True
            st.finish(f"true end: no cable within ±{np.degrees(st.schedule.cone):.0f}°")
        else:
            st.R_d = R
        self.feedback_message = st.reason if st.done else f"rotate (try {st.schedule.tries})"
        return Status.SUCCESS


class ExplorationFinished(StateLeaf):
    """SUCCESS when this endpoint is done (or the step budget is spent), else FAILURE.

    Used as the loop's exit test: under a ``Retry`` the FAILURE makes the
    exploration step run again. Records ``explore_end`` once.
    """

    def step(self) -> Status:
        st = self.state
        if not st.done and st.steps >= self.params.max_steps_per_endpoint:
            st.finish(f"step budget of {self.params.max_steps_per_endpoint} spent")
        if not st.done:
            self.feedback_message = "not done"
            return Status.FAILURE
        self.feedback_message = st.reason
        if st.steps > 0:
            st.task.cable.walks.append((st.task.index, st.reached, list(st.added)))
            if st.true_end:
                st.task.cable.true_ends.add(st.task.index)
        self.backends.recorder.event(
            "explore_end",
            cable=st.task.cable.index,
            endpoint=st.task.index,
            reason=st.reason,
            steps=st.steps,
            t=self.backends.clock.now(),
        )
        return Status.SUCCESS
