"""The tick log: one JSON line per tick that changed anything.

:class:`TickLog` is a py_trees post-tick handler backed by a
``SnapshotVisitor`` and the blackboard's activity stream. Its first line is
the tree's structure (``{"kind": "tree", "nodes": [{id, name, type, class,
parent, keys}]}``, ``keys`` the blackboard keys each node reads and writes),
so a log can be replayed without the code that built the tree; then, for
every tick in which a node's status or feedback changed or the blackboard was
written::

    {"kind": "tick", "tick": 12, "t": 0.12, "visited": [id, ...],
     "changed": [{"id", "name", "status", "feedback"}, ...],
     "writes": {"/plane": "Plane(...)", ...}}

Lines go to a file (appended and flushed one by one, so a killed run leaves
a readable log) or to any callable taking the dict.
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np
import py_trees
from py_trees import blackboard

from robot.interfaces import Clock

WRITE_KINDS = {blackboard.ActivityType.WRITE.value, blackboard.ActivityType.INITIALISED.value}


def summarise(value: Any, limit: int = 120) -> str:
    """A short, JSON-safe description of a blackboard value."""
    if isinstance(value, np.ndarray):
        return f"ndarray{tuple(value.shape)} {value.dtype}"
    if isinstance(value, list | tuple):
        return f"{type(value).__name__}[{len(value)}]"
    if isinstance(value, int | float | bool | str) or value is None:
        text = repr(value)
    else:
        text = type(value).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def node_type(node: py_trees.behaviour.Behaviour) -> str:
    """The display family of a node: sequence, selector, parallel, decorator or behaviour."""
    if isinstance(node, py_trees.composites.Sequence):
        return "sequence"
    if isinstance(node, py_trees.composites.Selector):
        return "selector"
    if isinstance(node, py_trees.composites.Parallel):
        return "parallel"
    if isinstance(node, py_trees.decorators.Decorator):
        return "decorator"
    if isinstance(node, py_trees.composites.Composite):
        return "composite"
    return "behaviour"


def blackboard_keys(node: py_trees.behaviour.Behaviour) -> dict[str, list[str]]:
    """The blackboard keys ``node`` reads and writes (absolute names, sorted)."""
    read: set[str] = set()
    write: set[str] = set()
    for client in node.blackboards:
        read |= set(client.read) | set(client.exclusive)
        write |= set(client.write) | set(client.exclusive)
    return {"read": sorted(read), "write": sorted(write)}


def tree_structure(root: py_trees.behaviour.Behaviour) -> list[dict]:
    """Each node as ``{id, name, type, class, parent, keys: {read, write}}``, depth first."""
    out = []

    def walk(node: py_trees.behaviour.Behaviour, parent: str | None) -> None:
        out.append(
            {
                "id": str(node.id),
                "name": node.name,
                "type": node_type(node),
                "class": type(node).__name__,
                "parent": parent,
                "keys": blackboard_keys(node),
            }
        )
        for child in node.children:
            walk(child, str(node.id))

    walk(root, None)
    return out


class TickLog:
    """Post-tick handler writing the tick log (see module docstring)."""

    def __init__(
        self, out: str | os.PathLike | IO[str] | Callable[[dict], None], clock: Clock | None = None
    ) -> None:
        self._out = out
        self._file: IO[str] | None = None
        self.clock = clock
        self.snapshot = py_trees.visitors.SnapshotVisitor()
        self._last: dict[str, tuple[str, str]] = {}
        self._id_names: dict[uuid.UUID, str] = {}  # str(node.id), computed once per node
        self.lines = 0

    def attach(self, tree: py_trees.trees.BehaviourTree) -> TickLog:
        """Add the visitor and the handler to ``tree``; write the structure line."""
        if isinstance(self._out, str | os.PathLike):
            Path(self._out).parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self._out, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()
        elif hasattr(self._out, "write"):
            self._file = self._out  # type: ignore[assignment]
        if blackboard.Blackboard.activity_stream is None:
            blackboard.Blackboard.enable_activity_stream(maximum_size=100000)
        tree.add_visitor(self.snapshot)
        tree.add_post_tick_handler(self.on_post_tick)
        self._emit({"kind": "tree", "nodes": tree_structure(tree.root)})
        return self

    def close(self) -> None:
        if self._file is not None and self._file is not self._out:
            self._file.close()
        self._file = None

    def _emit(self, record: dict) -> None:
        self.lines += 1
        if callable(self._out) and not hasattr(self._out, "write"):
            self._out(record)
            return
        assert self._file is not None
        self._file.write(json.dumps(record) + "\n")
        self._file.flush()

    def on_post_tick(self, tree: py_trees.trees.BehaviourTree) -> None:
        writes: dict[str, str] = {}
        stream = blackboard.Blackboard.activity_stream
        if stream is not None:
            for item in stream.data:
                if item.activity_type in WRITE_KINDS:
                    writes[item.key] = summarise(item.current_value)
            stream.clear()
        changed = []
        visited = self.snapshot.visited
        names = self._id_names
        for node in tree.root.iterate():
            if node.id not in visited:
                continue
            key = names.get(node.id)
            if key is None:
                key = names[node.id] = str(node.id)
            now = (node.status.value, node.feedback_message or "")
            if self._last.get(key) != now:
                changed.append({"id": key, "name": node.name, "status": now[0], "feedback": now[1]})
                self._last[key] = now
        if not changed and not writes:
            return
        self._emit(
            {
                "kind": "tick",
                "tick": tree.count,
                "t": None if self.clock is None else self.clock.now(),
                "visited": [names.get(i) or str(i) for i in visited],
                "changed": changed,
                "writes": writes,
            }
        )


TickLogger = TickLog
"""Alias used by the app's runner."""
