"""Port-aware decorators the XML trees need.

``ForEachItem`` loops its child over a list read from an input port (the
clusters, the endpoints of a cluster), writing the current item and index to
output ports. py_trees 2.6's ``decorators.ForEach`` takes absolute blackboard
keys as constructor strings (no ``{key}`` remapping inside a ``SubTree``),
ticks its child once even on an empty list, and stops at the first failure;
this one resolves its keys through ports, skips the child on an empty list,
and with ``continue_on_failure`` (default) records a failed item and goes on.

On each tick: before the first item, SUCCESS at once if the list is empty;
while the child is RUNNING, RUNNING; when the child ends, the next item is
set and RUNNING is returned (the child restarts next tick); after the last
item, SUCCESS -- or FAILURE if an item failed and ``continue_on_failure`` is
false. ``failures`` lists the indices whose child failed.
"""

from __future__ import annotations

import typing

from py_trees import behaviour, decorators
from py_trees.common import Status
from py_trees.ports import PortInformation, PortsMixin


class ForEachItem(PortsMixin, decorators.Decorator):
    INPUT_PORTS: typing.ClassVar = {
        "items": PortInformation(list, required=True, description="the list to iterate"),
    }
    OUTPUT_PORTS: typing.ClassVar = {
        "item": PortInformation(object, required=False, description="the current item"),
        "index": PortInformation(int, required=False, description="index of the current item"),
    }

    def __init__(
        self,
        name: str,
        child: behaviour.Behaviour,
        continue_on_failure: bool = True,
        **kwargs: typing.Any,
    ) -> None:
        super().__init__(name=name, child=child, **kwargs)
        self.continue_on_failure = continue_on_failure
        self._items: list = []
        self._i = 0
        self.failures: list[int] = []

    def initialise(self) -> None:
        self._items = list(self.get_input("items"))
        self._i = 0
        self.failures = []
        if self._items:
            self._publish()

    def _publish(self) -> None:
        self._set_output("item", self._items[self._i])
        self._set_output("index", self._i)

    def tick(self) -> typing.Iterator[behaviour.Behaviour]:
        if self.status != Status.RUNNING:
            self.initialise()
            if not self._items:
                self.feedback_message = "empty list: nothing to do"
                self.stop(Status.SUCCESS)
                yield self
                return
        yield from self.decorated.tick()
        new_status = self.update()
        if new_status != Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self

    def update(self) -> Status:
        child = self.decorated.status
        if child == Status.RUNNING:
            self.feedback_message = f"item {self._i + 1}/{len(self._items)}"
            return Status.RUNNING
        if child == Status.FAILURE:
            self.failures.append(self._i)
            if not self.continue_on_failure:
                self.feedback_message = f"item {self._i} failed: {self.decorated.feedback_message}"
                return Status.FAILURE
        self._i += 1
        if self._i < len(self._items):
            self._publish()
            return Status.RUNNING
        if self.failures:
            self.feedback_message = f"done; items {self.failures} failed"
        else:
            self.feedback_message = f"done: {len(self._items)} items"
        return Status.SUCCESS
