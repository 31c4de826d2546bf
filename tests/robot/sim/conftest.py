"""Shared fixtures of the simulated-cell tests: worlds and renderers built once per session."""

from __future__ import annotations

import pytest

from robot.sim.renderer import Renderer
from robot.sim.scene import load_scene
from robot.sim.world import World


@pytest.fixture(scope="session")
def cs2_world() -> World:
    return World.from_scene(load_scene("cs2_clear"))


@pytest.fixture(scope="session")
def cs1_occluded_world() -> World:
    return World.from_scene(load_scene("cs1_occluded"))


@pytest.fixture(scope="session")
def cs1_occluded_renderer(cs1_occluded_world: World) -> Renderer:
    return Renderer(cs1_occluded_world)
