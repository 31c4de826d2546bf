"""The bases of the exploration leaves: the ``state`` port, the policy, a motion queue."""

from __future__ import annotations

import typing

from py_trees.common import Status
from py_trees.ports import NoDataAvailable, PortInformation

from behaviours.base import EXPECTED, Leaf
from behaviours.state import ExplorationState, FailureKind
from robot.interfaces import FaultKind, MotionHandle, MotionResult, MotionStatus

STATE_IN: dict = {"state": PortInformation(ExplorationState, description="Algorithm 2 loop state")}


class StateLeaf(Leaf):
    """A leaf of one endpoint's exploration: reads the ``state`` port, asks the policy."""

    INPUT_PORTS: typing.ClassVar = STATE_IN
    OUTPUT_PORTS: typing.ClassVar = {}
    STAGE = "explore"

    @property
    def state(self) -> ExplorationState:
        return self.get_input("state")

    def fail_as(self, kind: FailureKind, reason: str) -> Status:
        """FAILURE, remembering in the state what kind of failure it was."""
        try:
            st = self.state
        except NoDataAvailable:
            return self.fail(reason)
        st.failure, st.failure_reason = kind, reason
        return self.fail(reason)

    def fail_motion(self, result: MotionResult) -> Status:
        """FAILURE naming how a motion ended: unreachable, sensor or fault."""
        text = f"{result.status} {result.reason}".strip()
        if result.fault == FaultKind.SENSOR:
            return self.fail_as(FailureKind.SENSOR, f"sensor unavailable: {text}")
        kind = FailureKind.UNREACHABLE if result.unreachable else FailureKind.FAULT
        return self.fail_as(kind, f"{kind}: {text}")


class MotionLeaf(StateLeaf):
    """Runs a queue of motions one after the other.

    RUNNING while a motion runs; SUCCESS (:meth:`finished`) when the queue is
    done; FAILURE "unreachable: …" (IK, limits, the envelope refusing: nothing
    moved) or "fault: …" as soon as one ends otherwise. Preempted: the running
    motion is cancelled.
    """

    _handle: MotionHandle | None = None  # the running motion (None before start)

    def start(self) -> None:
        self._queue: list[typing.Callable[[], MotionHandle]] = list(self.motions())
        self._handle: MotionHandle | None = None

    def motions(self) -> list[typing.Callable[[], MotionHandle]]:
        raise NotImplementedError

    def step(self) -> Status:
        if self._handle is not None and not self._handle.done():
            return Status.RUNNING
        if self._handle is not None and self._handle.result().status != MotionStatus.SUCCEEDED:
            return self.fail_motion(self._handle.result())
        if not self._queue:
            self._handle = None
            return self.finished()
        try:
            self._handle = self._queue.pop(0)()
        except EXPECTED as e:  # the safety layer refuses before anything moves
            self._handle = None
            return self.fail_as(FailureKind.UNREACHABLE, f"refused: {type(e).__name__}: {e}")
        return Status.RUNNING

    def finished(self) -> Status:
        return Status.SUCCESS

    def cancel(self) -> None:
        if self._handle is not None and not self._handle.done():
            self._handle.cancel()
