"""How to run a tree: tick, advance the clock, until the root ends."""

from __future__ import annotations

from collections.abc import Callable

import py_trees
from py_trees.common import Status

from robot.interfaces import Clock


def run_tree(
    tree: py_trees.trees.BehaviourTree,
    clock: Clock,
    tick_period_s: float,
    max_ticks: int,
    on_tick: Callable[[py_trees.trees.BehaviourTree], None] | None = None,
) -> Status:
    """Tick ``tree`` then ``clock.sleep(tick_period_s)`` until SUCCESS/FAILURE or ``max_ticks``.

    On the virtual clock ``sleep`` advances simulated time; on the wall clock
    it waits. Returns the root's final status (RUNNING if ``max_ticks`` ran
    out: the tree is then preempted with :func:`stop_tree`, so every scope retracts). ``on_tick``
    is called after each tick.
    """
    if tick_period_s <= 0:
        raise ValueError(f"tick_period_s must be > 0, got {tick_period_s}")
    if max_ticks < 1:
        raise ValueError(f"max_ticks must be >= 1, got {max_ticks}")
    for _ in range(max_ticks):
        tree.tick()
        if on_tick is not None:
            on_tick(tree)
        status = tree.root.status
        if status in (Status.SUCCESS, Status.FAILURE):
            return status
        clock.sleep(tick_period_s)
    stop_tree(tree)
    return Status.RUNNING


def stop_tree(tree: py_trees.trees.BehaviourTree) -> None:
    """Preempt the whole tree (e.g. on SIGINT): every running leaf cancels its motion in
    ``terminate(INVALID)`` and every ``Scoped`` runs its post step (the pad retracts)."""
    if tree.root.status == Status.RUNNING:
        tree.root.stop(Status.INVALID)
