"""The base of every cabletouch leaf: ports, injected backends, progress, reasons.

A :class:`Leaf` is a py_trees 2.6 :class:`~py_trees.ports.BehaviourWithPorts`
that gets the :class:`~behaviours.backends.Backends` through its constructor
(the tree builder passes them with ``functools.partial``). Subclasses write
:meth:`start` (called from ``initialise``: start slow work, never wait) and
:meth:`step` (called from ``update``: poll, return a status) and, when they
start something that must be stopped, :meth:`cancel` (called from
``terminate(INVALID)``).

Expected failures (unreachable, no contact, sensor unavailable, safety limit,
bad data) end the leaf with FAILURE and the reason in ``feedback_message``;
they are also recorded as a ``failure`` event. A ``ValueError`` raised by a
perception function, or a :class:`robot.errors.RobotError` (``SafetyError`` of
the motion layer, ``TrajectoryError``, ``DeviceError``) is such a failure, not a
crash of the tree; every other exception (``NotImplementedError`` included) is a
bug and propagates.
"""

from __future__ import annotations

from typing import Any, ClassVar

import py_trees
from py_trees.common import Access, Status
from py_trees.ports import BehaviourWithPorts

from behaviours.backends import Backends
from behaviours.policy import ExplorationPolicy, policy_for
from robot.errors import RobotError

# Errors that end a leaf with FAILURE and a reason instead of crashing the tree: bad data
# (perception raises ValueError and its subclasses, e.g. InvalidDepthError) and the robot
# layer's own errors (robot.errors.RobotError: SafetyError, TrajectoryError, DeviceError).
# Anything else -- a NotImplementedError, a TypeError, any other RuntimeError -- is a bug
# and propagates: it is never retried as a FAILURE.
EXPECTED: tuple[type[Exception], ...] = (ValueError, RobotError)

STAGE_KEY = "/status/stage"
ENDPOINT_KEY = "/status/endpoint"


class Leaf(BehaviourWithPorts):
    """A non-blocking leaf with injected backends (see the module docstring)."""

    STAGE: ClassVar[str] = ""

    def __init__(self, name: str, backends: Backends, **kwargs: Any) -> None:
        super().__init__(name=name, **kwargs)
        if not isinstance(backends, Backends):
            raise TypeError(f"{name}: backends must be a behaviours.backends.Backends")
        self.backends = backends
        self.params = backends.params
        self._progress = self.attach_blackboard_client(name=f"{name}.progress")
        self._progress.register_key(STAGE_KEY, access=Access.WRITE)
        self._progress.register_key(ENDPOINT_KEY, access=Access.WRITE)

    # -- what subclasses write -------------------------------------------------
    def start(self) -> None:
        """Start slow work (a motion, a capture); never wait here."""

    def step(self) -> Status:
        raise NotImplementedError

    def cancel(self) -> None:
        """Stop what :meth:`start` began (called on preemption)."""

    # -- py_trees lifecycle ----------------------------------------------------
    def initialise(self) -> None:
        self.feedback_message = ""
        self._start_error: str | None = None
        if self.STAGE:
            self._progress.set(STAGE_KEY, self.STAGE)
        try:
            self.start()
        except EXPECTED as e:
            self._start_error = f"{type(e).__name__}: {e}"

    def update(self) -> Status:
        if self._start_error is not None:
            return self.fail(self._start_error)
        try:
            return self.step()
        except EXPECTED as e:
            return self.fail(f"{type(e).__name__}: {e}")

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID:
            self.cancel()

    # -- helpers ---------------------------------------------------------------
    @property
    def policy(self) -> ExplorationPolicy:
        """The exploration policy of the run's mode (:func:`behaviours.policy.policy_for`)."""
        return policy_for(self.params)

    def fail(self, reason: str, kind: str = "failure") -> Status:
        """End with FAILURE, ``reason`` in ``feedback_message`` and in the record."""
        self.feedback_message = reason
        self.backends.recorder.event(
            kind, node=self.name, reason=reason, t=self.backends.clock.now()
        )
        return Status.FAILURE

    def set_endpoint_progress(self, value: dict) -> None:
        self._progress.set(ENDPOINT_KEY, value)


def status_of(flag: bool) -> Status:
    return Status.SUCCESS if flag else Status.FAILURE


__all__ = ["ENDPOINT_KEY", "STAGE_KEY", "Leaf", "py_trees", "status_of"]
