"""Project-wide test fixtures."""

from __future__ import annotations

import py_trees
import pytest


@pytest.fixture(autouse=True)
def _clear_blackboard():
    """The py_trees blackboard is process-global: start and end every test clean."""
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()
